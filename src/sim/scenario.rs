//! Named scenarios (SPEC §4–§5).
//!
//! - `track`: start hovering at rest at the origin with ψ = 0; goal (20, 20, 10) m; desired
//!   heading ψ̌(t) = 0°, 50°, 10°, −30° switching at t = 2, 5, 8 s; the paper's disturbances;
//!   20 s; no obstacles. The target velocity is v_pref toward the goal and the target heading
//!   is ψ̌(t), both through the reference filters: the controller's own test bed.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Scenario names accepted by `ccoguide sim --scenario`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioKind {
    /// No obstacles; v_pref toward the goal and the paper's heading profile through the filters.
    Track,
}

impl ScenarioKind {
    /// The name as written on the command line and in `summary.json`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Track => "track",
        }
    }
}

/// A scenario's fixed set-up.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Which scenario.
    pub kind: ScenarioKind,
    /// Start position r(0) [m] (hovering at rest).
    pub start_r: Vector3<f64>,
    /// Start heading ψ(0) [rad].
    pub start_psi: f64,
    /// Desired position ř [m].
    pub goal_r: Vector3<f64>,
    /// Desired heading profile ψ̌(t): (switch time [s], heading [rad]) in increasing time; the
    /// first entry holds from t = 0.
    pub heading_profile: Vec<(f64, f64)>,
    /// Simulated duration [s].
    pub duration: f64,
}

impl Scenario {
    /// The scenario named `kind` with its SPEC defaults.
    #[must_use]
    pub fn new(kind: ScenarioKind) -> Self {
        match kind {
            ScenarioKind::Track => Self {
                kind,
                start_r: Vector3::zeros(),
                start_psi: 0.0,
                goal_r: Vector3::new(20.0, 20.0, 10.0),
                heading_profile: vec![
                    (0.0, 0.0),
                    (2.0, 50f64.to_radians()),
                    (5.0, 10f64.to_radians()),
                    (8.0, (-30f64).to_radians()),
                ],
                duration: 20.0,
            },
        }
    }

    /// ψ̌(t) [rad]: the last profile entry whose switch time is ≤ t.
    #[must_use]
    pub fn desired_heading(&self, t: f64) -> f64 {
        self.heading_profile
            .iter()
            .take_while(|(ts, _)| *ts <= t)
            .last()
            .map_or(self.heading_profile[0].1, |(_, psi)| *psi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_profile_switches_at_the_given_times() {
        let s = Scenario::new(ScenarioKind::Track);
        assert_eq!(s.desired_heading(0.0), 0.0);
        assert_eq!(s.desired_heading(1.999), 0.0);
        assert_eq!(s.desired_heading(2.0), 50f64.to_radians());
        assert_eq!(s.desired_heading(7.5), 10f64.to_radians());
        assert_eq!(s.desired_heading(19.0), (-30f64).to_radians());
    }
}

//! Named scenarios (SPEC §4–§5).
//!
//! - `track`: start hovering at rest at the origin with ψ = 0; goal (20, 20, 10) m; desired
//!   heading ψ̌(t) = 0°, 50°, 10°, −30° switching at t = 2, 5, 8 s; the paper's disturbances;
//!   20 s; no obstacles. The target velocity is v_pref toward the goal and the target heading
//!   is ψ̌(t), both through the reference filters: the controller's own test bed.
//! - `paper-mc`: the same start, goal, headings, disturbances and length, with 5 accelerating
//!   obstacles that cross the start–goal segment, drawn from the seed (SPEC §4; see
//!   [`paper_mc_obstacles`]).

use std::f64::consts::{FRAC_1_SQRT_2, TAU};

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Scenario names accepted by `ccoguide sim --scenario`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioKind {
    /// No obstacles; v_pref toward the goal and the paper's heading profile through the filters.
    Track,
    /// The paper's Monte Carlo set-up: `track` plus 5 accelerating obstacles drawn from the seed.
    PaperMc,
}

impl ScenarioKind {
    /// The name as written on the command line and in `summary.json`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Track => "track",
            Self::PaperMc => "paper-mc",
        }
    }
}

/// A scenario's fixed set-up.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Which scenario.
    pub kind: ScenarioKind,
    /// Start position r(0) \[m\] (hovering at rest).
    pub start_r: Vector3<f64>,
    /// Start heading ψ(0) \[rad\].
    pub start_psi: f64,
    /// Desired position ř \[m\].
    pub goal_r: Vector3<f64>,
    /// Desired heading profile ψ̌(t): (switch time \[s\], heading \[rad\]) in increasing time; the
    /// first entry holds from t = 0.
    pub heading_profile: Vec<(f64, f64)>,
    /// Simulated duration \[s\].
    pub duration: f64,
    /// Moving obstacles.
    pub obstacles: Vec<MovingObstacle>,
}

/// An obstacle on the trajectory of SPEC §4: it crosses `p` at `t_cross` with velocity
/// `w u`, and accelerates as `a(t) = A ⊙ sin(ω t + φ)`:
///
/// ```text
/// r(t) = p + w u (t − t_i) − (A/ω²) ⊙ [sin(ωt + φ) − sin(ωt_i + φ) − ω cos(ωt_i + φ)(t − t_i)]
/// v(t) = w u − (A/ω) ⊙ [cos(ωt + φ) − cos(ωt_i + φ)]
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct MovingObstacle {
    /// Crossing point p_i \[m\].
    pub crossing_r: Vector3<f64>,
    /// Crossing time t_i \[s\].
    pub crossing_time: f64,
    /// Velocity at the crossing w_i u_i [m/s].
    pub crossing_velocity_r: Vector3<f64>,
    /// Acceleration amplitudes A_i per axis [m/s²].
    pub accel_amplitude: Vector3<f64>,
    /// Angular frequency ω_i [rad/s].
    pub omega: f64,
    /// Phases φ_i per axis \[rad\].
    pub phase: Vector3<f64>,
    /// Radius ρ_i \[m\].
    pub radius: f64,
}

impl MovingObstacle {
    /// Position r_i(t) \[m\].
    #[must_use]
    pub fn position(&self, t: f64) -> Vector3<f64> {
        let dt = t - self.crossing_time;
        let w = self.omega;
        let shape = Vector3::from_fn(|i, _| {
            let ph = self.phase[i];
            (w * t + ph).sin()
                - (w * self.crossing_time + ph).sin()
                - w * (w * self.crossing_time + ph).cos() * dt
        });
        self.crossing_r + self.crossing_velocity_r * dt
            - self.accel_amplitude.component_mul(&shape) / (w * w)
    }

    /// Velocity v_i(t) [m/s].
    #[must_use]
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        let w = self.omega;
        let shape = Vector3::from_fn(|i, _| {
            let ph = self.phase[i];
            (w * t + ph).cos() - (w * self.crossing_time + ph).cos()
        });
        self.crossing_velocity_r - self.accel_amplitude.component_mul(&shape) / w
    }

    /// Acceleration a_i(t) [m/s²].
    #[must_use]
    pub fn acceleration(&self, t: f64) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.accel_amplitude[i] * (self.omega * t + self.phase[i]).sin())
    }
}

/// Draws the 5 obstacles of `paper-mc` (SPEC §4) from `seed`: obstacle i crosses the segment
/// start–goal at p_i = start + s_i (goal − start) + N(0, 0.5² I), s_i ~ U(0.2, 0.8), at
/// t_i = |p_i − start|/4.9 + 1 + U(−0.5, 0.5) s, with speed w_i ~ U(2, 5) m/s along a unit u_i
/// at least 45° off the segment's line, A_i ~ U(0, 4) m/s² per axis, ω_i ~ U(0.3, 0.6) rad/s,
/// φ_i ~ U(0, 2π) per axis. An obstacle whose path comes within 3 m of the start during the
/// first 2 s, or of the goal after t = 8 s (checked every 10 ms up to `duration`), is redrawn
/// from the same stream.
#[must_use]
pub fn paper_mc_obstacles(
    seed: u64,
    start: &Vector3<f64>,
    goal: &Vector3<f64>,
    duration: f64,
) -> Vec<MovingObstacle> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, 0.5).expect("a valid normal distribution");
    let seg = goal - start;
    let dir = seg.normalize();
    let mut out = Vec::with_capacity(5);
    while out.len() < 5 {
        let s = rng.random_range(0.2..0.8);
        let noise = Vector3::from_fn(|_, _| normal.sample(&mut rng));
        let p = start + s * seg + noise;
        let t_cross = (p - start).norm() / 4.9 + 1.0 + rng.random_range(-0.5..0.5);
        let w = rng.random_range(2.0..5.0);
        let u = loop {
            let c: Vector3<f64> = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let n = c.norm();
            if n > 1e-3 && n <= 1.0 && (c / n).dot(&dir).abs() <= FRAC_1_SQRT_2 {
                break c / n;
            }
        };
        let amp = Vector3::from_fn(|_, _| rng.random_range(0.0..4.0));
        let omega = rng.random_range(0.3..0.6);
        let phase = Vector3::from_fn(|_, _| rng.random_range(0.0..TAU));
        let ob = MovingObstacle {
            crossing_r: p,
            crossing_time: t_cross,
            crossing_velocity_r: w * u,
            accel_amplitude: amp,
            omega,
            phase,
            radius: 0.7,
        };
        let steps = (duration / 0.01).round() as usize;
        let too_close = (0..=steps).any(|k| {
            let t = k as f64 * 0.01;
            (t <= 2.0 && (ob.position(t) - start).norm() < 3.0)
                || (t >= 8.0 && (ob.position(t) - goal).norm() < 3.0)
        });
        if !too_close {
            out.push(ob);
        }
    }
    out
}

impl Scenario {
    /// The scenario named `kind` with its SPEC defaults; `seed` draws the obstacles of
    /// `paper-mc` (`track` draws nothing).
    #[must_use]
    pub fn new(kind: ScenarioKind, seed: u64) -> Self {
        let mut s = Self::track();
        s.kind = kind;
        if kind == ScenarioKind::PaperMc {
            s.obstacles = paper_mc_obstacles(seed, &s.start_r, &s.goal_r, s.duration);
        }
        s
    }

    fn track() -> Self {
        {
            Self {
                kind: ScenarioKind::Track,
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
                obstacles: Vec::new(),
            }
        }
    }

    /// ψ̌(t) \[rad\]: the last profile entry whose switch time is ≤ t.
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
        let s = Scenario::new(ScenarioKind::Track, 0);
        assert_eq!(s.desired_heading(0.0), 0.0);
        assert_eq!(s.desired_heading(1.999), 0.0);
        assert_eq!(s.desired_heading(2.0), 50f64.to_radians());
        assert_eq!(s.desired_heading(7.5), 10f64.to_radians());
        assert_eq!(s.desired_heading(19.0), (-30f64).to_radians());
    }

    #[test]
    fn obstacle_trajectory_meets_its_crossing_and_acceleration() {
        let s = Scenario::new(ScenarioKind::PaperMc, 3);
        assert_eq!(s.obstacles.len(), 5);
        for ob in &s.obstacles {
            let t = ob.crossing_time;
            // At the crossing: position p and velocity w u (exact up to roundoff, 1e-12).
            assert!((ob.position(t) - ob.crossing_r).norm() < 1e-12);
            assert!((ob.velocity(t) - ob.crossing_velocity_r).norm() < 1e-12);
            // v = dr/dt and a = dv/dt by central differences (h = 1e-5 s, tolerance 1e-7).
            for &t in &[0.0, 3.3, 11.0] {
                let h = 1e-5;
                let dr = (ob.position(t + h) - ob.position(t - h)) / (2.0 * h);
                let dv = (ob.velocity(t + h) - ob.velocity(t - h)) / (2.0 * h);
                assert!((dr - ob.velocity(t)).norm() < 1e-7);
                assert!((dv - ob.acceleration(t)).norm() < 1e-7);
            }
            // The redraw rule held.
            for k in 0..=2000 {
                let t = k as f64 * 0.01;
                if t <= 2.0 {
                    assert!((ob.position(t) - s.start_r).norm() >= 3.0);
                }
                if t >= 8.0 {
                    assert!((ob.position(t) - s.goal_r).norm() >= 3.0);
                }
            }
        }
        // Reproducible from the seed, different across seeds.
        assert_eq!(Scenario::new(ScenarioKind::PaperMc, 3), s);
        assert_ne!(Scenario::new(ScenarioKind::PaperMc, 4), s);
    }
}

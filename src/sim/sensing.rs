//! What the guidance sees of the obstacles (the scenario file's `sensing`): a tracker's report
//! at every guidance tick, late by `delay`, with Gaussian position and velocity noise, and with
//! ticks dropped.
//!
//! At tick time t the report of obstacle i is `r_i(t − d) + n_r`, `v_i(t − d) + n_v` with
//! n_r ~ N(0, σ_p² I), n_v ~ N(0, σ_v² I), independent per obstacle and tick. With probability
//! `dropout` a tick gets no fresh measurement (the whole frame is lost): the tracker then
//! reports its prediction, the last report moved on at its velocity,
//! `r_last + v_last (t − t_last)`, `v_last` — what a constant-velocity tracker gives between
//! measurements. The first tick always has a measurement. The vehicle's own state reaches the
//! controller and the guidance exactly (the controller's tests cover its estimation-free loop).
//!
//! Every draw comes from the scenario seed on its own ChaCha8 stream ([`SENSING_STREAM`]), so
//! a run replays alone and the noise never shares draws with the obstacle generator (stream 0).
//! Perfect sensing (the default) draws nothing.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::scenario::MovingObstacle;
use crate::error::ParamError;

/// The ChaCha8 stream of the sensing draws (the obstacle generator uses stream 0).
pub const SENSING_STREAM: u64 = 2;

/// Most measurement delay \[s\].
pub const MAX_DELAY: f64 = 10.0;

/// The scenario file's `sensing` (default: perfect, every tick, no delay).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensingSpec {
    /// σ_p of the position noise per axis \[m\] (≥ 0).
    pub position_noise: f64,
    /// σ_v of the velocity noise per axis [m/s] (≥ 0).
    pub velocity_noise: f64,
    /// Measurement delay d \[s\], in [0, 10].
    pub delay: f64,
    /// Probability that a tick brings no fresh measurement, in [0, 1).
    pub dropout: f64,
}

impl SensingSpec {
    /// Checks the ranges (fields named `sensing.…`).
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check_range(
            "sensing.position_noise",
            self.position_noise,
            0.0,
            f64::INFINITY,
        )?;
        ParamError::check_range(
            "sensing.velocity_noise",
            self.velocity_noise,
            0.0,
            f64::INFINITY,
        )?;
        ParamError::check_range("sensing.delay", self.delay, 0.0, MAX_DELAY)?;
        if !(self.dropout.is_finite() && (0.0..1.0).contains(&self.dropout)) {
            return Err(ParamError::OutOfRange {
                name: "sensing.dropout".into(),
                value: self.dropout,
                allowed: "[0, 1)".into(),
            });
        }
        Ok(())
    }

    /// Whether the guidance sees the true states.
    #[must_use]
    pub fn is_perfect(&self) -> bool {
        *self == Self::default()
    }
}

/// One obstacle as reported: position \[m\] and velocity [m/s].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report {
    /// Position \[m\].
    pub position_r: Vector3<f64>,
    /// Velocity [m/s].
    pub velocity_r: Vector3<f64>,
}

/// The tracker of one run.
#[derive(Clone, Debug)]
pub struct Sensor {
    spec: SensingSpec,
    rng: ChaCha8Rng,
    /// The last reports and their time.
    last: Option<(f64, Vec<Report>)>,
}

impl Sensor {
    /// The tracker of spec `spec` for the run of scenario seed `seed`.
    #[must_use]
    pub fn new(spec: &SensingSpec, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(SENSING_STREAM);
        Self {
            spec: spec.clone(),
            rng,
            last: None,
        }
    }

    /// The reports of `obstacles` at tick time `t` \[s\] (see the module's header).
    pub fn observe(&mut self, t: f64, obstacles: &[MovingObstacle]) -> Vec<Report> {
        let s = &self.spec;
        if s.is_perfect() {
            return obstacles
                .iter()
                .map(|o| Report {
                    position_r: o.position(t),
                    velocity_r: o.velocity(t),
                })
                .collect();
        }
        let dropped = s.dropout > 0.0 && self.rng.random::<f64>() < s.dropout;
        if dropped && let Some((t_last, last)) = &self.last {
            let dt = t - t_last;
            return last
                .iter()
                .map(|r| Report {
                    position_r: r.position_r + r.velocity_r * dt,
                    velocity_r: r.velocity_r,
                })
                .collect();
        }
        let t_seen = t - s.delay;
        let (sp, sv) = (s.position_noise, s.velocity_noise);
        let rng = &mut self.rng;
        let mut noise = |sigma: f64| -> Vector3<f64> {
            if sigma > 0.0 {
                Vector3::from_fn(|_, _| {
                    let z: f64 = StandardNormal.sample(rng);
                    sigma * z
                })
            } else {
                Vector3::zeros()
            }
        };
        let reports: Vec<Report> = obstacles
            .iter()
            .map(|o| Report {
                position_r: o.position(t_seen) + noise(sp),
                velocity_r: o.velocity(t_seen) + noise(sv),
            })
            .collect();
        self.last = Some((t, reports.clone()));
        reports
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scenario::{Scenario, ScenarioKind};

    #[test]
    fn perfect_sensing_reports_the_true_states() {
        let sc = Scenario::new(ScenarioKind::PaperMc, 2);
        let mut s = Sensor::new(&SensingSpec::default(), 2);
        let r = s.observe(3.0, &sc.obstacles);
        for (rep, o) in r.iter().zip(&sc.obstacles) {
            assert_eq!(rep.position_r, o.position(3.0));
            assert_eq!(rep.velocity_r, o.velocity(3.0));
        }
    }

    #[test]
    fn noise_delay_and_dropout_have_their_statistics() {
        // Given σ_p = 0.05 m, σ_v = 0.1 m/s, d = 40 ms and 5 % dropout over 20 000 ticks of one
        // obstacle, the errors against the delayed true state have those standard deviations
        // (to 3 %: the standard error of a variance estimate from ~57 000 draws is 0.6 %), the
        // dropped fraction is 5 % (to ±0.5 %, 3σ of a binomial of 20 000), and a dropped tick
        // reports the last report moved on at its velocity.
        let sc = Scenario::new(ScenarioKind::PaperMc, 1);
        let ob = &sc.obstacles[..1];
        let spec = SensingSpec {
            position_noise: 0.05,
            velocity_noise: 0.1,
            delay: 0.04,
            dropout: 0.05,
        };
        let mut s = Sensor::new(&spec, 1);
        let (mut ep, mut ev, mut n, mut dropped) = (0.0, 0.0, 0usize, 0usize);
        let mut prev: Option<(f64, Report)> = None;
        for k in 0..20_000 {
            let t = k as f64 * 0.02;
            let r = s.observe(t, ob)[0];
            // A fresh velocity has fresh noise: equal to the last one only on a dropped tick.
            if let Some((tp, p)) = prev.filter(|p| p.1.velocity_r == r.velocity_r) {
                dropped += 1;
                let predicted = p.position_r + p.velocity_r * (t - tp);
                assert!((predicted - r.position_r).norm() < 1e-9, "tick {k}");
            } else {
                ep += (r.position_r - ob[0].position(t - 0.04)).norm_squared();
                ev += (r.velocity_r - ob[0].velocity(t - 0.04)).norm_squared();
                n += 3;
            }
            prev = Some((t, r));
        }
        let (sp, sv) = ((ep / n as f64).sqrt(), (ev / n as f64).sqrt());
        assert!((sp / 0.05 - 1.0).abs() < 0.03, "σ_p {sp}");
        assert!((sv / 0.1 - 1.0).abs() < 0.03, "σ_v {sv}");
        let rate = dropped as f64 / 20_000.0;
        assert!((rate - 0.05).abs() < 0.005, "dropout {rate}");
        // Seeded: the same seed gives the same reports, another seed others.
        let again = Sensor::new(&spec, 1).observe(0.0, ob);
        assert_eq!(again, Sensor::new(&spec, 1).observe(0.0, ob));
        assert_ne!(again, Sensor::new(&spec, 2).observe(0.0, ob));
    }
}

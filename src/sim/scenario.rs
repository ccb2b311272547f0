//! A scenario flown by the closed loop, drawn from a scenario file for one seed (SPEC §4–§5).
//!
//! The file ([`super::scenario_file::ScenarioSpec`]) says what the world is; [`Scenario`] is
//! that world for one seed: the start, the goal, the desired heading profile, the duration and
//! the obstacles' trajectories. The built-ins (`track`, `paper-mc`, `crowd`, `fast`,
//! `head-on`, `noisy`, `gusty`, `hexa`; [`ScenarioKind`]) are files the program ships
//! (`src/sim/scenarios/*.json`, printed by `ccoguide scenario NAME`).
//!
//! Obstacles move in one of two ways ([`Motion`]): the sinusoidal-acceleration trajectory of
//! SPEC §4 (what the generator draws, [`generate_obstacles`]), or a smooth path through
//! waypoints ([`WaypointPath`]).

use std::f64::consts::FRAC_PI_2;

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::scenario_file::{GeneratorSpec, ScenarioSpec};
use crate::error::ParamError;

/// The built-in scenarios (`ccoguide scenario NAME`; each is a file in `src/sim/scenarios/`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioKind {
    /// No obstacles; v_pref toward the goal and the paper's heading profile (the controller's
    /// own test bed).
    Track,
    /// The paper's Monte Carlo set-up: `track` plus 5 accelerating obstacles drawn from the seed.
    PaperMc,
    /// `paper-mc` with 12 obstacles.
    Crowd,
    /// `paper-mc` with crossing speeds of 4–7 m/s.
    Fast,
    /// Obstacles travelling along the start–goal segment toward the vehicle.
    HeadOn,
    /// `paper-mc` seen through a noisy, late tracker that drops ticks.
    Noisy,
    /// `paper-mc` under 3× the paper's disturbances, with the bounds scaled to match.
    Gusty,
    /// `paper-mc` flown by the hexarotor `hex-x`.
    Hexa,
}

impl ScenarioKind {
    /// Every built-in, in the order of `--help` and of `montecarlo --suite`.
    pub const ALL: [ScenarioKind; 8] = [
        Self::Track,
        Self::PaperMc,
        Self::Crowd,
        Self::Fast,
        Self::HeadOn,
        Self::Noisy,
        Self::Gusty,
        Self::Hexa,
    ];

    /// The name as written on the command line and in `summary.json`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Track => "track",
            Self::PaperMc => "paper-mc",
            Self::Crowd => "crowd",
            Self::Fast => "fast",
            Self::HeadOn => "head-on",
            Self::Noisy => "noisy",
            Self::Gusty => "gusty",
            Self::Hexa => "hexa",
        }
    }

    /// The built-in by name.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The shipped file's text.
    #[must_use]
    pub fn file(self) -> &'static str {
        match self {
            Self::Track => include_str!("scenarios/track.json"),
            Self::PaperMc => include_str!("scenarios/paper-mc.json"),
            Self::Crowd => include_str!("scenarios/crowd.json"),
            Self::Fast => include_str!("scenarios/fast.json"),
            Self::HeadOn => include_str!("scenarios/head-on.json"),
            Self::Noisy => include_str!("scenarios/noisy.json"),
            Self::Gusty => include_str!("scenarios/gusty.json"),
            Self::Hexa => include_str!("scenarios/hexa.json"),
        }
    }

    /// The shipped file, parsed and checked.
    ///
    /// # Panics
    /// Never for a shipped file (`tests/it/scenario.rs` reads every one back).
    #[must_use]
    pub fn spec(self) -> ScenarioSpec {
        ScenarioSpec::parse(self.file()).expect("a built-in scenario file is valid")
    }
}

/// A scenario's set-up for one seed.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The scenario's name (`summary.json`, `table.json`).
    pub name: String,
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

/// A moving obstacle: a sphere of radius ρ_i on a trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct MovingObstacle {
    /// How it moves.
    pub motion: Motion,
    /// Radius ρ_i \[m\].
    pub radius: f64,
}

/// An obstacle trajectory.
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    /// The sinusoidal-acceleration trajectory of SPEC §4.
    Sinusoidal(SinusoidalMotion),
    /// A smooth path through timed waypoints.
    Waypoints(WaypointPath),
}

/// The trajectory of SPEC §4: it crosses `p` at `t_cross` with velocity `w u`, and
/// accelerates as `a(t) = A ⊙ sin(ω t + φ)`:
///
/// ```text
/// r(t) = p + w u (t − t_i) − (A/ω²) ⊙ [sin(ωt + φ) − sin(ωt_i + φ) − ω cos(ωt_i + φ)(t − t_i)]
/// v(t) = w u − (A/ω) ⊙ [cos(ωt + φ) − cos(ωt_i + φ)]
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct SinusoidalMotion {
    /// Crossing point p_i \[m\].
    pub crossing_r: Vector3<f64>,
    /// Crossing time t_i \[s\].
    pub crossing_time: f64,
    /// Velocity at the crossing w_i u_i [m/s].
    pub crossing_velocity_r: Vector3<f64>,
    /// Acceleration amplitudes A_i per axis [m/s²].
    pub accel_amplitude: Vector3<f64>,
    /// Angular frequency ω_i [rad/s] (> 0).
    pub omega: f64,
    /// Phases φ_i per axis \[rad\].
    pub phase: Vector3<f64>,
}

impl SinusoidalMotion {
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

/// A C¹ path through waypoints (t_k, r_k): cubic Hermite segments with Catmull–Rom tangents
/// (the central difference (r_{k+1} − r_{k−1})/(t_{k+1} − t_{k−1}); one-sided at the ends), so
/// position and velocity are continuous and the acceleration is piecewise linear. Before the
/// first and after the last waypoint the obstacle moves at its end velocity. One waypoint: at
/// rest there.
#[derive(Clone, Debug, PartialEq)]
pub struct WaypointPath {
    times: Vec<f64>,
    points: Vec<Vector3<f64>>,
    tangents: Vec<Vector3<f64>>,
}

impl WaypointPath {
    /// The path through `(t, r)` pairs with strictly increasing t (checked by the scenario file).
    #[must_use]
    pub fn new(waypoints: &[(f64, Vector3<f64>)]) -> Self {
        let times: Vec<f64> = waypoints.iter().map(|w| w.0).collect();
        let points: Vec<Vector3<f64>> = waypoints.iter().map(|w| w.1).collect();
        let n = points.len();
        let tangents = (0..n)
            .map(|k| {
                if n == 1 {
                    return Vector3::zeros();
                }
                let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
                (points[b] - points[a]) / (times[b] - times[a])
            })
            .collect();
        Self {
            times,
            points,
            tangents,
        }
    }

    /// (segment index, its duration h, s = (t − t_k)/h in [0, 1]); None outside the waypoints.
    fn segment(&self, t: f64) -> Option<(usize, f64, f64)> {
        let n = self.times.len();
        if n < 2 || t < self.times[0] || t > self.times[n - 1] {
            return None;
        }
        let k = self.times.partition_point(|&tk| tk <= t).clamp(1, n - 1) - 1;
        let h = self.times[k + 1] - self.times[k];
        Some((k, h, (t - self.times[k]) / h))
    }

    /// Position \[m\]: the Hermite form h00 r_k + h10 h m_k + h01 r_{k+1} + h11 h m_{k+1}.
    #[must_use]
    pub fn position(&self, t: f64) -> Vector3<f64> {
        match self.segment(t) {
            Some((k, h, s)) => {
                let (s2, s3) = (s * s, s * s * s);
                self.points[k] * (2.0 * s3 - 3.0 * s2 + 1.0)
                    + self.tangents[k] * (h * (s3 - 2.0 * s2 + s))
                    + self.points[k + 1] * (-2.0 * s3 + 3.0 * s2)
                    + self.tangents[k + 1] * (h * (s3 - s2))
            }
            None => {
                let k = if t < self.times[0] {
                    0
                } else {
                    self.times.len() - 1
                };
                self.points[k] + self.tangents[k] * (t - self.times[k])
            }
        }
    }

    /// Velocity [m/s]: d/dt of [`Self::position`].
    #[must_use]
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        match self.segment(t) {
            Some((k, h, s)) => {
                let s2 = s * s;
                (self.points[k] * (6.0 * s2 - 6.0 * s) + self.points[k + 1] * (-6.0 * s2 + 6.0 * s))
                    / h
                    + self.tangents[k] * (3.0 * s2 - 4.0 * s + 1.0)
                    + self.tangents[k + 1] * (3.0 * s2 - 2.0 * s)
            }
            None => {
                let k = if t < self.times[0] {
                    0
                } else {
                    self.times.len() - 1
                };
                self.tangents[k]
            }
        }
    }

    /// Acceleration [m/s²]: d²/dt² of [`Self::position`] (0 outside the waypoints).
    #[must_use]
    pub fn acceleration(&self, t: f64) -> Vector3<f64> {
        match self.segment(t) {
            Some((k, h, s)) => {
                (self.points[k] * (12.0 * s - 6.0) + self.points[k + 1] * (-12.0 * s + 6.0))
                    / (h * h)
                    + (self.tangents[k] * (6.0 * s - 4.0) + self.tangents[k + 1] * (6.0 * s - 2.0))
                        / h
            }
            None => Vector3::zeros(),
        }
    }

    /// The largest ‖acceleration‖ [m/s²] (it is linear on each segment: the largest at a knot).
    #[must_use]
    pub fn max_acceleration(&self) -> f64 {
        let mut m = 0.0_f64;
        for k in 0..self.times.len().saturating_sub(1) {
            let h = self.times[k + 1] - self.times[k];
            for t in [self.times[k], self.times[k] + h * (1.0 - 1e-12)] {
                m = m.max(self.acceleration(t).norm());
            }
        }
        m
    }
}

impl MovingObstacle {
    /// Position r_i(t) \[m\].
    #[must_use]
    pub fn position(&self, t: f64) -> Vector3<f64> {
        match &self.motion {
            Motion::Sinusoidal(m) => m.position(t),
            Motion::Waypoints(p) => p.position(t),
        }
    }

    /// Velocity v_i(t) [m/s].
    #[must_use]
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        match &self.motion {
            Motion::Sinusoidal(m) => m.velocity(t),
            Motion::Waypoints(p) => p.velocity(t),
        }
    }

    /// Acceleration a_i(t) [m/s²].
    #[must_use]
    pub fn acceleration(&self, t: f64) -> Vector3<f64> {
        match &self.motion {
            Motion::Sinusoidal(m) => m.acceleration(t),
            Motion::Waypoints(p) => p.acceleration(t),
        }
    }

    /// The largest ‖a_i‖ over all time [m/s²] (‖A_i‖ for the sinusoidal trajectory, an upper
    /// bound reached when the phases align).
    #[must_use]
    pub fn max_acceleration(&self) -> f64 {
        match &self.motion {
            Motion::Sinusoidal(m) => m.accel_amplitude.norm(),
            Motion::Waypoints(p) => p.max_acceleration(),
        }
    }
}

/// Most draws of one obstacle before the generator gives up (its keep-clear rules cannot be
/// met).
pub const MAX_REDRAWS: usize = 10_000;

/// A uniform draw in [lo, hi) (the point lo when lo = hi, still consuming one draw).
fn uniform(rng: &mut ChaCha8Rng, r: [f64; 2]) -> f64 {
    if r[0] < r[1] {
        rng.random_range(r[0]..r[1])
    } else {
        rng.random_range(r[0]..=r[1])
    }
}

/// Draws the generator's obstacles (SPEC §4 with every range a parameter) from `seed`:
/// obstacle i crosses the segment start–goal at p_i = start + s_i (goal − start) + N(0, σ² I),
/// s_i ~ U(`crossing_fraction`), at t_i = |p_i − start|/`arrival_speed` +
/// `crossing_time_offset` + U(±`crossing_time_jitter`), with speed w_i ~ U(`speed`) along a unit
/// u_i whose angle to the segment's line lies in `angle` (pointing back toward the start when
/// `toward_start`), A_i ~ U(`accel_amplitude`) per axis, ω_i ~ U(`omega`), φ_i ~ U(0, 2π) per
/// axis. An obstacle whose path comes within `keep_clear.start_radius` of the start up to
/// `keep_clear.start_until`, or within `keep_clear.goal_radius` of the goal from
/// `keep_clear.goal_after` (checked every 10 ms up to `duration`), is redrawn from the same
/// stream, at most [`MAX_REDRAWS`] times.
///
/// With the defaults ([`GeneratorSpec::default`]) these are exactly the draws of `paper-mc`.
pub fn generate_obstacles(
    g: &GeneratorSpec,
    seed: u64,
    start: &Vector3<f64>,
    goal: &Vector3<f64>,
    duration: f64,
) -> Result<Vec<MovingObstacle>, ParamError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, g.scatter)
        .map_err(|e| ParamError::invalid("obstacles.generator.scatter", e.to_string()))?;
    let seg = goal - start;
    let dir = seg.normalize();
    // |cos| of the angle between u and the segment's line must lie in [cos max, cos min].
    let cos_hi = g.angle[0].cos();
    let cos_lo = (g.angle[1] < FRAC_PI_2).then(|| g.angle[1].cos());
    let kc = &g.keep_clear;
    let steps = (duration / 0.01).round() as usize;
    let mut out = Vec::with_capacity(g.count);
    let mut draws = 0;
    while out.len() < g.count {
        if draws == MAX_REDRAWS {
            return Err(ParamError::invalid(
                "obstacles.generator.keep_clear",
                format!(
                    "obstacle {} could not be placed clear of the start and goal in {MAX_REDRAWS} draws (seed {seed}): loosen keep_clear or the ranges",
                    out.len()
                ),
            ));
        }
        draws += 1;
        let s = uniform(&mut rng, g.crossing_fraction);
        let noise = Vector3::from_fn(|_, _| normal.sample(&mut rng));
        let p = start + s * seg + noise;
        let t_cross = (p - start).norm() / g.arrival_speed
            + g.crossing_time_offset
            + uniform(&mut rng, [-g.crossing_time_jitter, g.crossing_time_jitter]);
        let w = uniform(&mut rng, g.speed);
        let mut u = loop {
            let c: Vector3<f64> = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let n = c.norm();
            if n > 1e-3 && n <= 1.0 {
                let cos = (c / n).dot(&dir).abs();
                if cos <= cos_hi && cos_lo.is_none_or(|lo| cos >= lo) {
                    break c / n;
                }
            }
        };
        if g.toward_start && u.dot(&dir) > 0.0 {
            u = -u;
        }
        let amp = Vector3::from_fn(|_, _| uniform(&mut rng, g.accel_amplitude));
        let omega = uniform(&mut rng, g.omega);
        let phase = Vector3::from_fn(|_, _| rng.random_range(0.0..std::f64::consts::TAU));
        let ob = MovingObstacle {
            motion: Motion::Sinusoidal(SinusoidalMotion {
                crossing_r: p,
                crossing_time: t_cross,
                crossing_velocity_r: w * u,
                accel_amplitude: amp,
                omega,
                phase,
            }),
            radius: g.radius,
        };
        let too_close = (0..=steps).any(|k| {
            let t = k as f64 * 0.01;
            (t <= kc.start_until && (ob.position(t) - start).norm() < kc.start_radius)
                || (t >= kc.goal_after && (ob.position(t) - goal).norm() < kc.goal_radius)
        });
        if !too_close {
            out.push(ob);
            draws = 0;
        }
    }
    Ok(out)
}

/// The 5 obstacles of `paper-mc` (SPEC §4) drawn from `seed`: [`generate_obstacles`] with the
/// default generator.
#[must_use]
pub fn paper_mc_obstacles(
    seed: u64,
    start: &Vector3<f64>,
    goal: &Vector3<f64>,
    duration: f64,
) -> Vec<MovingObstacle> {
    generate_obstacles(&GeneratorSpec::default(), seed, start, goal, duration)
        .expect("the paper-mc generator places its obstacles")
}

impl Scenario {
    /// The built-in `kind` drawn from `seed` (`track` draws nothing).
    ///
    /// # Panics
    /// Never for a built-in (their generators place their obstacles for any seed).
    #[must_use]
    pub fn new(kind: ScenarioKind, seed: u64) -> Self {
        kind.spec()
            .instantiate(seed)
            .expect("a built-in scenario instantiates")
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
    fn the_45_degree_test_is_the_one_of_spec_4() {
        // The generator's angle test with angle[0] = π/4 is the |cos| ≤ 1/√2 of SPEC §4,
        // exactly (the built-in paper-mc must draw the same obstacles as before).
        assert_eq!(
            std::f64::consts::FRAC_PI_4.cos(),
            std::f64::consts::FRAC_1_SQRT_2
        );
    }

    #[test]
    fn obstacle_trajectory_meets_its_crossing_and_acceleration() {
        let s = Scenario::new(ScenarioKind::PaperMc, 3);
        assert_eq!(s.obstacles.len(), 5);
        for ob in &s.obstacles {
            let Motion::Sinusoidal(m) = &ob.motion else {
                panic!("paper-mc draws sinusoidal trajectories")
            };
            let t = m.crossing_time;
            // At the crossing: position p and velocity w u (exact up to roundoff, 1e-12).
            assert!((ob.position(t) - m.crossing_r).norm() < 1e-12);
            assert!((ob.velocity(t) - m.crossing_velocity_r).norm() < 1e-12);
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

    #[test]
    fn a_waypoint_path_passes_its_waypoints_with_consistent_derivatives() {
        let w = [
            (0.0, Vector3::new(0.0, 0.0, 0.0)),
            (1.0, Vector3::new(2.0, 1.0, 0.0)),
            (3.0, Vector3::new(2.0, 5.0, 1.0)),
            (4.0, Vector3::new(-1.0, 5.0, 1.0)),
        ];
        let p = WaypointPath::new(&w);
        // Through every waypoint (to roundoff, 1e-12 m).
        for (t, r) in &w {
            assert!((p.position(*t) - r).norm() < 1e-12, "{t}");
        }
        // v = dr/dt, a = dv/dt inside segments and across knots for v (C¹), central
        // differences with h = 1e-6 s, tolerance 1e-5.
        let h = 1e-6;
        for &t in &[-0.5, 0.3, 1.0, 2.2, 3.0, 3.9, 5.0] {
            let dr = (p.position(t + h) - p.position(t - h)) / (2.0 * h);
            assert!((dr - p.velocity(t)).norm() < 1e-5, "v at {t}");
        }
        for &t in &[0.3, 2.2, 3.5] {
            let dv = (p.velocity(t + h) - p.velocity(t - h)) / (2.0 * h);
            assert!((dv - p.acceleration(t)).norm() < 1e-5, "a at {t}");
        }
        // Before and after: straight at the end velocity.
        assert_eq!(p.velocity(-3.0), p.velocity(0.0));
        assert!((p.velocity(9.0) - p.velocity(4.0)).norm() < 1e-12);
        assert!(p.max_acceleration() >= p.acceleration(2.2).norm());
        let one = WaypointPath::new(&w[..1]);
        assert_eq!(one.position(7.0), w[0].1);
        assert_eq!(one.velocity(7.0), Vector3::zeros());
    }
}

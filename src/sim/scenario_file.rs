//! Scenario files (SPEC §5 *Scenario files*; schema in `docs/scenario.schema.json`): a
//! scenario as data — start, goal, desired heading profile, duration, vehicle, disturbance, the
//! bounds the controller and guidance assume, obstacles (explicit or generated) and sensing —
//! read with every field checked once, here, and the field named on error.
//!
//! A built-in is such a file shipped in `src/sim/scenarios/`; `ccoguide scenario NAME` prints
//! it, and it reads back to the same runs. Printing a parsed file ([`ScenarioSpec::to_file`])
//! writes every field, defaults included, so a printed file shows every parameter there is.

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use nalgebra::Vector3;
use serde::de::{self, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::scenario::{
    Motion, MovingObstacle, Scenario, ScenarioKind, SinusoidalMotion, WaypointPath,
    generate_obstacles,
};
use super::sensing::SensingSpec;
use crate::control::attitude::AttitudeController;
use crate::control::{ControlGains, ControlParams};
use crate::error::ParamError;
use crate::guidance::params::DEFAULT_DELTA_W;
use crate::guidance::{Fallback, GuidanceParams};
use crate::model::disturbance::{Disturbance, NoDisturbance, Sinusoidal};
use crate::model::vehicle::Vehicle;
use crate::service::validate::RequestError;
use crate::service::wire::VehicleSpec;

/// Most obstacles a scenario may have (explicit or generated).
pub const MAX_OBSTACLES: usize = 64;
/// Most waypoints of one obstacle.
pub const MAX_WAYPOINTS: usize = 10_000;
/// Most entries of the heading profile.
pub const MAX_HEADING_ENTRIES: usize = 1_000;
/// Longest scenario \[s\].
pub const MAX_DURATION: f64 = 3_600.0;
/// Largest coordinate of a position \[m\].
pub const MAX_COORDINATE: f64 = 1e6;
/// Largest speed, acceleration amplitude and frequency a generator may draw (m/s, m/s², rad/s).
pub const MAX_RATE: f64 = 100.0;

/// A scenario file that cannot be used: the field (a JSON path) and the problem, or the file
/// that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// A field's value is wrong.
    #[error("{field}: {problem}")]
    Field {
        /// JSON path, e.g. `obstacles.generator.speed` or `obstacles[2].radius`.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// The file cannot be read.
    #[error("cannot read scenario file {path}: {source}")]
    Read {
        /// The path given.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

impl ScenarioError {
    fn field(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Field {
            field: field.into(),
            problem: problem.into(),
        }
    }
}

impl From<ParamError> for ScenarioError {
    fn from(e: ParamError) -> Self {
        RequestError::from(e).into()
    }
}

impl From<RequestError> for ScenarioError {
    fn from(e: RequestError) -> Self {
        Self::field(e.field, e.problem)
    }
}

impl From<ScenarioError> for ParamError {
    fn from(e: ScenarioError) -> Self {
        match e {
            ScenarioError::Field { field, problem } => ParamError::invalid(&field, problem),
            ScenarioError::Read { path, source } => ParamError::invalid(&path, source.to_string()),
        }
    }
}

/// The robust thrust test's rotor band and the rotor thrusts at hover \[N\], per rotor.
#[derive(Clone, Debug, PartialEq)]
pub struct TightenedBand {
    /// f_i⁻ + m_i.
    pub lower: Vec<f64>,
    /// f_i⁺ − m_i.
    pub upper: Vec<f64>,
    /// Γ⁻¹ (m g, 0) (Γ⁺ for n_r > 4).
    pub hover: Vec<f64>,
}

impl TightenedBand {
    /// Whether hover lies inside the band for every rotor (else no pair is ever feasible:
    /// every prediction starts from the current flight, near hover).
    #[must_use]
    pub fn holds_hover(&self) -> bool {
        self.hover
            .iter()
            .zip(self.lower.iter().zip(&self.upper))
            .all(|(h, (l, u))| l <= h && h <= u)
    }

    /// Whether some rotor's band is empty (lower above upper).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.lower.iter().zip(&self.upper).any(|(l, u)| l > u)
    }

    /// The band every rotor shares \[N\]: the largest lower and the smallest upper bound.
    #[must_use]
    pub fn common(&self) -> (f64, f64) {
        (
            self.lower.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            self.upper.iter().copied().fold(f64::INFINITY, f64::min),
        )
    }

    /// `[2.173, 3.077] N`: [`Self::common`].
    #[must_use]
    pub fn describe_limits(&self) -> String {
        let (lo, hi) = self.common();
        format!("[{lo:.3}, {hi:.3}] N")
    }

    /// `2.452 N per rotor` (the range over the rotors when they differ).
    #[must_use]
    pub fn describe_hover(&self) -> String {
        let lo = self.hover.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self.hover.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if hi - lo < 1e-3 {
            format!("{lo:.3} N per rotor")
        } else {
            format!("{lo:.3}–{hi:.3} N per rotor")
        }
    }
}

/// `start`: where the vehicle hovers at rest at t = 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// r(0) \[m\].
    pub position: [f64; 3],
    /// ψ(0) \[rad\].
    pub heading: f64,
}

/// `disturbance`: `f_d = force sin(ω t + φ)` \[N\] (reference frame) and
/// `τ_d = torque sin(ω t + φ)` [N·m] (body frame), per axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSpec {
    /// Force amplitudes per axis \[N\].
    pub force: [f64; 3],
    /// Torque amplitudes per axis [N·m].
    pub torque: [f64; 3],
    /// Angular frequency ω [rad/s].
    pub omega: f64,
    /// Phase φ \[rad\].
    #[serde(default)]
    pub phase: f64,
}

/// `bounds`: what the controller and the guidance assume (paper Assumptions 3–4, (49)–(50),
/// Remark 3), and the attitude switching gain that the gain condition (24) ties to τ^max.
/// Defaults: the product's (SPEC §4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoundsSpec {
    /// f^max of Assumption 4 per axis \[N\] (ΔF of (66)).
    pub f_max: [f64; 3],
    /// τ^max of Assumption 3 per axis [N·m] (the gain condition (24)).
    pub tau_max: [f64; 3],
    /// K1 of (23) [1/s²]: must exceed |Ξ| τ^max (24); the thrust test's margin holds 2 K1.
    pub k1: [f64; 3],
    /// ΔW̄ half-widths of (71) [rad/s²].
    pub delta_w: [f64; 3],
    /// ε^r of (49) \[m\].
    pub epsilon_r: f64,
    /// ε^v of (50) [m/s].
    pub epsilon_v: f64,
}

impl Default for BoundsSpec {
    fn default() -> Self {
        let c = ControlParams::default();
        let g = GuidanceParams::default();
        Self {
            f_max: g.f_max,
            tau_max: c.tau_max,
            k1: c.gains.k1,
            delta_w: DEFAULT_DELTA_W,
            epsilon_r: g.epsilon_r,
            epsilon_v: g.epsilon_v,
        }
    }
}

/// The generator's keep-clear rule: an obstacle whose path comes within `start_radius` of the
/// start up to `start_until`, or within `goal_radius` of the goal from `goal_after`, is redrawn
/// (a collision at rest is no test of guidance).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KeepClear {
    /// \[m\]; must exceed ρ_b + ρ_i so that no obstacle starts inside the vehicle.
    pub start_radius: f64,
    /// \[s\] (≥ 0).
    pub start_until: f64,
    /// \[m\].
    pub goal_radius: f64,
    /// \[s\].
    pub goal_after: f64,
}

impl Default for KeepClear {
    fn default() -> Self {
        Self {
            start_radius: 3.0,
            start_until: 2.0,
            goal_radius: 3.0,
            goal_after: 8.0,
        }
    }
}

/// `obstacles.generator`: the obstacle generator of SPEC §4 with every range a parameter
/// (ranges are `[lo, hi]`, drawn uniformly; see [`generate_obstacles`]). The defaults are
/// `paper-mc`'s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeneratorSpec {
    /// Number of obstacles (at most [`MAX_OBSTACLES`]).
    pub count: usize,
    /// s_i: where along the start–goal segment the obstacle crosses it (0 start, 1 goal).
    pub crossing_fraction: [f64; 2],
    /// σ of the crossing point's scatter N(0, σ² I) \[m\].
    pub scatter: f64,
    /// The speed that times the crossing: t_i = |p_i − start| / arrival_speed + offset +
    /// jitter [m/s] (4.9 m/s: the vehicle's cruise, so the obstacle arrives as it does).
    pub arrival_speed: f64,
    /// Offset of the crossing time \[s\].
    pub crossing_time_offset: f64,
    /// Half-width of the uniform crossing-time jitter \[s\].
    pub crossing_time_jitter: f64,
    /// Speed w_i at the crossing [m/s].
    pub speed: [f64; 2],
    /// Angle between u_i and the segment's line \[rad\], in [0, π/2].
    pub angle: [f64; 2],
    /// Whether u_i points back toward the start (obstacles coming at the vehicle).
    pub toward_start: bool,
    /// Acceleration amplitude A_i per axis [m/s²].
    pub accel_amplitude: [f64; 2],
    /// ω_i [rad/s] (> 0).
    pub omega: [f64; 2],
    /// Radius ρ_i \[m\].
    pub radius: f64,
    /// The redraw rule.
    pub keep_clear: KeepClear,
}

impl Default for GeneratorSpec {
    /// SPEC §4's `paper-mc`: 5 obstacles, s ~ U(0.2, 0.8), σ = 0.5 m, t_i = |p − start|/4.9 +
    /// 1 + U(−0.5, 0.5) s, w ~ U(2, 5) m/s at least 45° off the segment, A ~ U(0, 4) m/s²,
    /// ω ~ U(0.3, 0.6) rad/s, ρ_i = 0.7 m, clear of the start (3 m, first 2 s) and the goal
    /// (3 m, after 8 s).
    fn default() -> Self {
        Self {
            count: 5,
            crossing_fraction: [0.2, 0.8],
            scatter: 0.5,
            arrival_speed: 4.9,
            crossing_time_offset: 1.0,
            crossing_time_jitter: 0.5,
            speed: [2.0, 5.0],
            angle: [std::f64::consts::FRAC_PI_4, FRAC_PI_2],
            toward_start: false,
            accel_amplitude: [0.0, 4.0],
            omega: [0.3, 0.6],
            radius: 0.7,
            keep_clear: KeepClear::default(),
        }
    }
}

/// One explicit obstacle: the sinusoidal-acceleration trajectory of SPEC §4 given by its state
/// at `time` (`position`, `velocity`, and optionally `accel_amplitude`, `omega`, `phase`), or
/// a path through `waypoints` `[[t, x, y, z], …]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Radius ρ_i \[m\].
    pub radius: f64,
    /// Position at `time` \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    /// Velocity at `time` [m/s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<[f64; 3]>,
    /// The time at which `position` and `velocity` hold \[s\] (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<f64>,
    /// Acceleration amplitudes A per axis [m/s²] (default 0: constant velocity).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_amplitude: Option<[f64; 3]>,
    /// ω [rad/s] (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
    /// Phases φ per axis \[rad\] (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase: Option<[f64; 3]>,
    /// Timed waypoints `[t, x, y, z]` (s, m), strictly increasing in t.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waypoints: Option<Vec<[f64; 4]>>,
}

/// `obstacles`: `{"generator": {…}}` or a list of explicit obstacles (default: none).
#[derive(Clone, Debug, PartialEq)]
pub enum ObstaclesSpec {
    /// Drawn from the scenario seed.
    Generator(GeneratorSpec),
    /// These.
    List(Vec<ObstacleSpec>),
}

impl Default for ObstaclesSpec {
    fn default() -> Self {
        Self::List(Vec::new())
    }
}

impl Serialize for ObstaclesSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        match self {
            Self::Generator(g) => {
                let mut m = s.serialize_map(Some(1))?;
                m.serialize_entry("generator", g)?;
                m.end()
            }
            Self::List(l) => l.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for ObstaclesSpec {
    /// An object with the one key `generator`, or an array; read in place so that an error
    /// names the field (`obstacles.generator.speed`, `obstacles[1].radius`).
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = ObstaclesSpec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("{\"generator\": {…}} or a list of obstacles")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let Some(key) = map.next_key::<String>()? else {
                    return Err(de::Error::custom(
                        "an empty object: give {\"generator\": {…}} or a list",
                    ));
                };
                if key != "generator" {
                    return Err(de::Error::unknown_field(&key, &["generator"]));
                }
                let g: GeneratorSpec = map.next_value()?;
                if let Some(k) = map.next_key::<String>()? {
                    return Err(de::Error::unknown_field(&k, &["generator"]));
                }
                Ok(ObstaclesSpec::Generator(g))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut v = Vec::new();
                while let Some(o) = seq.next_element::<ObstacleSpec>()? {
                    if v.len() == MAX_OBSTACLES {
                        return Err(de::Error::custom(format!(
                            "more than {MAX_OBSTACLES} obstacles"
                        )));
                    }
                    v.push(o);
                }
                Ok(ObstaclesSpec::List(v))
            }
        }
        d.deserialize_any(V)
    }
}

fn default_vehicle() -> VehicleSpec {
    VehicleSpec::Preset("quad-x".into())
}

/// A scenario file (SPEC §5 *Scenario files*). Angles in rad, SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Name (in `summary.json` and `table.json`): 1–64 characters of `A–Z a–z 0–9 . _ -`.
    pub name: String,
    /// What the scenario tests (shown by `--help` for the built-ins).
    #[serde(default)]
    pub description: String,
    /// Start, hovering at rest.
    pub start: StartSpec,
    /// Goal ř \[m\].
    pub goal: [f64; 3],
    /// Desired heading ψ̌(t): `[[t, ψ], …]` (s, rad), strictly increasing in t; the first entry
    /// holds from t = 0.
    pub heading_profile: Vec<[f64; 2]>,
    /// Duration \[s\].
    pub duration: f64,
    /// A preset name (`quad-x`, `hex-x`) or a full vehicle parameter object (default `quad-x`).
    #[serde(default = "default_vehicle")]
    pub vehicle: VehicleSpec,
    /// The disturbance acting on the plant; null (or absent) for none.
    #[serde(default)]
    pub disturbance: Option<DisturbanceSpec>,
    /// What the controller and guidance assume (default: the product's bounds).
    #[serde(default)]
    pub bounds: BoundsSpec,
    /// How the guidance's fallback of (77) ranks candidates inside the CCO: `continuous`
    /// (default) or `grid` (the earlier tables' rule); `--params` and `--fallback` override it.
    #[serde(default)]
    pub fallback: Fallback,
    /// Obstacles (default: none).
    #[serde(default)]
    pub obstacles: ObstaclesSpec,
    /// What the guidance sees of the obstacles (default: perfect).
    #[serde(default)]
    pub sensing: SensingSpec,
}

fn check_finite3(field: &str, v: &[f64; 3], max_abs: f64) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite() && x.abs() <= max_abs) {
        Ok(())
    } else {
        Err(ScenarioError::field(
            field,
            format!("{v:?}: every entry must be finite and at most {max_abs} in magnitude"),
        ))
    }
}

/// A range `[lo, hi]` inside `[min, max]` with lo ≤ hi.
fn check_range2(field: &str, r: [f64; 2], min: f64, max: f64) -> Result<(), ScenarioError> {
    if !(r[0].is_finite() && r[1].is_finite()) {
        return Err(ScenarioError::field(field, "must be finite numbers"));
    }
    if r[0] > r[1] {
        return Err(ScenarioError::field(
            field,
            format!("[{}, {}] has lo > hi", r[0], r[1]),
        ));
    }
    if r[0] < min || r[1] > max {
        return Err(ScenarioError::field(
            field,
            format!("[{}, {}] must lie in [{min}, {max}]", r[0], r[1]),
        ));
    }
    Ok(())
}

impl GeneratorSpec {
    /// Checks every range (fields `obstacles.generator.…`); `rho_b` is the vehicle's radius.
    fn validate(&self, rho_b: f64) -> Result<(), ScenarioError> {
        let f = |name: &str| format!("obstacles.generator.{name}");
        ParamError::check_range(&f("count"), self.count as f64, 0.0, MAX_OBSTACLES as f64)?;
        check_range2(&f("crossing_fraction"), self.crossing_fraction, 0.0, 1.0)?;
        ParamError::check_range(&f("scatter"), self.scatter, 0.0, 1e3)?;
        ParamError::check_positive(&f("arrival_speed"), self.arrival_speed)?;
        ParamError::check_range(
            &f("crossing_time_offset"),
            self.crossing_time_offset,
            -MAX_DURATION,
            MAX_DURATION,
        )?;
        ParamError::check_range(
            &f("crossing_time_jitter"),
            self.crossing_time_jitter,
            0.0,
            MAX_DURATION,
        )?;
        check_range2(&f("speed"), self.speed, 0.0, MAX_RATE)?;
        check_range2(&f("angle"), self.angle, 0.0, FRAC_PI_2)?;
        // The rejection sampler of u_i needs a band that holds some directions: the fraction
        // of the sphere within it is cos(lo) − cos(hi).
        if self.angle[0].cos() - self.angle[1].cos() < 1e-3 {
            return Err(ScenarioError::field(
                f("angle"),
                format!(
                    "[{}, {}] holds too few directions (cos lo − cos hi < 1e-3)",
                    self.angle[0], self.angle[1]
                ),
            ));
        }
        check_range2(&f("accel_amplitude"), self.accel_amplitude, 0.0, MAX_RATE)?;
        check_range2(&f("omega"), self.omega, 0.0, MAX_RATE)?;
        if self.omega[0] <= 0.0 {
            return Err(ScenarioError::field(
                f("omega"),
                "must be > 0 (the trajectory divides by ω²)",
            ));
        }
        ParamError::check_positive_at_most(&f("radius"), self.radius, 100.0)?;
        let kc = &self.keep_clear;
        ParamError::check_range(
            &f("keep_clear.start_until"),
            kc.start_until,
            0.0,
            MAX_DURATION,
        )?;
        ParamError::check_range(&f("keep_clear.goal_radius"), kc.goal_radius, 0.0, 1e3)?;
        ParamError::check_range(
            &f("keep_clear.goal_after"),
            kc.goal_after,
            -MAX_DURATION,
            MAX_DURATION,
        )?;
        let inside = rho_b + self.radius;
        if !(kc.start_radius.is_finite() && kc.start_radius > inside && kc.start_radius <= 1e3) {
            return Err(ScenarioError::field(
                f("keep_clear.start_radius"),
                format!(
                    "is {}, must exceed ρ_b + ρ_i = {inside} m (at most 1000) so that no obstacle starts inside the vehicle",
                    kc.start_radius
                ),
            ));
        }
        Ok(())
    }
}

impl ObstacleSpec {
    /// The trajectory (checked by [`Self::validate`]).
    fn obstacle(&self) -> MovingObstacle {
        let motion = match &self.waypoints {
            Some(w) => Motion::Waypoints(WaypointPath::new(
                &w.iter()
                    .map(|p| (p[0], Vector3::new(p[1], p[2], p[3])))
                    .collect::<Vec<_>>(),
            )),
            None => Motion::Sinusoidal(SinusoidalMotion {
                crossing_r: Vector3::from(self.position.unwrap_or_default()),
                crossing_time: self.time.unwrap_or(0.0),
                crossing_velocity_r: Vector3::from(self.velocity.unwrap_or_default()),
                accel_amplitude: Vector3::from(self.accel_amplitude.unwrap_or_default()),
                omega: self.omega.unwrap_or(1.0),
                phase: Vector3::from(self.phase.unwrap_or_default()),
            }),
        };
        MovingObstacle {
            motion,
            radius: self.radius,
        }
    }

    /// Checks obstacle `i` (fields `obstacles[i].…`) and that it does not start inside the
    /// vehicle (radius `rho_b`, at `start`).
    fn validate(&self, i: usize, start: &Vector3<f64>, rho_b: f64) -> Result<(), ScenarioError> {
        let f = |name: &str| format!("obstacles[{i}].{name}");
        ParamError::check_positive_at_most(&f("radius"), self.radius, 100.0)?;
        let sinusoidal = [
            self.position.is_some(),
            self.velocity.is_some(),
            self.time.is_some(),
            self.accel_amplitude.is_some(),
            self.omega.is_some(),
            self.phase.is_some(),
        ];
        match &self.waypoints {
            Some(w) => {
                if sinusoidal.iter().any(|&x| x) {
                    return Err(ScenarioError::field(
                        format!("obstacles[{i}]"),
                        "give either waypoints or position and velocity, not both",
                    ));
                }
                if w.is_empty() || w.len() > MAX_WAYPOINTS {
                    return Err(ScenarioError::field(
                        f("waypoints"),
                        format!("has {} entries, allowed 1 to {MAX_WAYPOINTS}", w.len()),
                    ));
                }
                for (k, p) in w.iter().enumerate() {
                    let fk = format!("obstacles[{i}].waypoints[{k}]");
                    if !p.iter().all(|x| x.is_finite() && x.abs() <= MAX_COORDINATE) {
                        return Err(ScenarioError::field(fk, "must be finite numbers"));
                    }
                    if k > 0 && p[0] <= w[k - 1][0] {
                        return Err(ScenarioError::field(
                            fk,
                            "times must increase strictly from one waypoint to the next",
                        ));
                    }
                }
            }
            None => {
                let (Some(p), Some(v)) = (&self.position, &self.velocity) else {
                    return Err(ScenarioError::field(
                        format!("obstacles[{i}]"),
                        "needs position and velocity (or waypoints)",
                    ));
                };
                check_finite3(&f("position"), p, MAX_COORDINATE)?;
                check_finite3(&f("velocity"), v, MAX_RATE)?;
                if let Some(t) = self.time {
                    ParamError::check_range(&f("time"), t, -MAX_DURATION, MAX_DURATION)?;
                }
                if let Some(a) = &self.accel_amplitude {
                    check_finite3(&f("accel_amplitude"), a, MAX_RATE)?;
                }
                if let Some(w) = self.omega {
                    ParamError::check_positive_at_most(&f("omega"), w, MAX_RATE)?;
                }
                if let Some(ph) = &self.phase {
                    check_finite3(&f("phase"), ph, 1e3)?;
                }
            }
        }
        let d = (self.obstacle().position(0.0) - start).norm();
        let inside = rho_b + self.radius;
        if d <= inside {
            return Err(ScenarioError::field(
                format!("obstacles[{i}]"),
                format!(
                    "starts inside the vehicle: |r_i(0) − start| = {d:.3} m ≤ ρ_b + ρ_i = {inside} m"
                ),
            ));
        }
        Ok(())
    }
}

impl ScenarioSpec {
    /// Reads and checks a scenario file's text; the error names the field.
    pub fn parse(text: &str) -> Result<Self, ScenarioError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let spec: Self = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let field = if path == "." {
                "scenario".to_owned()
            } else {
                path
            };
            ScenarioError::field(field, e.into_inner().to_string())
        })?;
        spec.validate()?;
        Ok(spec)
    }

    /// A built-in by name, else the file at `name_or_path`.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some(kind) = ScenarioKind::from_name(name_or_path) {
            return Ok(kind.spec());
        }
        let text = std::fs::read_to_string(name_or_path).map_err(|source| ScenarioError::Read {
            path: format!(
                "{name_or_path} (not a built-in: {})",
                ScenarioKind::ALL.map(ScenarioKind::name).join(", ")
            ),
            source,
        })?;
        Self::parse(&text)
    }

    /// The file: every field, pretty-printed, ending in a newline (reads back to `self`).
    #[must_use]
    pub fn to_file(&self) -> String {
        serde_json::to_string_pretty(self).expect("a scenario serializes") + "\n"
    }

    /// The vehicle (preset or parameter object).
    pub fn vehicle(&self) -> Result<Vehicle, ScenarioError> {
        Ok(crate::service::validate::vehicle(&self.vehicle)?)
    }

    /// The disturbance acting on the plant.
    #[must_use]
    pub fn disturbance(&self) -> Arc<dyn Disturbance> {
        match &self.disturbance {
            Some(d) => Arc::new(Sinusoidal {
                force_amplitude_r: Vector3::from(d.force),
                torque_amplitude_b: Vector3::from(d.torque),
                omega: d.omega,
                phase: d.phase,
            }),
            None => Arc::new(NoDisturbance),
        }
    }

    /// The controller's parameters: Table 1 with the scenario's τ^max and K1.
    #[must_use]
    pub fn control_params(&self) -> ControlParams {
        ControlParams {
            tau_max: self.bounds.tau_max,
            gains: ControlGains {
                k1: self.bounds.k1,
                ..ControlGains::default()
            },
            ..ControlParams::default()
        }
    }

    /// The guidance parameters and the controller gains (which the guidance assumes too): the
    /// product's defaults with the scenario's bounds (f^max, ΔW̄, ε^r, ε^v, and K1), then
    /// `overrides` (the solve request's `params`, e.g. from `--params`, which may set h,
    /// gravity and K1–K3 as well) over them; checked, the field named `params.…` on error.
    pub fn flight_params(
        &self,
        overrides: Option<&serde_json::Value>,
    ) -> Result<(GuidanceParams, ControlGains), ScenarioError> {
        let b = &self.bounds;
        let mut merged = serde_json::json!({
            "f_max": b.f_max,
            "delta_w": b.delta_w,
            "epsilon_r": b.epsilon_r,
            "epsilon_v": b.epsilon_v,
            "k1": b.k1,
            "fallback": self.fallback,
        });
        if let Some(o) = overrides {
            let serde_json::Value::Object(o) = o else {
                return Err(ScenarioError::field(
                    "params",
                    "must be an object of parameter overrides",
                ));
            };
            for (k, v) in o {
                merged[k] = v.clone();
            }
        }
        Ok(crate::service::validate::flight_params(Some(&merged))?)
    }

    /// The rotor band the robust thrust test keeps the commands in (U ⊖ ΔU of SPEC §2 per
    /// rotor), for this vehicle and these bounds, and each rotor's thrust at hover.
    pub fn tightened_band(&self) -> Result<TightenedBand, ScenarioError> {
        let vehicle = self.vehicle()?;
        let (params, gains) = self.flight_params(None)?;
        let tables = crate::guidance::thrust::ThrustTables::new(&vehicle, &params, &gains);
        let (lower, upper) = tables.bounds();
        let g = gains.gravity;
        let mut hover = vec![0.0; vehicle.rotor_count()];
        vehicle.allocate(vehicle.mass() * g, &Vector3::zeros(), &mut hover);
        Ok(TightenedBand {
            lower: lower.to_vec(),
            upper: upper.to_vec(),
            hover,
        })
    }

    /// What a valid file may still get wrong: a disturbance beyond the bounds the controller
    /// and guidance assume, a tightened rotor band without hover (the CLI logs these).
    #[must_use]
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        let b = &self.bounds;
        if let Some(d) = &self.disturbance {
            let over =
                |amp: &[f64; 3], bound: &[f64; 3]| amp.iter().zip(bound).any(|(a, m)| a.abs() > *m);
            if over(&d.force, &b.f_max) || over(&d.torque, &b.tau_max) {
                out.push(
                    "the disturbance exceeds bounds.f_max or bounds.tau_max: Assumptions 3-4 do not hold, nor do the robust guarantees".to_owned(),
                );
            }
        }
        if let Ok(band) = self.tightened_band()
            && !band.holds_hover()
        {
            let what = if band.is_empty() {
                "is empty (the margins exceed half of F's width): robust runs are refused (empty_rotor_band)"
            } else {
                "does not hold hover: the robust guidance will find no feasible pair and hold its target"
            };
            out.push(format!(
                "the robust thrust test's rotor band (F less the margins of ΔF, 2K1 and ΔW̄: {}, hover {}) {what}",
                band.describe_limits(),
                band.describe_hover()
            ));
        }
        out
    }

    /// Whether the scenario has obstacles (`montecarlo --suite` flies those).
    #[must_use]
    pub fn has_obstacles(&self) -> bool {
        match &self.obstacles {
            ObstaclesSpec::Generator(g) => g.count > 0,
            ObstaclesSpec::List(l) => !l.is_empty(),
        }
    }

    /// Checks every field (called by [`Self::parse`]; call it after editing a spec in code).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let name_ok = !self.name.is_empty()
            && self.name.len() <= 64
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c));
        if !name_ok {
            return Err(ScenarioError::field(
                "name",
                format!("{:?}: 1–64 characters of A–Z a–z 0–9 . _ -", self.name),
            ));
        }
        check_finite3("start.position", &self.start.position, MAX_COORDINATE)?;
        ParamError::check_range("start.heading", self.start.heading, -1e3, 1e3)?;
        check_finite3("goal", &self.goal, MAX_COORDINATE)?;
        let start = Vector3::from(self.start.position);
        if (Vector3::from(self.goal) - start).norm() < 1e-3 {
            return Err(ScenarioError::field(
                "goal",
                "must lie at least 1 mm from start.position",
            ));
        }
        let n = self.heading_profile.len();
        if n == 0 || n > MAX_HEADING_ENTRIES {
            return Err(ScenarioError::field(
                "heading_profile",
                format!("has {n} entries, allowed 1 to {MAX_HEADING_ENTRIES}"),
            ));
        }
        for (k, e) in self.heading_profile.iter().enumerate() {
            let f = format!("heading_profile[{k}]");
            if !(e[0].is_finite() && e[0] >= 0.0 && e[1].is_finite() && e[1].abs() <= 1e3) {
                return Err(ScenarioError::field(
                    f,
                    "needs a finite time ≥ 0 and a finite heading",
                ));
            }
            if k > 0 && e[0] <= self.heading_profile[k - 1][0] {
                return Err(ScenarioError::field(
                    f,
                    "times must increase strictly from one entry to the next",
                ));
            }
        }
        ParamError::check_positive_at_most("duration", self.duration, MAX_DURATION)?;
        let vehicle = self.vehicle()?;
        if let Some(d) = &self.disturbance {
            check_finite3("disturbance.force", &d.force, 1e3)?;
            check_finite3("disturbance.torque", &d.torque, 1e3)?;
            ParamError::check_range("disturbance.omega", d.omega, 0.0, 1e4)?;
            ParamError::check_range("disturbance.phase", d.phase, -1e3, 1e3)?;
        }
        let b = &self.bounds;
        for (name, v) in [
            ("bounds.f_max", &b.f_max),
            ("bounds.tau_max", &b.tau_max),
            ("bounds.delta_w", &b.delta_w),
        ] {
            for (i, &x) in v.iter().enumerate() {
                ParamError::check_range(&format!("{name}[{i}]"), x, 0.0, f64::INFINITY)?;
            }
        }
        ParamError::check_range("bounds.epsilon_r", b.epsilon_r, 0.0, f64::INFINITY)?;
        ParamError::check_range("bounds.epsilon_v", b.epsilon_v, 0.0, f64::INFINITY)?;
        // K1 against (24) for this vehicle.
        let c = self.control_params();
        AttitudeController::from_params(&c, &vehicle).map_err(|e| {
            let e = RequestError::from(e);
            ScenarioError::field(format!("bounds.{}", e.field), e.problem)
        })?;
        self.flight_params(None)?;
        match &self.obstacles {
            ObstaclesSpec::Generator(g) => g.validate(vehicle.radius())?,
            ObstaclesSpec::List(list) => {
                for (i, o) in list.iter().enumerate() {
                    o.validate(i, &start, vehicle.radius())?;
                }
            }
        }
        self.sensing.validate()?;
        Ok(())
    }

    /// The scenario for seed `seed`: the generator's obstacles drawn from it (an explicit list
    /// is the same for every seed).
    pub fn instantiate(&self, seed: u64) -> Result<Scenario, ScenarioError> {
        let start_r = Vector3::from(self.start.position);
        let goal_r = Vector3::from(self.goal);
        let obstacles = match &self.obstacles {
            ObstaclesSpec::Generator(g) => {
                generate_obstacles(g, seed, &start_r, &goal_r, self.duration)?
            }
            ObstaclesSpec::List(list) => list.iter().map(ObstacleSpec::obstacle).collect(),
        };
        Ok(Scenario {
            name: self.name.clone(),
            start_r,
            start_psi: self.start.heading,
            goal_r,
            heading_profile: self.heading_profile.iter().map(|e| (e[0], e[1])).collect(),
            duration: self.duration,
            obstacles,
        })
    }
}

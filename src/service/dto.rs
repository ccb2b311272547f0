//! The solve request and response of SPEC §5, with validation that names the field and the
//! problem. Shared by `ccoguide solve` and (later) the HTTP service.
//!
//! Limits (a request over them is rejected): velocity samples ≤ [`MAX_REQUEST_VELOCITIES`],
//! heading samples ≤ [`MAX_REQUEST_HEADINGS`], obstacles ≤ [`MAX_REQUEST_OBSTACLES`], grid steps
//! round(horizon / time_step) ≤ [`crate::guidance::prediction::MAX_GRID_STEPS`].

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::ParamError;
use crate::guidance::backend::{BackendKind, Evaluator, Used};
use crate::guidance::cco::Obstacle;
use crate::guidance::preferred::preferred_velocity;
use crate::guidance::samples::{bridge_headings, bridge_velocities};
use crate::guidance::session::{DEFAULT_BRIDGE, SampleSet, SampleSpec};
use crate::guidance::solver::{Counts, Solution, Target};
use crate::guidance::{Guidance, GuidanceParams, Mode, OwnedProblem};
use crate::math::filter::ReferenceState;
use crate::model::vehicle::{Vehicle, VehicleParams};

/// Most velocity samples in one request (v_pref is added to them).
pub const MAX_REQUEST_VELOCITIES: usize = 65_536;
/// Most heading samples in one request.
pub const MAX_REQUEST_HEADINGS: usize = 1_024;
/// Most obstacles in one request.
pub const MAX_REQUEST_OBSTACLES: usize = 1_024;

/// A request's bad input: the field (as a JSON path) and the problem.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct RequestError {
    /// JSON path of the field, e.g. `samples.time_step` or `obstacles[2].radius`.
    pub field: String,
    /// What is wrong with it.
    pub problem: String,
}

impl RequestError {
    fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            problem: problem.into(),
        }
    }
}

impl From<ParamError> for RequestError {
    fn from(e: ParamError) -> Self {
        match &e {
            ParamError::OutOfRange { name, .. }
            | ParamError::Length { name, .. }
            | ParamError::Invalid { name, .. } => Self::new(name.clone(), e.to_string()),
        }
    }
}

/// A vehicle preset name or a full parameter object.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum VehicleSpec {
    /// A preset name (`quad-x`).
    Preset(String),
    /// A full parameter object.
    Params(VehicleParams),
}

impl<'de> Deserialize<'de> for VehicleSpec {
    /// A string is a preset name; an object is a [`VehicleParams`], deserialized in place so
    /// that an error names the offending field (`vehicle.mass`, `vehicle.colour`, …).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = VehicleSpec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a preset name or a vehicle parameter object")
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<Self::Value, E> {
                Ok(VehicleSpec::Preset(s.to_owned()))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<Self::Value, A::Error> {
                VehicleParams::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(VehicleSpec::Params)
            }
        }
        d.deserialize_any(V)
    }
}

impl Default for VehicleSpec {
    fn default() -> Self {
        Self::Preset("quad-x".into())
    }
}

/// Filter state rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceDto {
    /// (r̄, r̄', …, r̄^(h+1)), h + 2 rows of 3 [m, m/s, …].
    pub position: Vec<[f64; 3]>,
    /// (ψ̄, …, ψ̄^(h−1)), h entries [rad, rad/s, …].
    pub heading: Vec<f64>,
}

/// Desired position and heading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesiredDto {
    /// ř \[m\].
    pub position: [f64; 3],
    /// ψ̌ \[rad\]; the current heading command when absent.
    #[serde(default)]
    pub heading: Option<f64>,
}

/// One obstacle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleDto {
    /// Position \[m\].
    pub position: [f64; 3],
    /// Velocity [m/s].
    pub velocity: [f64; 3],
    /// Radius \[m\] (≥ 0).
    pub radius: f64,
    /// Acceleration bound [m/s²] (≥ 0; 0 when absent: a stateless solve cannot estimate it,
    /// a session does, eqs 56–58).
    #[serde(default)]
    pub accel_bound: f64,
}

/// A count or an explicit list.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum CountOrList<T> {
    /// This many samples.
    Count(usize),
    /// These samples.
    List(Vec<T>),
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for CountOrList<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for V<T> {
            type Value = CountOrList<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a sample count (a non-negative integer) or a list of samples")
            }
            fn visit_u64<E: serde::de::Error>(self, n: u64) -> Result<Self::Value, E> {
                usize::try_from(n)
                    .map(CountOrList::Count)
                    .map_err(|_| E::custom("count too large"))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Self::Value, A::Error> {
                let mut v =
                    Vec::with_capacity(seq.size_hint().unwrap_or(0).min(MAX_REQUEST_VELOCITIES));
                while let Some(x) = seq.next_element()? {
                    v.push(x);
                }
                Ok(CountOrList::List(v))
            }
        }
        d.deserialize_any(V(std::marker::PhantomData))
    }
}

/// Sampling of a request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplesDto {
    /// Velocity samples: a count (uniform in the ball, seeded) or a list of [x, y, z] [m/s].
    pub velocity: CountOrList<[f64; 3]>,
    /// Heading samples: a count (equally spaced in (−π, π]) or a list \[rad\].
    pub heading: CountOrList<f64>,
    /// Seed of the velocity samples.
    pub seed: u64,
    /// Grid step Δ \[s\].
    pub time_step: f64,
    /// Bridge steps: the held target (`previous_target`, else the reference velocity and
    /// heading) and this many points toward v_pref and ψ̌ are added to the samples (0: none).
    pub bridge: usize,
}

impl Default for SamplesDto {
    fn default() -> Self {
        Self {
            velocity: CountOrList::Count(800),
            heading: CountOrList::Count(50),
            seed: 7,
            time_step: 0.05,
            bridge: DEFAULT_BRIDGE,
        }
    }
}

/// A previous target for the hold fallback.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetDto {
    /// v* [m/s].
    pub velocity: [f64; 3],
    /// ψ* \[rad\].
    pub heading: f64,
}

/// The solve request of SPEC §5.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolveRequest {
    /// Guidance mode (default `robust`).
    #[serde(default = "default_mode")]
    pub mode: Mode,
    /// Vehicle preset or parameters (default `quad-x`).
    #[serde(default)]
    pub vehicle: VehicleSpec,
    /// Filter state at the tick.
    pub reference: ReferenceDto,
    /// Desired position and heading.
    pub desired: DesiredDto,
    /// Obstacles.
    #[serde(default)]
    pub obstacles: Vec<ObstacleDto>,
    /// Sampling.
    #[serde(default)]
    pub samples: SamplesDto,
    /// Evaluator.
    #[serde(default)]
    pub backend: BackendKind,
    /// Whether to return the per-sample results (evaluates every pair).
    #[serde(default)]
    pub diagnostics: bool,
    /// What the hold fallback holds.
    #[serde(default)]
    pub previous_target: Option<TargetDto>,
    /// Guidance parameter overrides by name.
    #[serde(default)]
    pub params: Option<serde_json::Value>,
}

fn default_mode() -> Mode {
    Mode::Robust
}

/// Per-sample diagnostics of a response.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Diagnostics {
    /// Velocity samples, v_pref last [m/s].
    pub velocity_samples: Vec<[f64; 3]>,
    /// CCO membership per velocity sample.
    pub in_cco: Vec<bool>,
    /// t_col per velocity sample \[s\] (null outside the CCO).
    pub t_col: Vec<Option<f64>>,
    /// First feasible heading (index into `heading_samples`) per velocity sample.
    pub first_feasible_heading: Vec<Option<usize>>,
    /// Heading samples \[rad\].
    pub heading_samples: Vec<f64>,
    /// v_pref [m/s].
    pub preferred_velocity: [f64; 3],
}

/// The solve response of SPEC §5.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SolveResponse {
    /// v* [m/s].
    pub target_velocity: [f64; 3],
    /// ψ* \[rad\] (unwrapped near the heading command).
    pub target_heading: f64,
    /// `collision_free`, `max_time_to_collision` or `no_feasible_sample`.
    pub outcome: String,
    /// t_col of the chosen velocity \[s\] for `max_time_to_collision`, else null.
    pub time_to_collision: Option<f64>,
    /// Sample counts (`outside_cco` and `feasible_pairs` are null unless every pair was
    /// evaluated).
    pub counts: Counts,
    /// Evaluator used.
    pub backend: String,
    /// GPU adapter name when the GPU was used.
    pub adapter: Option<String>,
    /// Solve time \[µs\].
    pub elapsed_us: f64,
    /// Per-sample results with `"diagnostics": true`.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<Diagnostics>,
}

fn finite3(field: &str, v: &[f64; 3]) -> Result<Vector3<f64>, RequestError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(Vector3::from(*v))
    } else {
        Err(RequestError::new(field, "must be finite numbers"))
    }
}

/// Accepts a velocity inside the sample ball of the mode (V ⊖ B(0, ε^v), or V), to 1e-9.
fn within_speed(field: &str, v: Vector3<f64>, limit: f64) -> Result<Vector3<f64>, RequestError> {
    if v.norm() <= limit * (1.0 + 1e-9) {
        Ok(v)
    } else {
        Err(RequestError::new(
            field,
            format!(
                "speed {} m/s exceeds the mode's sample ball radius {limit} m/s",
                v.norm()
            ),
        ))
    }
}

fn finite(field: &str, x: f64) -> Result<f64, RequestError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(RequestError::new(field, "must be a finite number"))
    }
}

/// Parses a request from JSON text, naming the offending field on failure.
pub fn parse_request(text: &str) -> Result<SolveRequest, RequestError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." {
            "request".to_owned()
        } else {
            path
        };
        RequestError::new(field, e.into_inner().to_string())
    })
}

/// A validated request, ready to solve.
#[derive(Debug)]
pub struct Prepared {
    /// Mode.
    pub mode: Mode,
    /// Parameters after the overrides.
    pub params: GuidanceParams,
    /// Vehicle.
    pub vehicle: Vehicle,
    /// The tick's problem (samples with the bridge, without v_pref).
    pub problem: OwnedProblem,
    /// Grid step \[s\].
    pub time_step: f64,
    /// Evaluator.
    pub backend: BackendKind,
    /// Whether to evaluate every pair and return diagnostics.
    pub diagnostics: bool,
}

impl SolveRequest {
    /// Validates every field (finite numbers, lengths, signs, limits) and builds the problem.
    pub fn prepare(&self) -> Result<Prepared, RequestError> {
        let mut params = GuidanceParams::default();
        if let Some(overrides) = &self.params {
            let mut merged = serde_json::to_value(&params).expect("params serialize");
            let serde_json::Value::Object(map) = overrides else {
                return Err(RequestError::new(
                    "params",
                    "must be an object of parameter overrides",
                ));
            };
            for (k, v) in map {
                if merged.get(k).is_none() {
                    return Err(RequestError::new(
                        format!("params.{k}"),
                        "unknown parameter (known: h, tau_p, tau_psi, horizon, epsilon_r, epsilon_v, v_max, gravity, k1, k2, k3, f_max, delta_w, k_pref)",
                    ));
                }
                merged[k] = v.clone();
            }
            params = serde_path_to_error::deserialize(merged).map_err(|e| {
                RequestError::new(format!("params.{}", e.path()), e.into_inner().to_string())
            })?;
        }
        params
            .validate()
            .map_err(|e| prefix("params", RequestError::from(e)))?;
        let h = params.h;
        let speed_limit = params.speed_limit(self.mode);

        let vehicle = match &self.vehicle {
            VehicleSpec::Preset(name) => {
                Vehicle::preset(name).map_err(|e| RequestError::new("vehicle", e.to_string()))?
            }
            VehicleSpec::Params(p) => {
                Vehicle::new(p).map_err(|e| prefix("vehicle", RequestError::from(e)))?
            }
        };

        if self.reference.position.len() != h + 2 {
            return Err(RequestError::new(
                "reference.position",
                format!(
                    "has {} rows, expected h + 2 = {} (r̄ … r̄^(h+1))",
                    self.reference.position.len(),
                    h + 2
                ),
            ));
        }
        if self.reference.heading.len() != h {
            return Err(RequestError::new(
                "reference.heading",
                format!(
                    "has {} entries, expected h = {h} (ψ̄ … ψ̄^(h−1))",
                    self.reference.heading.len()
                ),
            ));
        }
        let mut position = Vec::with_capacity(h + 2);
        for (i, row) in self.reference.position.iter().enumerate() {
            position.push(finite3(&format!("reference.position[{i}]"), row)?);
        }
        let mut heading = Vec::with_capacity(h);
        for (i, &x) in self.reference.heading.iter().enumerate() {
            heading.push(finite(&format!("reference.heading[{i}]"), x)?);
        }
        let reference = ReferenceState { position, heading };

        let goal_r = finite3("desired.position", &self.desired.position)?;
        let desired_heading = match self.desired.heading {
            Some(x) => finite("desired.heading", x)?,
            None => reference.heading[0],
        };

        if self.obstacles.len() > MAX_REQUEST_OBSTACLES {
            return Err(RequestError::new(
                "obstacles",
                format!(
                    "has {} entries, at most {MAX_REQUEST_OBSTACLES} allowed",
                    self.obstacles.len()
                ),
            ));
        }
        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        for (i, o) in self.obstacles.iter().enumerate() {
            let f = |name: &str| format!("obstacles[{i}].{name}");
            let radius = finite(&f("radius"), o.radius)?;
            if radius < 0.0 {
                return Err(RequestError::new(
                    f("radius"),
                    format!("is {radius}, must be >= 0"),
                ));
            }
            let accel_bound = finite(&f("accel_bound"), o.accel_bound)?;
            if accel_bound < 0.0 {
                return Err(RequestError::new(
                    f("accel_bound"),
                    format!("is {accel_bound}, must be >= 0"),
                ));
            }
            obstacles.push(Obstacle {
                position_r: finite3(&f("position"), &o.position)?,
                velocity_r: finite3(&f("velocity"), &o.velocity)?,
                radius,
                accel_bound,
            });
        }

        let s = &self.samples;
        let time_step = finite("samples.time_step", s.time_step)?;
        if time_step <= 0.0 {
            return Err(RequestError::new(
                "samples.time_step",
                format!("is {time_step}, must be > 0"),
            ));
        }
        let velocity = match &s.velocity {
            CountOrList::Count(n) => {
                if *n > MAX_REQUEST_VELOCITIES {
                    return Err(RequestError::new(
                        "samples.velocity",
                        format!("is {n}, at most {MAX_REQUEST_VELOCITIES} allowed"),
                    ));
                }
                SampleSet::Count(*n)
            }
            CountOrList::List(list) => {
                if list.len() > MAX_REQUEST_VELOCITIES {
                    return Err(RequestError::new(
                        "samples.velocity",
                        format!(
                            "has {} entries, at most {MAX_REQUEST_VELOCITIES} allowed",
                            list.len()
                        ),
                    ));
                }
                let mut v = Vec::with_capacity(list.len());
                for (i, x) in list.iter().enumerate() {
                    let field = format!("samples.velocity[{i}]");
                    v.push(within_speed(&field, finite3(&field, x)?, speed_limit)?);
                }
                SampleSet::List(v)
            }
        };
        let heading_set = match &s.heading {
            CountOrList::Count(n) => {
                if *n == 0 || *n > MAX_REQUEST_HEADINGS {
                    return Err(RequestError::new(
                        "samples.heading",
                        format!("is {n}, must be in [1, {MAX_REQUEST_HEADINGS}]"),
                    ));
                }
                SampleSet::Count(*n)
            }
            CountOrList::List(list) => {
                if list.is_empty() || list.len() > MAX_REQUEST_HEADINGS {
                    return Err(RequestError::new(
                        "samples.heading",
                        format!(
                            "has {} entries, must have 1 to {MAX_REQUEST_HEADINGS}",
                            list.len()
                        ),
                    ));
                }
                for (i, &x) in list.iter().enumerate() {
                    finite(&format!("samples.heading[{i}]"), x)?;
                }
                SampleSet::List(list.clone())
            }
        };
        let spec = SampleSpec {
            velocity,
            heading: heading_set,
            seed: s.seed,
            time_step,
            bridge: s.bridge,
        };
        // The grid must fit the horizon (checked here, before any backend is opened).
        crate::guidance::prediction::GridTables::steps_for(&params, time_step)
            .map_err(RequestError::from)?;
        if s.bridge > 64 {
            return Err(RequestError::new(
                "samples.bridge",
                format!("is {}, at most 64 allowed", s.bridge),
            ));
        }
        let (mut velocity_samples, mut heading_samples) = spec
            .build(params.speed_limit(self.mode), 0)
            .map_err(RequestError::from)?;

        let previous_target = match &self.previous_target {
            Some(t) => {
                let heading = finite("previous_target.heading", t.heading)?;
                if heading.abs() > 1e6 {
                    return Err(RequestError::new(
                        "previous_target.heading",
                        format!("is {heading}, |heading| must be <= 1e6 rad"),
                    ));
                }
                let v = finite3("previous_target.velocity", &t.velocity)?;
                Some(Target {
                    velocity_r: within_speed("previous_target.velocity", v, speed_limit)?,
                    heading,
                })
            }
            None => None,
        };
        if s.bridge > 0 {
            let hold = previous_target.unwrap_or(Target {
                velocity_r: reference.position[1],
                heading: reference.heading[0],
            });
            let v_pref = preferred_velocity(
                &reference.position[0],
                &goal_r,
                params.speed_limit(self.mode),
                params.k_pref,
            );
            velocity_samples.extend(bridge_velocities(
                &hold.velocity_r,
                &v_pref,
                s.bridge,
                speed_limit,
            ));
            heading_samples.extend(bridge_headings(hold.heading, desired_heading, s.bridge));
        }
        Ok(Prepared {
            mode: self.mode,
            params,
            vehicle,
            problem: OwnedProblem {
                reference,
                goal_r,
                desired_heading,
                obstacles,
                velocity_samples,
                heading_samples,
                previous_target,
            },
            time_step,
            backend: self.backend,
            diagnostics: self.diagnostics,
        })
    }
}

fn prefix(p: &str, e: RequestError) -> RequestError {
    RequestError::new(format!("{p}.{}", e.field), e.problem)
}

impl Prepared {
    /// Solves the request with `evaluator` (the GPU evaluates every pair; the CPU runs the
    /// early exit, or every pair with diagnostics).
    pub fn solve(&self, evaluator: &mut Evaluator) -> Result<SolveResponse, RequestError> {
        let mut guidance = Guidance::new(
            self.mode,
            self.params.clone(),
            &self.vehicle,
            self.time_step,
        )
        .map_err(RequestError::from)?;
        let problem = self.problem.problem();
        let (sol, used) = evaluator.solve(&mut guidance, &problem, self.diagnostics);
        let mut resp = response(&sol, &self.problem.heading_samples, &used);
        if !self.diagnostics {
            resp.diagnostics = None;
        }
        Ok(resp)
    }
}

/// The response for a solution answered by `used`.
#[must_use]
pub fn response(sol: &Solution, heading_samples: &[f64], used: &Used) -> SolveResponse {
    let v3 = |v: &Vector3<f64>| [v.x, v.y, v.z];
    SolveResponse {
        target_velocity: v3(&sol.target.velocity_r),
        target_heading: sol.target.heading,
        outcome: sol.outcome.name().to_owned(),
        time_to_collision: sol.time_to_collision,
        counts: sol.counts,
        backend: used.backend.name().to_owned(),
        adapter: used.adapter.clone(),
        elapsed_us: sol.elapsed_us,
        diagnostics: sol.evaluation.as_ref().map(|e| Diagnostics {
            velocity_samples: e.velocity_samples.iter().map(v3).collect(),
            in_cco: e.in_cco.clone(),
            t_col: e.t_col.clone(),
            first_feasible_heading: e.first_feasible_heading.clone(),
            heading_samples: heading_samples.to_vec(),
            preferred_velocity: v3(&sol.preferred_velocity),
        }),
    }
}

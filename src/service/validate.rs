//! Validation of the JSON types of [`super::wire`]: every field checked (finite numbers,
//! lengths, signs, limits) before anything is built, with a message that names the field as a
//! JSON path (`samples.time_step`, `obstacles[2].radius`). Shared by `ccoguide solve`, the HTTP
//! handlers and the in-process transport of `sim`, so all three answer alike.
//!
//! Limits (a request over them is rejected): velocity samples (uniform + local) ≤
//! [`MAX_REQUEST_VELOCITIES`], heading samples ≤ [`MAX_REQUEST_HEADINGS`], obstacles ≤
//! [`MAX_REQUEST_OBSTACLES`], bridge steps ≤ [`crate::guidance::samples::MAX_BRIDGE`],
//! work ≤ [`MAX_PAIR_STEPS`] pair-steps, grid steps round(horizon /
//! time_step) ≤ [`crate::guidance::prediction::MAX_GRID_STEPS`].

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::de::DeserializeOwned;

use super::wire::{
    CountOrList, CreateSessionRequest, Diagnostics, ReferenceDto, ResolvedSamplesDto, SamplesDto,
    SessionTickRequest, SolveRequest, SolveResponse, StateDto, TargetDto, TickReferenceDto,
    TickResponse, TrackedObstacleDto, VehicleSpec,
};
use crate::error::ParamError;
use crate::guidance::backend::{BackendKind, Used};
use crate::guidance::cco::Obstacle;
use crate::guidance::params::ObstacleTracking;
use crate::guidance::samples::{SampleSet, SampleSpec};
use crate::guidance::session::{ObservedObstacle, TickInput, TickOutput};
use crate::guidance::solver::{Solution, Target};
use crate::guidance::{GuidanceParams, GuidanceTables, Mode, OwnedProblem};
use crate::math::filter::ReferenceState;
use crate::model::plant::PlantState;
use crate::model::vehicle::Vehicle;

/// Most velocity samples (uniform + local) in one request (v_pref and the bridge are added).
pub const MAX_REQUEST_VELOCITIES: usize = 65_536;
/// Most heading samples in one request.
pub const MAX_REQUEST_HEADINGS: usize = 1_024;
/// Most obstacles in one request.
pub const MAX_REQUEST_OBSTACLES: usize = 1_024;
/// Longest obstacle id \[bytes\].
pub const MAX_OBSTACLE_ID: usize = 128;
/// Most pair-steps (velocity × heading samples × grid points) in one problem: 65 536 × 640 ×
/// 101, or 65 536 × 64 × 1 001 (about a second of every core here at worst).
pub const MAX_PAIR_STEPS: u64 = 1 << 32;
/// Largest |heading| accepted for a held target \[rad\].
const MAX_HEADING_ABS: f64 = 1e6;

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
    /// An error of `field`.
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            problem: problem.into(),
        }
    }

    fn prefixed(self, p: &str) -> Self {
        Self::new(format!("{p}.{}", self.field), self.problem)
    }
}

impl From<ParamError> for RequestError {
    /// The field is the parameter's name; the problem says the rest (not the name again).
    fn from(e: ParamError) -> Self {
        match e {
            ParamError::OutOfRange {
                name,
                value,
                allowed,
            } => Self::new(name, format!("is {value}, out of range: allowed {allowed}")),
            ParamError::Length {
                name,
                expected,
                got,
            } => Self::new(name, format!("has {got} entries, expected {expected}")),
            ParamError::Invalid { name, reason } => Self::new(name, reason),
        }
    }
}

/// Parses a JSON body into `T`, naming the offending field on failure (`request` for the
/// whole body: not JSON, not an object, truncated, too deeply nested).
pub fn parse<T: DeserializeOwned>(text: &str) -> Result<T, RequestError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| path_error(e, None))
}

/// A deserialization error as the field it happened at: the JSON path, under `prefix` when
/// given (the whole value is `prefix`, or `request`).
fn path_error<E: std::fmt::Display>(
    e: serde_path_to_error::Error<E>,
    prefix: Option<&str>,
) -> RequestError {
    let path = e.path().to_string();
    let field = match (path.as_str(), prefix) {
        (".", None) => "request".to_owned(),
        (".", Some(p)) => p.to_owned(),
        (_, None) => path,
        (_, Some(p)) => format!("{p}.{path}"),
    };
    RequestError::new(field, e.into_inner().to_string())
}

/// Converts a parsed JSON value into `T`, naming the offending field under `prefix` (a batch
/// element: `[3]`).
pub fn from_value<T: DeserializeOwned>(
    value: serde_json::Value,
    prefix: &str,
) -> Result<T, RequestError> {
    serde_path_to_error::deserialize(value).map_err(|e| path_error(e, Some(prefix)))
}

/// Parses a solve request from JSON text.
pub fn parse_request(text: &str) -> Result<SolveRequest, RequestError> {
    parse(text)
}

fn finite3(field: &str, v: &[f64; 3]) -> Result<Vector3<f64>, RequestError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(Vector3::from(*v))
    } else {
        Err(RequestError::new(field, "must be finite numbers"))
    }
}

fn finite(field: &str, x: f64) -> Result<f64, RequestError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(RequestError::new(field, "must be a finite number"))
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

/// The guidance parameters: the defaults with the request's overrides by name.
pub fn guidance_params(
    overrides: Option<&serde_json::Value>,
) -> Result<GuidanceParams, RequestError> {
    let mut params = GuidanceParams::default();
    if let Some(overrides) = overrides {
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
        .map_err(|e| RequestError::from(e).prefixed("params"))?;
    Ok(params)
}

/// The vehicle of a request.
pub fn vehicle(spec: &VehicleSpec) -> Result<Vehicle, RequestError> {
    match spec {
        VehicleSpec::Preset(name) => {
            Vehicle::preset(name).map_err(|e| RequestError::new("vehicle", e.to_string()))
        }
        VehicleSpec::Params(p) => {
            Vehicle::new(p).map_err(|e| RequestError::from(e).prefixed("vehicle"))
        }
    }
}

/// The sample sets of a request: the preset (default `default`) with the explicit fields
/// over it, every field checked for a problem whose sample ball has radius `speed_limit`.
pub fn sample_spec(s: &SamplesDto, speed_limit: f64) -> Result<SampleSpec, RequestError> {
    let mut spec = s.preset.unwrap_or_default().spec();
    if let Some(v) = &s.velocity {
        spec.velocity = match v {
            CountOrList::Count(n) => SampleSet::Count(*n),
            CountOrList::List(list) => {
                SampleSet::List(list.iter().map(|x| Vector3::from(*x)).collect())
            }
        };
    }
    if let Some(n) = s.local {
        spec.local = n;
    }
    if let Some(r) = s.local_radius {
        spec.local_radius = r;
    }
    if let Some(h) = &s.heading {
        spec.heading = match h {
            CountOrList::Count(n) => SampleSet::Count(*n),
            CountOrList::List(list) => SampleSet::List(list.clone()),
        };
    }
    if let Some(seed) = s.seed {
        spec.seed = seed;
    }
    if let Some(dt) = s.time_step {
        spec.time_step = dt;
    }
    if let Some(b) = s.bridge {
        spec.bridge = b;
    }
    // The request's limits (tighter than the library's), then the library's own checks.
    let drawn = spec.velocity.len().saturating_add(spec.local);
    if drawn > MAX_REQUEST_VELOCITIES {
        return Err(RequestError::new(
            if spec.velocity.len() > MAX_REQUEST_VELOCITIES || spec.local == 0 {
                "samples.velocity"
            } else {
                "samples.local"
            },
            format!(
                "{} uniform + {} local velocity samples, at most {MAX_REQUEST_VELOCITIES} allowed",
                spec.velocity.len(),
                spec.local
            ),
        ));
    }
    let n_h = spec.heading.len();
    if n_h == 0 || n_h > MAX_REQUEST_HEADINGS {
        return Err(RequestError::new(
            "samples.heading",
            format!("{n_h} heading samples, must be 1 to {MAX_REQUEST_HEADINGS}"),
        ));
    }
    spec.validate(speed_limit).map_err(RequestError::from)?;
    Ok(spec)
}

/// Pair-steps of a problem with these samples: (velocity samples + local + bridge + v_pref) ×
/// (headings + bridge) × grid points; the evaluator's work is at most proportional to it.
fn pair_steps(spec: &SampleSpec, grid_steps: usize) -> u64 {
    let n_v = (spec.velocity.len() + spec.local + spec.bridge + 2) as u64;
    let n_h = (spec.heading.len() + spec.bridge + 1) as u64;
    n_v * n_h * (grid_steps as u64 + 1)
}

/// The grid of `samples` fits the horizon, and the problem's work stays under
/// [`MAX_PAIR_STEPS`]; the work in pair-steps.
fn check_work(params: &GuidanceParams, samples: &SampleSpec) -> Result<u64, RequestError> {
    let k = crate::guidance::prediction::GridTables::steps_for(params, samples.time_step)
        .map_err(RequestError::from)?;
    let work = pair_steps(samples, k);
    if work > MAX_PAIR_STEPS {
        return Err(RequestError::new(
            "samples",
            format!(
                "velocity × heading samples × grid points = {work}, at most {MAX_PAIR_STEPS} allowed (fewer samples, or a coarser samples.time_step)"
            ),
        ));
    }
    Ok(work)
}

/// What the service reports of a resolved sample spec.
#[must_use]
pub fn resolved_samples(spec: &SampleSpec) -> ResolvedSamplesDto {
    ResolvedSamplesDto {
        preset: spec.preset.name().to_owned(),
        velocity: spec.velocity.len(),
        local: spec.local,
        local_radius: spec.local_radius,
        heading: spec.heading.len(),
        bridge: spec.bridge,
        seed: spec.seed,
        time_step: spec.time_step,
    }
}

fn reference_state(dto: &ReferenceDto, h: usize) -> Result<ReferenceState, RequestError> {
    if dto.position.len() != h + 2 {
        return Err(RequestError::new(
            "reference.position",
            format!(
                "has {} rows, expected h + 2 = {} (r̄ … r̄^(h+1))",
                dto.position.len(),
                h + 2
            ),
        ));
    }
    if dto.heading.len() != h {
        return Err(RequestError::new(
            "reference.heading",
            format!(
                "has {} entries, expected h = {h} (ψ̄ … ψ̄^(h−1))",
                dto.heading.len()
            ),
        ));
    }
    let mut position = Vec::with_capacity(h + 2);
    for (i, row) in dto.position.iter().enumerate() {
        position.push(finite3(&format!("reference.position[{i}]"), row)?);
    }
    let mut heading = Vec::with_capacity(h);
    for (i, &x) in dto.heading.iter().enumerate() {
        heading.push(finite(&format!("reference.heading[{i}]"), x)?);
    }
    Ok(ReferenceState { position, heading })
}

/// The wire form of a filter state.
#[must_use]
pub fn reference_dto(r: &ReferenceState) -> ReferenceDto {
    ReferenceDto {
        position: r.position.iter().map(|v| [v.x, v.y, v.z]).collect(),
        heading: r.heading.clone(),
    }
}

fn radius(field: &str, r: f64) -> Result<f64, RequestError> {
    let r = finite(field, r)?;
    if r < 0.0 {
        return Err(RequestError::new(field, format!("is {r}, must be >= 0")));
    }
    Ok(r)
}

fn obstacle_count(n: usize) -> Result<(), RequestError> {
    if n > MAX_REQUEST_OBSTACLES {
        return Err(RequestError::new(
            "obstacles",
            format!("has {n} entries, at most {MAX_REQUEST_OBSTACLES} allowed"),
        ));
    }
    Ok(())
}

/// A validated solve request, ready to solve.
#[derive(Debug)]
pub struct Prepared {
    /// Mode.
    pub mode: Mode,
    /// Parameters after the overrides.
    pub params: GuidanceParams,
    /// Vehicle.
    pub vehicle: Vehicle,
    /// The tick's problem (uniform, local and bridge samples; v_pref is added by the solver).
    pub problem: OwnedProblem,
    /// The resolved sample sets.
    pub samples: SampleSpec,
    /// The problem's size in pair-steps (see [`MAX_PAIR_STEPS`]).
    pub work: u64,
    /// Evaluator asked for.
    pub backend: BackendKind,
    /// Whether to evaluate every pair and return diagnostics.
    pub diagnostics: bool,
}

impl SolveRequest {
    /// Validates every field and builds the problem (its samples drawn as a session's first
    /// tick would draw them).
    pub fn prepare(&self) -> Result<Prepared, RequestError> {
        let params = guidance_params(self.params.as_ref())?;
        let speed_limit = params.speed_limit(self.mode);
        let vehicle = vehicle(&self.vehicle)?;
        let reference = reference_state(&self.reference, params.h)?;
        let goal_r = finite3("desired.position", &self.desired.position)?;
        let desired_heading = match self.desired.heading {
            Some(x) => finite("desired.heading", x)?,
            None => reference.heading[0],
        };
        obstacle_count(self.obstacles.len())?;
        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        for (i, o) in self.obstacles.iter().enumerate() {
            let f = |name: &str| format!("obstacles[{i}].{name}");
            obstacles.push(Obstacle {
                position_r: finite3(&f("position"), &o.position)?,
                velocity_r: finite3(&f("velocity"), &o.velocity)?,
                radius: radius(&f("radius"), o.radius)?,
                accel_bound: radius(&f("accel_bound"), o.accel_bound)?,
            });
        }
        let samples = sample_spec(&self.samples, speed_limit)?;
        // The grid must fit the horizon and the work stay bounded (checked here, before any
        // backend is opened).
        let work = check_work(&params, &samples)?;
        let previous_target = match &self.previous_target {
            Some(t) => Some(target(t, speed_limit)?),
            None => None,
        };
        let hold = previous_target.unwrap_or(Target {
            velocity_r: reference.position[1],
            heading: reference.heading[0],
        });
        let v_pref = crate::guidance::preferred::preferred_velocity(
            &reference.position[0],
            &goal_r,
            speed_limit,
            params.k_pref,
        );
        let (velocity_samples, heading_samples) =
            samples.tick_samples(0, speed_limit, &hold, &v_pref, desired_heading);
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
            samples,
            work,
            backend: self.backend,
            diagnostics: self.diagnostics,
        })
    }
}

fn target(t: &TargetDto, speed_limit: f64) -> Result<Target, RequestError> {
    let heading = finite("previous_target.heading", t.heading)?;
    if heading.abs() > MAX_HEADING_ABS {
        return Err(RequestError::new(
            "previous_target.heading",
            format!("is {heading}, |heading| must be <= {MAX_HEADING_ABS} rad"),
        ));
    }
    let v = finite3("previous_target.velocity", &t.velocity)?;
    Ok(Target {
        velocity_r: within_speed("previous_target.velocity", v, speed_limit)?,
        heading,
    })
}

impl Prepared {
    /// The guidance tables of this request (built, or shared from a cache by the service).
    pub fn tables(&self) -> Result<std::sync::Arc<GuidanceTables>, RequestError> {
        GuidanceTables::new(
            self.mode,
            self.params.clone(),
            &self.vehicle,
            self.samples.time_step,
        )
        .map_err(RequestError::from)
    }
}

/// The solve response for a solution answered by `used`; per-sample results only with
/// `diagnostics`.
#[must_use]
pub fn solve_response(
    sol: &Solution,
    heading_samples: &[f64],
    used: &Used,
    diagnostics: bool,
) -> SolveResponse {
    let v3 = |v: &Vector3<f64>| [v.x, v.y, v.z];
    SolveResponse {
        target_velocity: v3(&sol.target.velocity_r),
        target_heading: sol.target.heading,
        outcome: sol.outcome,
        time_to_collision: sol.time_to_collision,
        counts: sol.counts.into(),
        backend: used.backend,
        adapter: used.adapter.clone(),
        elapsed_us: sol.elapsed_us,
        diagnostics: if diagnostics {
            sol.evaluation.as_ref().map(|e| Diagnostics {
                velocity_samples: e.velocity_samples.iter().map(v3).collect(),
                in_cco: e.in_cco.clone(),
                t_col: e.t_col.clone(),
                first_feasible_heading: e.first_feasible_heading.clone(),
                heading_samples: heading_samples.to_vec(),
                preferred_velocity: v3(&sol.preferred_velocity),
            })
        } else {
            None
        },
    }
}

/// A vehicle state from the wire: finite, with a unit quaternion (to 1e-6, then normalized).
pub fn plant_state(field: &str, s: &StateDto) -> Result<PlantState, RequestError> {
    let f = |name: &str| format!("{field}.{name}");
    let q = &s.attitude;
    if !q.iter().all(|x| x.is_finite()) {
        return Err(RequestError::new(f("attitude"), "must be finite numbers"));
    }
    let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > 1e-6 {
        return Err(RequestError::new(
            f("attitude"),
            format!("has norm {norm}, must be a unit quaternion [w, x, y, z] (to 1e-6)"),
        ));
    }
    Ok(PlantState {
        r_r: finite3(&f("position"), &s.position)?,
        v_r: finite3(&f("velocity"), &s.velocity)?,
        q_rb: UnitQuaternion::new_normalize(Quaternion::new(q[0], q[1], q[2], q[3])),
        omega_b: finite3(&f("angular_velocity"), &s.angular_velocity)?,
    })
}

/// A validated session request.
#[derive(Clone, Debug)]
pub struct PreparedSession {
    /// Mode.
    pub mode: Mode,
    /// Parameters after the overrides.
    pub params: GuidanceParams,
    /// Vehicle.
    pub vehicle: Vehicle,
    /// The resolved sample sets.
    pub samples: SampleSpec,
    /// Obstacle differentiators.
    pub tracking: ObstacleTracking,
    /// Differentiator integration step \[s\].
    pub control_dt: f64,
    /// Start time \[s\].
    pub t0: f64,
    /// The state at the start.
    pub state: PlantState,
    /// Goal \[m\].
    pub goal_r: Vector3<f64>,
    /// Desired heading \[rad\] (0 when absent).
    pub desired_heading: f64,
}

impl PreparedSession {
    /// The guidance tables of this session (built; the service shares them from a cache).
    pub fn tables(&self) -> Result<std::sync::Arc<GuidanceTables>, RequestError> {
        GuidanceTables::new(
            self.mode,
            self.params.clone(),
            &self.vehicle,
            self.samples.time_step,
        )
        .map_err(RequestError::from)
    }
}

impl CreateSessionRequest {
    /// Validates every field.
    pub fn prepare(&self) -> Result<PreparedSession, RequestError> {
        let params = guidance_params(self.params.as_ref())?;
        let speed_limit = params.speed_limit(self.mode);
        let vehicle = vehicle(&self.vehicle)?;
        let samples = sample_spec(&self.samples, speed_limit)?;
        check_work(&params, &samples)?;
        let control_dt = finite("control_dt", self.control_dt.unwrap_or(1e-3))?;
        if !(control_dt > 0.0 && control_dt <= 0.1) {
            return Err(RequestError::new(
                "control_dt",
                format!("is {control_dt}, must be in (0, 0.1] s"),
            ));
        }
        let state = plant_state("initial_state", &self.initial_state)?;
        let t0 = finite("initial_state.t", self.initial_state.t.unwrap_or(0.0))?;
        let goal_r = finite3("desired.position", &self.desired.position)?;
        // Without a desired heading, the vehicle keeps the one it starts with.
        let start_heading = crate::math::so3::Euler123::from_dcm(&state.d_br()).psi;
        let desired_heading = finite(
            "desired.heading",
            self.desired.heading.unwrap_or(start_heading),
        )?;
        let tracking = self.tracking.clone().unwrap_or_default();
        Ok(PreparedSession {
            mode: self.mode,
            params,
            vehicle,
            samples,
            tracking,
            control_dt,
            t0,
            state,
            goal_r,
            desired_heading,
        })
    }
}

/// A validated tick: the library's input and the reported state.
#[derive(Clone, Debug)]
pub struct PreparedTick {
    /// Time \[s\].
    pub t: f64,
    /// New goal.
    pub goal_r: Option<Vector3<f64>>,
    /// New desired heading.
    pub desired_heading: Option<f64>,
    /// Obstacles.
    pub obstacles: Vec<ObservedObstacle>,
    /// The state reported.
    pub state: PlantState,
}

impl PreparedTick {
    /// The library's view of the tick.
    #[must_use]
    pub fn input(&self) -> TickInput<'_> {
        TickInput {
            t: self.t,
            goal_r: self.goal_r,
            desired_heading: self.desired_heading,
            obstacles: &self.obstacles,
        }
    }
}

impl SessionTickRequest {
    /// Validates every field (times against the session are checked by the session).
    pub fn prepare(&self) -> Result<PreparedTick, RequestError> {
        let t = finite("t", self.t)?;
        let state = plant_state("state", &self.state)?;
        if let Some(ts) = self.state.t
            && ts != t
        {
            return Err(RequestError::new(
                "state.t",
                format!("is {ts}, must equal the tick's t = {t} when given"),
            ));
        }
        let (goal_r, desired_heading) = match &self.desired {
            Some(d) => (
                d.position
                    .as_ref()
                    .map(|p| finite3("desired.position", p))
                    .transpose()?,
                d.heading
                    .map(|h| finite("desired.heading", h))
                    .transpose()?,
            ),
            None => (None, None),
        };
        obstacle_count(self.obstacles.len())?;
        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        for (i, o) in self.obstacles.iter().enumerate() {
            let f = |name: &str| format!("obstacles[{i}].{name}");
            if o.id.is_empty() || o.id.len() > MAX_OBSTACLE_ID {
                return Err(RequestError::new(
                    f("id"),
                    format!("has {} bytes, must have 1 to {MAX_OBSTACLE_ID}", o.id.len()),
                ));
            }
            // Values are checked by the session (`Session::begin_tick`), the one place every
            // caller of the library goes through.
            obstacles.push(ObservedObstacle {
                id: o.id.clone(),
                position_r: Vector3::from(o.position),
                velocity_r: Vector3::from(o.velocity),
                radius: o.radius,
            });
        }
        Ok(PreparedTick {
            t,
            goal_r,
            desired_heading,
            obstacles,
            state,
        })
    }
}

/// The wire answer of a tick.
#[must_use]
pub fn tick_response(out: &TickOutput, t: f64) -> TickResponse {
    let sol = &out.solution;
    let v = sol.target.velocity_r;
    TickResponse {
        target_velocity: [v.x, v.y, v.z],
        target_heading: sol.target.heading,
        outcome: sol.outcome,
        time_to_collision: sol.time_to_collision,
        reference: TickReferenceDto {
            t,
            position: out
                .reference
                .position
                .iter()
                .map(|v| [v.x, v.y, v.z])
                .collect(),
            heading: out.reference.heading.clone(),
        },
        obstacles: out
            .obstacles
            .iter()
            .map(|o| TrackedObstacleDto {
                id: o.id.clone(),
                accel_bound: o.accel_bound,
                converged: o.converged,
            })
            .collect(),
        counts: sol.counts.into(),
        backend: out.used.backend,
        adapter: out.used.adapter.clone(),
        elapsed_us: sol.elapsed_us,
    }
}

/// The wire form of a plant state at time `t`.
#[must_use]
pub fn state_dto(s: &PlantState, t: Option<f64>) -> StateDto {
    let q = s.q_rb.quaternion();
    StateDto {
        t,
        position: s.r_r.into(),
        velocity: s.v_r.into(),
        attitude: [q.w, q.i, q.j, q.k],
        angular_velocity: s.omega_b.into(),
    }
}

/// The wire form of a sample spec, every field explicit (what `sim` sends when it opens its
/// session): [`sample_spec`] of it gives `spec` back.
#[must_use]
pub fn samples_dto(spec: &SampleSpec) -> SamplesDto {
    SamplesDto {
        preset: Some(spec.preset),
        velocity: Some(match &spec.velocity {
            SampleSet::Count(n) => CountOrList::Count(*n),
            SampleSet::List(v) => CountOrList::List(v.iter().map(|x| [x.x, x.y, x.z]).collect()),
        }),
        local: Some(spec.local),
        local_radius: Some(spec.local_radius),
        heading: Some(match &spec.heading {
            SampleSet::Count(n) => CountOrList::Count(*n),
            SampleSet::List(h) => CountOrList::List(h.clone()),
        }),
        seed: Some(spec.seed),
        time_step: Some(spec.time_step),
        bridge: Some(spec.bridge),
    }
}

//! Validation of the JSON types of [`super::wire`]: every field checked (finite numbers,
//! lengths, signs, limits, plausible states: [`crate::guidance::plausible`]) before anything is
//! built, with a message that names the field as a JSON path (`samples.time_step`,
//! `obstacles[2].radius`), and turned into the library's validated types ([`Prepared`],
//! [`PreparedSession`], [`PreparedTick`]). Shared by `ccoguide solve`, the HTTP handlers and the
//! in-process transport of `sim` (all through [`super::host::SessionHost`]), so all three answer
//! alike. The other direction, library → wire, is [`super::convert`].
//!
//! Limits (a request over them is rejected): velocity samples (uniform + local) ≤
//! [`MAX_REQUEST_VELOCITIES`], heading samples ≤ [`MAX_REQUEST_HEADINGS`], obstacles ≤
//! [`MAX_REQUEST_OBSTACLES`], bridge steps ≤ [`crate::guidance::samples::MAX_BRIDGE`],
//! work ≤ [`MAX_PAIR_STEPS`] pair-steps, grid steps round(horizon /
//! time_step) ≤ [`crate::guidance::prediction::MAX_GRID_STEPS`].

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::de::DeserializeOwned;

pub use super::error::RequestError;
use super::wire::{
    CountOrList, CreateSessionRequest, ReferenceDto, SamplesDto, SessionTickRequest, SolveRequest,
    StateDto, TargetDto, VehicleSpec,
};
use crate::control::ControlGains;
use crate::control::params::GAIN_NAMES;
use crate::guidance::backend::BackendKind;
use crate::guidance::cco::Obstacle;
use crate::guidance::params::ObstacleTracking;
use crate::guidance::plausible;
use crate::guidance::samples::{SampleSet, SampleSpec};
use crate::guidance::session::{ObservedObstacle, TickInput};
use crate::guidance::solver::Target;
use crate::guidance::{GuidanceParams, Mode, OwnedProblem};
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

/// The guidance parameters and the controller gains of a request's `params`: the defaults
/// (SPEC §4, Table 1) with the overrides by name. `h`, `gravity`, `k1`–`k3` are the controller's
/// ([`ControlGains`]: the gains the caller's controller flies with), the rest the guidance's.
pub fn flight_params(
    overrides: Option<&serde_json::Value>,
) -> Result<(GuidanceParams, ControlGains), RequestError> {
    let (mut params, mut gains) = (GuidanceParams::default(), ControlGains::default());
    if let Some(overrides) = overrides {
        let serde_json::Value::Object(map) = overrides else {
            return Err(RequestError::new(
                "params",
                "must be an object of parameter overrides",
            ));
        };
        let mut merged_params = serde_json::to_value(&params).expect("params serialize");
        let mut merged_gains = serde_json::to_value(&gains).expect("gains serialize");
        for (k, v) in map {
            let into = if GAIN_NAMES.contains(&k.as_str()) {
                &mut merged_gains
            } else if merged_params.get(k).is_some() {
                &mut merged_params
            } else {
                return Err(RequestError::new(
                    format!("params.{k}"),
                    "unknown parameter (known: h, tau_p, tau_psi, horizon, epsilon_r, epsilon_v, v_max, gravity, k1, k2, k3, f_max, delta_w, k_pref, fallback)",
                ));
            };
            into[k] = v.clone();
        }
        let named = |e: serde_path_to_error::Error<serde_json::Error>| {
            RequestError::new(format!("params.{}", e.path()), e.into_inner().to_string())
        };
        params = serde_path_to_error::deserialize(merged_params).map_err(named)?;
        gains = serde_path_to_error::deserialize(merged_gains).map_err(named)?;
    }
    params
        .validate()
        .map_err(|e| RequestError::from(e).prefixed("params"))?;
    gains
        .validate()
        .map_err(|e| RequestError::from(e).prefixed("params"))?;
    Ok((params, gains))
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
    if let Some(e) = s.escalate {
        spec.escalate = e;
    }
    let escalated = spec.escalated_velocity_samples();
    if escalated > MAX_REQUEST_VELOCITIES {
        return Err(RequestError::new(
            "samples.escalate",
            format!(
                "a tick that certifies nothing draws {} times its {} uniform + {} local samples again: {escalated} velocity samples, at most {MAX_REQUEST_VELOCITIES} allowed (lower samples.escalate, 0 turns it off)",
                spec.escalate,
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

/// Pair-steps of a problem with these samples: (velocity samples + local, escalated, + bridge +
/// v_pref) × (headings + bridge) × grid points; the evaluator's work is at most proportional
/// to it.
fn pair_steps(spec: &SampleSpec, grid_steps: usize) -> u64 {
    let n_v = (spec.escalated_velocity_samples() + spec.bridge + 2) as u64;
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

fn reference_state(
    dto: &ReferenceDto,
    h: usize,
    v_max: f64,
) -> Result<ReferenceState, RequestError> {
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
        let field = format!("reference.position[{i}]");
        let v = finite3(&field, row)?;
        match i {
            0 => plausible::position(&field, &v),
            1 => plausible::speed(&field, &v, v_max),
            _ => plausible::reference_derivative(&field, &v),
        }?;
        position.push(v);
    }
    let mut heading = Vec::with_capacity(h);
    for (i, &x) in dto.heading.iter().enumerate() {
        let field = format!("reference.heading[{i}]");
        let x = finite(&field, x)?;
        let bound = if i == 0 {
            plausible::MAX_HEADING
        } else {
            plausible::MAX_REFERENCE_DERIVATIVE
        };
        plausible::scalar(&field, x, bound)?;
        heading.push(x);
    }
    Ok(ReferenceState { position, heading })
}

/// A finite number in [0, `max`].
fn bounded(field: &str, r: f64, max: f64) -> Result<f64, RequestError> {
    let r = finite(field, r)?;
    if r < 0.0 {
        return Err(RequestError::new(field, format!("is {r}, must be >= 0")));
    }
    plausible::scalar(field, r, max)?;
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

/// What a request's guidance tables are built from (`GuidanceTables::new`).
#[derive(Clone, Debug)]
pub struct GuidanceSpec {
    /// Mode.
    pub mode: Mode,
    /// Parameters after the overrides.
    pub params: GuidanceParams,
    /// The gains of the caller's controller after the overrides.
    pub gains: ControlGains,
    /// Vehicle.
    pub vehicle: Vehicle,
}

/// A validated solve request, ready to solve.
#[derive(Debug)]
pub struct Prepared {
    /// Mode, parameters, gains, vehicle.
    pub guidance: GuidanceSpec,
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
        let (params, gains) = flight_params(self.params.as_ref())?;
        let speed_limit = params.speed_limit(self.mode);
        let vehicle = vehicle(&self.vehicle)?;
        let reference = reference_state(&self.reference, gains.h, params.v_max)?;
        let goal_r = finite3("desired.position", &self.desired.position)?;
        plausible::position("desired.position", &goal_r)?;
        let desired_heading = match self.desired.heading {
            Some(x) => finite("desired.heading", x)?,
            None => reference.heading[0],
        };
        obstacle_count(self.obstacles.len())?;
        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        for (i, o) in self.obstacles.iter().enumerate() {
            let f = |name: &str| format!("obstacles[{i}].{name}");
            let position_r = finite3(&f("position"), &o.position)?;
            plausible::position(&f("position"), &position_r)?;
            let velocity_r = finite3(&f("velocity"), &o.velocity)?;
            plausible::speed(&f("velocity"), &velocity_r, params.v_max)?;
            obstacles.push(Obstacle {
                position_r,
                velocity_r,
                radius: bounded(&f("radius"), o.radius, plausible::MAX_OBSTACLE_RADIUS)?,
                accel_bound: bounded(&f("accel_bound"), o.accel_bound, plausible::MAX_ACCEL_BOUND)?,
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
        let escalation = samples.tick_escalation(0, speed_limit, &hold);
        Ok(Prepared {
            guidance: GuidanceSpec {
                mode: self.mode,
                params,
                gains,
                vehicle,
            },
            problem: OwnedProblem {
                reference,
                goal_r,
                desired_heading,
                obstacles,
                velocity_samples,
                heading_samples,
                previous_target,
                escalation,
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
    plausible::scalar("previous_target.heading", heading, plausible::MAX_HEADING)?;
    let v = finite3("previous_target.velocity", &t.velocity)?;
    Ok(Target {
        velocity_r: within_speed("previous_target.velocity", v, speed_limit)?,
        heading,
    })
}

/// A vehicle state from the wire: finite and plausible ([`plausible`]: position, speed against
/// `v_max` [m/s], angular velocity), with a unit quaternion (to
/// [`plausible::QUATERNION_NORM_TOLERANCE`], then normalized).
pub fn plant_state(field: &str, s: &StateDto, v_max: f64) -> Result<PlantState, RequestError> {
    let f = |name: &str| format!("{field}.{name}");
    plausible::unit_quaternion(&f("attitude"), &s.attitude)?;
    let q = &s.attitude;
    let r_r = finite3(&f("position"), &s.position)?;
    plausible::position(&f("position"), &r_r)?;
    let v_r = finite3(&f("velocity"), &s.velocity)?;
    plausible::speed(&f("velocity"), &v_r, v_max)?;
    let omega_b = finite3(&f("angular_velocity"), &s.angular_velocity)?;
    plausible::angular_rate(&f("angular_velocity"), &omega_b)?;
    Ok(PlantState {
        r_r,
        v_r,
        q_rb: UnitQuaternion::new_normalize(Quaternion::new(q[0], q[1], q[2], q[3])),
        omega_b,
    })
}

/// A validated session request.
#[derive(Clone, Debug)]
pub struct PreparedSession {
    /// Mode, parameters, gains, vehicle.
    pub guidance: GuidanceSpec,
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

impl CreateSessionRequest {
    /// Validates every field.
    pub fn prepare(&self) -> Result<PreparedSession, RequestError> {
        let (params, gains) = flight_params(self.params.as_ref())?;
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
        let state = plant_state("initial_state", &self.initial_state, params.v_max)?;
        let t0 = finite("initial_state.t", self.initial_state.t.unwrap_or(0.0))?;
        let goal_r = finite3("desired.position", &self.desired.position)?;
        plausible::position("desired.position", &goal_r)?;
        // Without a desired heading, the vehicle keeps the one it starts with.
        let start_heading = crate::math::so3::Euler123::from_dcm(&state.d_br()).psi;
        let desired_heading = finite(
            "desired.heading",
            self.desired.heading.unwrap_or(start_heading),
        )?;
        let tracking = self.tracking.clone().unwrap_or_default();
        Ok(PreparedSession {
            guidance: GuidanceSpec {
                mode: self.mode,
                params,
                gains,
                vehicle,
            },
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
    /// Whether every pair is evaluated (per-sample results in the answer).
    pub diagnostics: bool,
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
    /// Validates every field for a session whose speed limit is `v_max` [m/s] (times against
    /// the session are checked by the session).
    pub fn prepare(&self, v_max: f64) -> Result<PreparedTick, RequestError> {
        let t = finite("t", self.t)?;
        let state = plant_state("state", &self.state, v_max)?;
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
            diagnostics: self.diagnostics,
        })
    }
}

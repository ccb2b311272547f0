//! The JSON types of SPEC §5 as they travel: the solve request and response, the session
//! requests and responses, and the service's reports. Validation (what each field may hold,
//! with messages that name the field) lives in [`super::validate`], the conversions from the
//! library's types in [`super::convert`]; these types only say the shape. Unknown fields are
//! rejected everywhere.
//!
//! All lengths in m, times in s, angles in rad, vectors `[x, y, z]` in the reference frame;
//! `attitude` is the unit quaternion `[w, x, y, z]` rotating body-frame vectors into the
//! reference frame (D^{r/b}); `angular_velocity` is ω_b^{b/r} in the body frame.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::guidance::backend::{Backend, BackendKind};
use crate::guidance::params::ObstacleTracking;
use crate::guidance::samples::SamplePreset;
use crate::guidance::{Mode, Outcome};
use crate::model::vehicle::VehicleParams;

/// A vehicle preset name or a full parameter object.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum VehicleSpec {
    /// A preset name (`quad-x`).
    Preset(String),
    /// A full parameter object: `mass`, `inertia`, `allocation`, `rotor_min`, `rotor_max`,
    /// `radius` (see `ccoguide vehicle`).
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ReferenceDto {
    /// (r̄, r̄', …, r̄^(h+1)), h + 2 rows of 3 [m, m/s, …].
    pub position: Vec<[f64; 3]>,
    /// (ψ̄, …, ψ̄^(h−1)), h entries [rad, rad/s, …].
    pub heading: Vec<f64>,
}

/// Desired position and heading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DesiredDto {
    /// ř \[m\].
    pub position: [f64; 3],
    /// ψ̌ \[rad\]; the current heading command when absent.
    #[serde(default)]
    pub heading: Option<f64>,
}

/// One obstacle of a solve request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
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
                // Never trust a size hint for the allocation (a huge array is refused by the
                // limits after parsing, or by the body limit before).
                let mut v = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1024));
                while let Some(x) = seq.next_element()? {
                    v.push(x);
                }
                Ok(CountOrList::List(v))
            }
        }
        d.deserialize_any(V(std::marker::PhantomData))
    }
}

/// The sample sets of a request or session (SPEC §4 *Sample sets*): a preset, and explicit
/// fields that override the preset's. Absent: preset `default`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SamplesDto {
    /// `paper` (800 uniform, bridge 8), `default` (800 uniform + 400 local in a 0.5 m/s ball,
    /// bridge 8, escalation 4) or `dense` (8 192 uniform + 1 024 local, 64 headings, bridge 8).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<String>, example = "default")]
    pub preset: Option<SamplePreset>,
    /// Uniform velocity samples in the sample ball: a count (drawn per tick from the seed) or
    /// a list of [x, y, z] [m/s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub velocity: Option<CountOrList<[f64; 3]>>,
    /// Velocity samples uniform in the ball of radius `local_radius` around the held target
    /// (clipped to the sample ball).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub local: Option<usize>,
    /// Radius of the local ball [m/s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub local_radius: Option<f64>,
    /// Heading samples: a count (equally spaced in (−π, π]) or a list \[rad\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub heading: Option<CountOrList<f64>>,
    /// Seed of the drawn samples (tick k of a session draws from SplitMix64(seed, k)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Guidance grid step Δ \[s\] (must divide the horizon).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_step: Option<f64>,
    /// Bridge steps: the held target and this many points toward v_pref and ψ̌ (0: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bridge: Option<usize>,
    /// Adaptive escalation: a tick whose samples certify nothing (no velocity outside the CCO
    /// with a feasible heading) draws this many times its uniform and local counts more and
    /// is solved again over both before it falls back (`default` preset: 4; 0: off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub escalate: Option<usize>,
}

/// A target (v*, ψ*): what the hold fallback holds, or a session's held target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TargetDto {
    /// v* [m/s].
    pub velocity: [f64; 3],
    /// ψ* \[rad\].
    pub heading: f64,
}

/// The solve request of SPEC §5.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SolveRequest {
    /// Guidance mode: `robust` (default), `robust-no-thrust`, `original-cco`.
    #[serde(default = "default_mode")]
    #[schema(value_type = String, example = "robust")]
    pub mode: Mode,
    /// Vehicle: a preset name (`quad-x`, the default) or a full parameter object (`mass`,
    /// `inertia`, `allocation`, `rotor_min`, `rotor_max`, `radius`; see `ccoguide vehicle`).
    #[serde(default)]
    #[schema(value_type = Object)]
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
    /// Evaluator: `auto` (default), `cpu`, `gpu` (the service answers with its own evaluator
    /// and ignores this field; `ccoguide solve` honours it).
    #[serde(default)]
    #[schema(value_type = String, example = "auto")]
    pub backend: BackendKind,
    /// Whether to return the per-sample results (evaluates every pair).
    #[serde(default)]
    pub diagnostics: bool,
    /// What the hold fallback holds.
    #[serde(default)]
    pub previous_target: Option<TargetDto>,
    /// Guidance parameter overrides by name (`h`, `tau_p`, `tau_psi`, `horizon`,
    /// `epsilon_r`, `epsilon_v`, `v_max`, `gravity`, `k1`, `k2`, `k3`, `f_max`, `delta_w`,
    /// `k_pref`, `fallback`: `"continuous"` or `"grid"`).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub params: Option<serde_json::Value>,
}

pub(crate) fn default_mode() -> Mode {
    Mode::Robust
}

/// Per-sample diagnostics of a response.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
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
    /// The chosen (velocity sample, heading sample), indices into the lists above; null when
    /// no pair was feasible (the hold fallback).
    pub chosen: Option<[usize; 2]>,
}

/// Sample counts of a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct CountsDto {
    /// Velocity samples, v_pref included.
    pub velocity_samples: usize,
    /// Heading samples.
    pub heading_samples: usize,
    /// Velocity samples outside the CCO; null without `"diagnostics": true` (the early exit,
    /// on the CPU and on the GPU, does not evaluate every sample).
    pub outside_cco: Option<usize>,
    /// Feasible (velocity, heading) pairs; null without `"diagnostics": true` (as
    /// `outside_cco`).
    pub feasible_pairs: Option<usize>,
    /// With `"diagnostics": true`: (velocity, heading) pairs whose thrust test began (work
    /// counter, SPEC §5); null otherwise.
    #[serde(default)]
    pub pairs_evaluated: Option<u64>,
    /// With `"diagnostics": true`: grid steps of the thrust test run over all pairs (work
    /// counter, SPEC §5); null otherwise.
    #[serde(default)]
    pub pair_steps: Option<u64>,
}

/// The solve response of SPEC §5.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SolveResponse {
    /// v* [m/s].
    pub target_velocity: [f64; 3],
    /// ψ* \[rad\] (unwrapped near the heading command).
    pub target_heading: f64,
    /// `collision_free`, `max_time_to_collision` or `no_feasible_sample`.
    #[schema(value_type = String, example = "collision_free")]
    pub outcome: Outcome,
    /// t_col of the chosen velocity \[s\] for `max_time_to_collision`, else null.
    pub time_to_collision: Option<f64>,
    /// Sample counts.
    pub counts: CountsDto,
    /// Evaluator that answered: `cpu` or `gpu`.
    #[schema(value_type = String, example = "gpu")]
    pub backend: Backend,
    /// GPU adapter name when the GPU answered.
    pub adapter: Option<String>,
    /// Solve time \[µs\].
    pub elapsed_us: f64,
    /// Whether the request's samples certified nothing and it was solved again with
    /// `samples.escalate` times more (the answer is the escalated one).
    #[serde(default)]
    pub escalated: bool,
    /// Per-sample results with `"diagnostics": true`.
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<Diagnostics>,
}

/// An element of a batch response: a response, or that element's own error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum BatchItem {
    /// The element's answer.
    Ok(Box<SolveResponse>),
    /// Why the element was refused (`{"error": {"code", "message"}}`).
    Err(super::error::ErrorBody),
}

/// The vehicle's state as a flight stack reports it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StateDto {
    /// Time of the state \[s\] (optional in a tick; when given it must equal the tick's `t`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<f64>,
    /// r \[m\].
    pub position: [f64; 3],
    /// v [m/s].
    pub velocity: [f64; 3],
    /// Unit quaternion [w, x, y, z] of D^{r/b}.
    pub attitude: [f64; 4],
    /// ω_b [rad/s], body frame.
    pub angular_velocity: [f64; 3],
}

/// `POST /v1/sessions`: one vehicle's guidance session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateSessionRequest {
    /// Guidance mode (default `robust`).
    #[serde(default = "default_mode")]
    #[schema(value_type = String, example = "robust")]
    pub mode: Mode,
    /// Vehicle: a preset name (`quad-x`, the default) or a full parameter object (`mass`,
    /// `inertia`, `allocation`, `rotor_min`, `rotor_max`, `radius`; see `ccoguide vehicle`).
    #[serde(default)]
    #[schema(value_type = Object)]
    pub vehicle: VehicleSpec,
    /// Guidance parameter overrides (as in the solve request).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub params: Option<serde_json::Value>,
    /// Sampling (as in the solve request).
    #[serde(default)]
    pub samples: SamplesDto,
    /// Obstacle differentiators (56)–(58): `gains`, `alpha`, `settle_time` (Table 1 when
    /// absent).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub tracking: Option<ObstacleTracking>,
    /// Step at which the obstacle differentiators are integrated between ticks \[s\]
    /// (default 0.001: the control rate of SPEC §4).
    #[serde(default)]
    pub control_dt: Option<f64>,
    /// The vehicle's state at the start (its `t` is the session's start time, default 0).
    pub initial_state: StateDto,
    /// Goal and desired heading.
    pub desired: DesiredDto,
}

/// The sample sets a session resolved from its preset and overrides.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ResolvedSamplesDto {
    /// The preset the sets started from.
    pub preset: String,
    /// Uniform velocity samples per tick (count, or the list's length).
    pub velocity: usize,
    /// Local velocity samples per tick.
    pub local: usize,
    /// Radius of the local ball [m/s].
    pub local_radius: f64,
    /// Heading samples.
    pub heading: usize,
    /// Bridge steps.
    pub bridge: usize,
    /// Escalation factor (0: off).
    pub escalate: usize,
    /// Seed.
    pub seed: u64,
    /// Grid step Δ \[s\].
    pub time_step: f64,
}

/// `201` answer to `POST /v1/sessions`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SessionCreated {
    /// The session's id (use it in `/v1/sessions/{id}/tick`).
    pub id: String,
    /// Mode.
    #[schema(value_type = String)]
    pub mode: Mode,
    /// Start time \[s\].
    pub t: f64,
    /// The resolved sample sets.
    pub samples: ResolvedSamplesDto,
    /// Idle time after which the session expires \[s\].
    pub ttl_s: f64,
    /// The initial filter state.
    pub reference: ReferenceDto,
}

/// A change of goal or desired heading from this tick on.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DesiredUpdateDto {
    /// New goal ř \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    /// New desired heading ψ̌ \[rad\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<f64>,
}

/// An obstacle observed at a tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SessionObstacleDto {
    /// Identifier tying the observations of one obstacle together (1 to 128 bytes).
    pub id: String,
    /// Position \[m\].
    pub position: [f64; 3],
    /// Velocity [m/s].
    pub velocity: [f64; 3],
    /// Radius \[m\] (≥ 0).
    pub radius: f64,
}

/// `POST /v1/sessions/{id}/tick`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SessionTickRequest {
    /// Time of the tick \[s\]: after the last tick's (the first tick may be at the start time).
    pub t: f64,
    /// The vehicle's state now.
    pub state: StateDto,
    /// A new goal or desired heading.
    #[serde(default)]
    pub desired: Option<DesiredUpdateDto>,
    /// Every obstacle seen now (an id missing here is forgotten).
    #[serde(default)]
    pub obstacles: Vec<SessionObstacleDto>,
    /// Whether to evaluate every pair and return the per-sample results (the same choice as
    /// without; live Foxglove sessions then show the sample cloud).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub diagnostics: bool,
}

/// An obstacle's tracking state after a tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TrackedObstacleDto {
    /// Identifier.
    pub id: String,
    /// â_max of (57) [m/s²].
    pub accel_bound: f64,
    /// Whether (58) has held for the settle time.
    pub converged: bool,
}

/// The filter state at a tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TickReferenceDto {
    /// Time \[s\].
    pub t: f64,
    /// (r̄, r̄', …, r̄^(h+1)).
    pub position: Vec<[f64; 3]>,
    /// (ψ̄, …, ψ̄^(h−1)).
    pub heading: Vec<f64>,
}

/// `200` answer to a tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TickResponse {
    /// v* [m/s].
    pub target_velocity: [f64; 3],
    /// ψ* \[rad\].
    pub target_heading: f64,
    /// How the tick ended.
    #[schema(value_type = String, example = "collision_free")]
    pub outcome: Outcome,
    /// t_col of the chosen velocity for `max_time_to_collision` \[s\].
    pub time_to_collision: Option<f64>,
    /// The filter state at the tick, from which the new target applies.
    pub reference: TickReferenceDto,
    /// Tracking state of every obstacle of the tick.
    pub obstacles: Vec<TrackedObstacleDto>,
    /// v_pref of (76) at the tick [m/s].
    pub preferred_velocity: [f64; 3],
    /// Sample counts.
    pub counts: CountsDto,
    /// Evaluator that answered.
    #[schema(value_type = String, example = "cpu")]
    pub backend: Backend,
    /// GPU adapter name when the GPU answered.
    pub adapter: Option<String>,
    /// Solve time \[µs\].
    pub elapsed_us: f64,
    /// Whether the tick's samples certified nothing and it was solved again with
    /// `samples.escalate` times more (the answer is the escalated one).
    #[serde(default)]
    pub escalated: bool,
    /// Per-sample results with `"diagnostics": true` (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<Diagnostics>,
}

/// `GET /v1/sessions/{id}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SessionView {
    /// Id.
    pub id: String,
    /// Mode.
    #[schema(value_type = String)]
    pub mode: Mode,
    /// Time of the last tick (the start time before the first) \[s\].
    pub t: f64,
    /// Ticks answered.
    pub ticks: u64,
    /// The held target.
    pub target: TargetDto,
    /// The filter state at `t`.
    pub reference: ReferenceDto,
    /// Goal and desired heading.
    pub desired: DesiredDto,
    /// Obstacles tracked.
    pub obstacles: Vec<TrackedObstacleDto>,
    /// The last state reported.
    pub state: StateDto,
    /// The resolved sample sets.
    pub samples: ResolvedSamplesDto,
    /// Seconds since the last request on this session.
    pub idle_s: f64,
    /// Idle time after which the session expires \[s\].
    pub ttl_s: f64,
}

/// `GET /healthz`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Health {
    /// `ok`.
    pub status: String,
}

/// Request limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LimitsDto {
    /// Uniform velocity samples per request.
    pub velocity_samples: usize,
    /// Heading samples per request.
    pub heading_samples: usize,
    /// Obstacles per request.
    pub obstacles: usize,
    /// Grid steps round(horizon / time_step).
    pub grid_steps: usize,
    /// Bridge steps.
    pub bridge_steps: usize,
    /// Requests in one `/v1/solve/batch`.
    pub batch_requests: usize,
    /// Request body \[bytes\].
    pub body_bytes: usize,
    /// Request timeout \[ms\].
    pub timeout_ms: u64,
    /// Longest wait for a request head, and longest idle time of a kept-alive connection
    /// \[ms\].
    pub header_timeout_ms: u64,
    /// Most connections open at once (more are refused).
    pub max_connections: usize,
    /// Slowest average rate a request body may arrive at \[bytes/s\].
    pub min_body_rate: u64,
}

/// The evaluator's queue.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct QueueDto {
    /// Jobs the queue holds before it answers 503.
    pub capacity: usize,
    /// Jobs waiting now.
    pub depth: usize,
    /// Most problems in one backend call.
    pub max_batch: usize,
    /// Time the worker waits for more jobs after the first \[µs\] (0: none).
    pub batch_window_us: u64,
}

/// The session table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SessionsDto {
    /// Live sessions.
    pub live: usize,
    /// Most live sessions.
    pub max: usize,
    /// Idle time after which a session expires \[s\].
    pub ttl_s: f64,
}

/// `GET /v1/info`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct InfoResponse {
    /// Crate version.
    pub version: String,
    /// The evaluator: `gpu` when a GPU is open, else `cpu`.
    #[schema(value_type = String)]
    pub backend: Backend,
    /// The GPU adapter, when one is open.
    pub adapter: Option<String>,
    /// `auto` on a hardware GPU: the GPU/CPU crossover measured at start-up (each backend call
    /// of at least `pairs` pairs goes to the GPU); null otherwise.
    pub auto_crossover: Option<crate::compute::Crossover>,
    /// Request limits.
    pub limits: LimitsDto,
    /// The evaluator's queue.
    pub queue: QueueDto,
    /// The session table.
    pub sessions: SessionsDto,
}

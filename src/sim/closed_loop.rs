//! The closed loop: guidance → reference filters → controller → allocation → plant, at the
//! rates of SPEC §4 (control and plant 1 kHz, RK4 with zero-order hold; guidance 50 Hz, its
//! targets held between ticks).
//!
//! Order within control step k (t_k = k/f_control):
//! 1. on a guidance tick, the guidance sets the filter inputs (v*, ψ*) from what is observed at
//!    t_k (a session tick of the service's session API in a guided mode, over the
//!    [`Transport`] of the config; v_pref and ψ̌(t) in [`SimMode::Direct`]);
//! 2. the controller reads the plant state and the filter state at t_k and commands rotor thrusts;
//! 3. the plant integrates [t_k, t_k+1] with those thrusts held; the controller is told the
//!    thrust actually produced; the filters advance exactly over the step with (v*, ψ*) held.
//!
//! Collisions are checked at every control step: an entry into ‖r − r_i‖ ≤ ρ_b + ρ_i counts
//! once; its depth is the largest penetration before it ends.
//!
//! The guidance sees the obstacles through the scenario's sensing ([`super::sensing`]): the
//! reports of a tick are drawn when the tick falls due, so [`ClosedLoop::tick_request`] asks
//! nothing of the random streams and any transport sees the same ticks.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::hindsight::{CollisionClass, HindsightInput};
use super::record::{Accumulator, Row, Summary, percentile};
use super::scenario::{Scenario, ScenarioKind};
use super::scenario_file::{ScenarioError, ScenarioSpec};
use super::sensing::{Report, SensingSpec, Sensor};
use crate::control::command::Tilt;
use crate::control::{
    ControlGains, ControlParams, Controller, ReferenceSignals, initial_reference,
};
use crate::error::{ParamError, SimError};
use crate::guidance::OwnedProblem;
use crate::guidance::backend::{Backend, BackendKind};
use crate::guidance::params::ObstacleTracking;
use crate::guidance::preferred::{preferred_velocity, unwrap_near};
use crate::guidance::samples::{SamplePreset, SampleSpec, tick_seed};
use crate::guidance::thrust::{EmptyRotorBand, ThrustTables};
use crate::guidance::{GuidanceParams, Mode, Outcome, Target};
use crate::math::filter::{ReferenceFilters, ReferenceState};
use crate::math::so3::{Euler123, rotation_angle};
use crate::model::disturbance::Disturbance;
use crate::model::plant::{Plant, PlantState};
use crate::model::vehicle::Vehicle;
use crate::service::ServiceConfig;
use crate::service::client::{GuidanceClient, HttpClient, InProcess};
use crate::service::convert::params_value;
use crate::service::server::Loopback;
use crate::service::wire::{
    CreateSessionRequest, DesiredDto, DesiredUpdateDto, SamplesDto, SessionObstacleDto,
    SessionTickRequest, StateDto, TickResponse, VehicleSpec,
};
use crate::viz::recording::Recorded;
use crate::viz::scene::ObstacleView;
use crate::viz::{RunRecording, SampleCloud, TickFrame};

/// What chooses the filter inputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SimMode {
    /// The paper's robust CCO guidance (rotors saturate in the plant).
    Robust,
    /// Robust CCO without the thrust test (rotors do not saturate).
    RobustNoThrust,
    /// Constant-velocity CCO without tightening (rotors do not saturate).
    OriginalCco,
    /// No guidance: v_pref toward the goal and ψ̌(t) straight into the filters, obstacles
    /// ignored, rotors not saturated (the controller's own test bed).
    Direct,
}

impl SimMode {
    /// The guidance mode, None for `direct`.
    #[must_use]
    pub fn guidance(self) -> Option<Mode> {
        match self {
            Self::Robust => Some(Mode::Robust),
            Self::RobustNoThrust => Some(Mode::RobustNoThrust),
            Self::OriginalCco => Some(Mode::OriginalCco),
            Self::Direct => None,
        }
    }

    /// The name in `summary.json`.
    #[must_use]
    pub fn name(self) -> &'static str {
        self.guidance().map_or("direct", Mode::name)
    }
}

impl From<Mode> for SimMode {
    fn from(m: Mode) -> Self {
        match m {
            Mode::Robust => Self::Robust,
            Mode::RobustNoThrust => Self::RobustNoThrust,
            Mode::OriginalCco => Self::OriginalCco,
        }
    }
}

/// How the closed loop reaches the guidance's session API (SPEC §5 `sim`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Transport {
    /// The library's session code called directly (the code path behind the handlers).
    InProcess,
    /// A service started in this process on a loopback port, called over HTTP.
    Loopback,
    /// A running service at this URL (`http://host:port`), called over HTTP.
    Service(String),
}

/// Everything one closed-loop run needs.
#[derive(Debug)]
pub struct SimConfig {
    /// Scenario set-up (obstacles included).
    pub scenario: Scenario,
    /// Seed (the scenario was drawn from it).
    pub seed: u64,
    /// What chooses the filter inputs.
    pub mode: SimMode,
    /// Vehicle model.
    pub vehicle: Vehicle,
    /// Controller parameters; the guidance takes its h, gravity and gains from
    /// `control.gains` (one value for both).
    pub control: ControlParams,
    /// Guidance parameters (filters, bounds, v_pref; shared by `direct`).
    pub guidance: GuidanceParams,
    /// Guidance samples.
    pub samples: SampleSpec,
    /// Obstacle differentiators.
    pub tracking: ObstacleTracking,
    /// Disturbance acting on the plant.
    pub disturbance: Arc<dyn Disturbance>,
    /// What the guidance sees of the obstacles (seeded from `seed`).
    pub sensing: SensingSpec,
    /// Plant and controller rate \[Hz\].
    pub control_rate_hz: u32,
    /// Guidance rate \[Hz\]; must divide the control rate.
    pub guidance_rate_hz: u32,
    /// Whether the plant clips rotor thrusts to F.
    pub saturate_rotors: bool,
    /// Write one CSV row every this many control steps (0: record nothing, no figures; any
    /// other value keeps every step for the figures).
    pub record_every: usize,
    /// Sampler backend of the guidance ticks (in-process and loopback; a running service
    /// answers with its own).
    pub backend: BackendKind,
    /// How the guidance is reached.
    pub transport: Transport,
    /// Keep every tick's problem in [`RunOutput::ticks`] (to replay them on another backend).
    pub record_ticks: bool,
    /// The state at t = 0 (None: at rest at the scenario's start, heading `start_psi`); the
    /// loop starts hovering from it (initial thrust m g).
    pub initial_state: Option<PlantState>,
    /// In [`SimMode::Direct`], this target held from t = 0 instead of v_pref and ψ̌(t) (a step
    /// response: how the thrust test's promise is checked in flight).
    pub direct_target: Option<crate::guidance::Target>,
    /// Write the run as an MCAP file for Foxglove here (None: no recording).
    pub mcap: Option<PathBuf>,
    /// Which ticks carry the sample cloud in the recording (and are evaluated exhaustively
    /// for it: the same choice as the early exit).
    pub mcap_cloud: CloudEvery,
}

/// Which ticks of a recorded run carry the velocity sample cloud (`sim --mcap-cloud`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CloudEvery {
    /// None (every tick takes the early exit).
    Never,
    /// Every n-th tick (1: every tick), from the first.
    Nth(u64),
}

impl std::str::FromStr for CloudEvery {
    type Err = String;

    /// `every`, `none` or a tick count N ≥ 1.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "every" => Ok(Self::Nth(1)),
            "none" => Ok(Self::Never),
            n => match n.parse::<u64>() {
                Ok(n) if n >= 1 => Ok(Self::Nth(n)),
                _ => Err(format!(
                    "{n:?}: expected every, none or a tick count N >= 1"
                )),
            },
        }
    }
}

/// The sample seed of the run of scenario seed `scenario_seed` (issue 16: every run draws its
/// own samples, so the runs of a Monte Carlo are independent in the sampler's randomness too):
/// SplitMix64 of the scenario seed mixed with the constant `b"samples\0"`, so that it shares no
/// draws with the scenario's own streams (ChaCha8 of the scenario seed). `sim --seed N` and run
/// N − S of `montecarlo --seed S` derive the same.
#[must_use]
pub fn run_sample_seed(scenario_seed: u64) -> u64 {
    tick_seed(scenario_seed, u64::from_be_bytes(*b"samples\0"))
}

/// The sample sets of `preset` for the run of scenario seed `scenario_seed`: seeded with
/// `fixed` when the user fixes `samples.seed`, else with [`run_sample_seed`].
#[must_use]
pub fn run_samples(preset: SamplePreset, scenario_seed: u64, fixed: Option<u64>) -> SampleSpec {
    SampleSpec {
        seed: fixed.unwrap_or_else(|| run_sample_seed(scenario_seed)),
        ..preset.spec()
    }
}

impl SimConfig {
    /// The built-in scenario `kind` drawn from `seed`, flown in `mode`: see
    /// [`Self::from_scenario`].
    ///
    /// # Panics
    /// Never: the built-ins are valid for every seed.
    #[must_use]
    pub fn new(kind: ScenarioKind, seed: u64, mode: SimMode) -> Self {
        Self::from_scenario(&kind.spec(), seed, mode).expect("a built-in scenario instantiates")
    }

    /// Scenario `spec` drawn from `seed`, flown in `mode`: its vehicle, disturbance, bounds
    /// (the controller's τ^max and K1, the guidance's f^max, ΔW̄, ε^r, ε^v) and sensing; 1 kHz
    /// control, 50 Hz guidance, rotor saturation as SPEC §3 says (robust only), the `default`
    /// samples seeded with [`run_sample_seed`], every step recorded.
    pub fn from_scenario(
        spec: &ScenarioSpec,
        seed: u64,
        mode: SimMode,
    ) -> Result<Self, ScenarioError> {
        let (guidance, gains) = spec.flight_params(None)?;
        let control = ControlParams {
            gains,
            ..spec.control_params()
        };
        Ok(Self {
            scenario: spec.instantiate(seed)?,
            seed,
            mode,
            vehicle: spec.vehicle()?,
            guidance,
            control,
            samples: run_samples(SamplePreset::Default, seed, None),
            tracking: ObstacleTracking::default(),
            disturbance: spec.disturbance(),
            sensing: spec.sensing.clone(),
            control_rate_hz: 1000,
            guidance_rate_hz: 50,
            saturate_rotors: mode.guidance().is_some_and(Mode::saturates_rotors),
            record_every: 1,
            backend: BackendKind::Cpu,
            transport: Transport::InProcess,
            record_ticks: false,
            initial_state: None,
            direct_target: None,
            mcap: None,
            mcap_cloud: CloudEvery::Never,
        })
    }
}

/// The result of a run.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// SPEC §5 summary.
    pub summary: Summary,
    /// Recorded rows: every control step when recording (`record_every` > 0), none otherwise.
    pub series: Vec<Row>,
    /// One CSV row every this many control steps (0: no time series).
    pub record_every: usize,
    /// The scenario's obstacles (for the trajectory figure).
    pub obstacles: Vec<super::scenario::MovingObstacle>,
    /// Rotor thrust bounds \[N\] (for plots).
    pub rotor_bounds: (Vec<f64>, Vec<f64>),
    /// Speed limit [m/s] (for plots).
    pub v_max: f64,
    /// Sum of the vehicle's and each obstacle's radius \[m\] (for plots).
    pub collision_distance: Vec<f64>,
    /// Every tick's problem when `record_ticks` was set.
    pub ticks: Vec<OwnedProblem>,
    /// The recording written (`SimConfig::mcap`), or why it could not be finished.
    pub recorded: Option<Result<Recorded, String>>,
    /// The sample cloud of the tick of closest approach, among the ticks that carried one:
    /// (time \[s\], clearance \[m\], cloud, v_pref [m/s], target [m/s]).
    pub closest_cloud: Option<ClosestCloud>,
}

/// The sample cloud of one tick, kept for the figure of the closest approach.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosestCloud {
    /// The tick's time \[s\].
    pub t: f64,
    /// The smallest clearance to an obstacle at that tick \[m\].
    pub clearance_m: f64,
    /// The classified samples.
    pub cloud: SampleCloud,
    /// v_pref [m/s].
    pub preferred_velocity_r: Vector3<f64>,
    /// The target chosen [m/s].
    pub target_velocity_r: Vector3<f64>,
}

/// The guidance stage of [`run`]: how a loop's ticks reach the session API.
enum Stage {
    Direct,
    /// In process; the session can record its tick problems.
    InProcess(Box<InProcess>),
    /// Over HTTP, to a loopback service kept alive for the run (or a running one).
    Http {
        client: HttpClient,
        _server: Option<Loopback>,
    },
}

impl Stage {
    fn new(config: &SimConfig) -> Result<Self, SimError> {
        Ok(match (config.mode.guidance(), &config.transport) {
            (None, _) => Self::Direct,
            (Some(_), Transport::InProcess) => {
                let mut c =
                    InProcess::new(config.backend).map_err(|e| SimError::Backend(e.to_string()))?;
                if config.record_ticks {
                    c.record_problems();
                }
                Self::InProcess(Box::new(c))
            }
            (Some(_), Transport::Loopback) => {
                let server = Loopback::start(ServiceConfig {
                    backend: config.backend,
                    log_requests: false,
                    ..ServiceConfig::default()
                })
                .map_err(|e| SimError::Backend(e.to_string()))?;
                Self::Http {
                    client: HttpClient::new(&server.url())
                        .map_err(|e| SimError::Guidance(e.to_string()))?,
                    _server: Some(server),
                }
            }
            (Some(_), Transport::Service(url)) => Self::Http {
                client: HttpClient::new(url).map_err(|e| SimError::Guidance(e.to_string()))?,
                _server: None,
            },
        })
    }

    fn client(&mut self) -> Option<&mut dyn GuidanceClient> {
        match self {
            Self::Direct => None,
            Self::InProcess(c) => Some(c.as_mut()),
            Self::Http { client, .. } => Some(client),
        }
    }
}

/// Why a run stopped before the scenario's end (`failed` in `summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunFailure {
    /// What stopped it.
    pub kind: FailureKind,
    /// Simulated time \[s\].
    pub t: f64,
    /// The reason, for a person.
    pub message: String,
}

impl std::fmt::Display for RunFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kind = match self.kind {
            FailureKind::Command => "command",
            FailureKind::NonFinite => "non-finite state",
            FailureKind::Guidance => "guidance",
            FailureKind::EmptyRotorBand => "empty_rotor_band",
        };
        write!(f, "{kind} at t = {:.3} s: {}", self.t, self.message)
    }
}

/// The kinds of [`RunFailure`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// The controller refused the commanded attitude (a pitch command at the 1-2-3 Euler
    /// singularity, a force command pointing down).
    Command,
    /// The state or the rotor commands stopped being finite.
    NonFinite,
    /// The guidance service refused a tick or could not be reached.
    Guidance,
    /// A robust run whose tightened rotor band is empty, refused before it flew
    /// ([`empty_rotor_band`]).
    EmptyRotorBand,
}

/// The tightened rotor band's emptiness for `config`'s run: Some for a mode with the thrust
/// test (72) whose band [f_i⁻ + m_i, f_i⁺ − m_i] is empty for some rotor (then no target can
/// pass it and the guidance could only hold: such a run is refused up front, as the service
/// refuses the session with 422 `empty_rotor_band`).
#[must_use]
pub fn empty_rotor_band(config: &SimConfig) -> Option<EmptyRotorBand> {
    config.mode.guidance().filter(|m| m.checks_thrust())?;
    ThrustTables::new(&config.vehicle, &config.guidance, &config.control.gains).empty_band()
}

/// A guidance tick as the hindsight classification needs it ([`super::hindsight`]).
#[derive(Clone, Debug)]
struct TickAnchor {
    /// Tick index (its samples' seed).
    tick: u64,
    /// Time \[s\].
    t: f64,
    /// The reference-filter state at the tick.
    reference: ReferenceState,
    /// The target held before the tick.
    hold: Target,
    /// ψ̌ at the tick \[rad\].
    desired_heading: f64,
}

/// The first contact of a run.
#[derive(Clone, Debug)]
struct FirstContact {
    /// Its time \[s\].
    t: f64,
    /// ‖v‖ then [m/s].
    speed_mps: f64,
    /// Fallback ticks (certifying nothing) in the stretch going on then.
    fallback_ticks: u64,
    /// Where the hindsight classification starts: the stretch's first tick, or the tick in
    /// force (None in `direct`).
    anchor: Option<TickAnchor>,
}

/// The stretches of fallback ticks — ticks that certified nothing: the fallback of (77),
/// `max_time_to_collision`, or the hold, `no_feasible_sample` — and the first contact.
#[derive(Clone, Debug, Default)]
struct FallbackLog {
    /// Ticks of the stretch going on (0: the last tick was not a fallback tick).
    current: u64,
    /// The longest stretch so far, in ticks.
    longest: u64,
    /// The first tick of the stretch going on.
    stretch_start: Option<TickAnchor>,
    /// The last tick.
    last: Option<TickAnchor>,
    first_contact: Option<FirstContact>,
}

impl FallbackLog {
    /// Notes tick `anchor` with `outcome`.
    fn tick(&mut self, anchor: TickAnchor, outcome: Outcome) {
        if outcome != Outcome::CollisionFree {
            if self.current == 0 {
                self.stretch_start = Some(anchor.clone());
            }
            self.current += 1;
            self.longest = self.longest.max(self.current);
        } else {
            self.current = 0;
            self.stretch_start = None;
        }
        self.last = Some(anchor);
    }

    /// Notes a contact at `t` \[s\] (the first one only counts) at speed `speed_mps`.
    fn contact(&mut self, t: f64, speed_mps: f64) {
        if self.first_contact.is_some() {
            return;
        }
        self.first_contact = Some(FirstContact {
            t,
            speed_mps,
            fallback_ticks: self.current,
            anchor: if self.current > 0 {
                self.stretch_start.clone()
            } else {
                self.last.clone()
            },
        });
    }
}

/// One closed-loop run, stepped from outside: one control step at a time, with the guidance
/// ticks asked for and answered by the caller (over any transport of the session API, or
/// batched with other runs: `sim::montecarlo` advances many in lockstep).
///
/// ```text
/// loop { if l.needs_tick() { l.apply_tick(&answer_to(l.tick_request()), us) } ; if !l.step() { break } }
/// ```
pub struct ClosedLoop {
    sc: Scenario,
    seed: u64,
    mode: SimMode,
    samples: SampleSpec,
    tracking: ObstacleTracking,
    direct_target: Option<crate::guidance::Target>,
    gp: GuidanceParams,
    gains: ControlGains,
    vehicle: Vehicle,
    gravity: f64,
    rate: f64,
    dt: f64,
    steps_per_tick: u64,
    n_steps: u64,
    record_every: usize,
    filters: ReferenceFilters,
    x: PlantState,
    reference: crate::math::filter::ReferenceState,
    controller: Controller,
    plant: Plant,
    collision_distance: Vec<f64>,
    goal_dir: Vector3<f64>,
    acc: Accumulator,
    series: Vec<Row>,
    tick_us: Vec<f64>,
    scratch: Vec<f64>,
    inside: Vec<bool>,
    depth: Vec<f64>,
    gpu_ticks: u64,
    adapter: Option<String>,
    v_star: Vector3<f64>,
    psi_star: f64,
    k: u64,
    ticked: bool,
    time_to_goal: Option<f64>,
    failed: Option<RunFailure>,
    done: bool,
    started: Instant,
    ticks: Vec<OwnedProblem>,
    sensor: Sensor,
    /// The obstacles as the current tick's reports give them.
    reports: Vec<Report>,
    recording: Option<RunRecording>,
    mcap_cloud: CloudEvery,
    /// Ticks answered so far.
    tick_count: u64,
    /// Lowest and highest rotor command since the last tick \[N\].
    rotor_since_tick: Option<[f64; 2]>,
    closest_cloud: Option<ClosestCloud>,
    fallback: FallbackLog,
}

/// Distance to the goal that counts as reached \[m\] (`time_to_goal_s`).
pub const GOAL_RADIUS: f64 = 0.5;

impl ClosedLoop {
    /// Sets the loop up at t = 0 (hovering at the scenario's start; SPEC §4 rates).
    pub fn new(config: &SimConfig) -> Result<Self, SimError> {
        Self::build(config, config.mcap.as_deref())
    }

    /// A run of `config` refused before it flew because its rotor band is empty (`e`, from
    /// [`empty_rotor_band`]): failed at t = 0 with kind `empty_rotor_band`, nothing recorded.
    pub fn refused(config: &SimConfig, e: &EmptyRotorBand) -> Result<Self, SimError> {
        let mut cl = Self::build(config, None)?;
        cl.fail(FailureKind::EmptyRotorBand, e.to_string());
        Ok(cl)
    }

    /// [`Self::new`], recording into `mcap` when given.
    fn build(config: &SimConfig, mcap: Option<&std::path::Path>) -> Result<Self, SimError> {
        let sc = config.scenario.clone();
        ParamError::check_range("control_rate_hz", config.control_rate_hz as f64, 1.0, 1e6)?;
        ParamError::check_range(
            "guidance_rate_hz",
            config.guidance_rate_hz as f64,
            1.0,
            config.control_rate_hz as f64,
        )?;
        if !config
            .control_rate_hz
            .is_multiple_of(config.guidance_rate_hz)
        {
            return Err(
                ParamError::invalid("guidance_rate_hz", "must divide the control rate").into(),
            );
        }
        ParamError::check_positive("duration", sc.duration)?;
        if sc.heading_profile.is_empty() {
            return Err(ParamError::invalid("heading_profile", "needs at least one entry").into());
        }
        config.guidance.validate()?;
        let rate = f64::from(config.control_rate_hz);
        let dt = 1.0 / rate;
        let vehicle = config.vehicle.clone();
        let mass = vehicle.mass();
        let gravity = config.control.gains.gravity;
        let gp = config.guidance.clone();
        let h = config.control.gains.h;
        let filters = ReferenceFilters::new(h, gp.tau_p, gp.tau_psi, dt)?;
        let x = config
            .initial_state
            .unwrap_or_else(|| PlantState::at_rest(sc.start_r, sc.start_psi));
        if !x.is_finite() {
            return Err(ParamError::invalid("initial_state", "must be finite").into());
        }
        // Hovering: the initial total thrust is m g.
        let reference = initial_reference(h, &x, mass, gravity, mass * gravity);
        let controller = Controller::new(
            config.control.clone(),
            vehicle.clone(),
            dt,
            0.0,
            &x,
            &reference,
        )?;
        let plant = Plant::new(
            vehicle.clone(),
            gravity,
            Arc::clone(&config.disturbance),
            config.saturate_rotors,
        );
        let collision_distance: Vec<f64> = sc
            .obstacles
            .iter()
            .map(|o| vehicle.radius() + o.radius)
            .collect();
        let n_obs = sc.obstacles.len();
        let steps_per_tick = u64::from(config.control_rate_hz / config.guidance_rate_hz);
        let n_steps = (sc.duration * rate).round() as u64;
        let mut cl = Self {
            goal_dir: (sc.goal_r - sc.start_r).normalize(),
            seed: config.seed,
            mode: config.mode,
            samples: config.samples.clone(),
            tracking: config.tracking.clone(),
            direct_target: config.direct_target,
            gravity,
            rate,
            dt,
            steps_per_tick,
            n_steps,
            record_every: config.record_every,
            filters,
            v_star: reference.position[1],
            psi_star: reference.heading[0],
            x,
            reference,
            controller,
            plant,
            collision_distance,
            acc: Accumulator::default(),
            series: Vec::new(),
            tick_us: Vec::with_capacity((n_steps / steps_per_tick + 1) as usize),
            scratch: Vec::with_capacity(vehicle.rotor_count()),
            inside: vec![false; n_obs],
            depth: vec![0.0; n_obs],
            gpu_ticks: 0,
            adapter: None,
            k: 0,
            ticked: false,
            time_to_goal: None,
            failed: None,
            done: false,
            started: Instant::now(),
            ticks: Vec::new(),
            sensor: Sensor::new(&config.sensing, config.seed),
            reports: Vec::new(),
            recording: match mcap {
                Some(path) => Some(
                    RunRecording::create(path).map_err(|e| SimError::Recording(e.to_string()))?,
                ),
                None => None,
            },
            mcap_cloud: config.mcap_cloud,
            tick_count: 0,
            rotor_since_tick: None,
            closest_cloud: None,
            fallback: FallbackLog::default(),
            gp,
            gains: config.control.gains.clone(),
            vehicle,
            sc,
        };
        cl.observe_if_due();
        Ok(cl)
    }

    /// Draws the obstacle reports when a guidance tick falls due (see the module's header).
    fn observe_if_due(&mut self) {
        if self.needs_tick() {
            self.reports = self.sensor.observe(self.time(), &self.sc.obstacles);
        }
    }

    /// The session this run's guidance needs (`POST /v1/sessions`: its mode, vehicle,
    /// parameters, samples, trackers, start state and goal), None in `direct`.
    #[must_use]
    pub fn session_request(&self) -> Option<CreateSessionRequest> {
        let mode = self.mode.guidance()?;
        Some(CreateSessionRequest {
            mode,
            vehicle: VehicleSpec::Params(self.vehicle.params()),
            params: Some(params_value(&self.gp, &self.gains)),
            samples: SamplesDto::from(&self.samples),
            tracking: Some(self.tracking.clone()),
            control_dt: Some(self.dt),
            initial_state: StateDto {
                t: Some(0.0),
                ..StateDto::from(&self.x)
            },
            desired: DesiredDto {
                position: self.sc.goal_r.into(),
                heading: Some(self.sc.desired_heading(0.0)),
            },
        })
    }

    /// Whether the current control step starts with a guidance tick the caller must answer.
    #[must_use]
    pub fn needs_tick(&self) -> bool {
        !self.done
            && self.mode.guidance().is_some()
            && self.k.is_multiple_of(self.steps_per_tick)
            && !self.ticked
    }

    /// Simulated time of the current control step \[s\].
    #[must_use]
    pub fn time(&self) -> f64 {
        self.k as f64 / self.rate
    }

    /// The tick the guidance must answer now: the state, the desired heading, every obstacle
    /// as the tracker reports it now (SPEC §4: position and velocity at the guidance rate;
    /// the true states unless the scenario's sensing says otherwise).
    #[must_use]
    pub fn tick_request(&self) -> SessionTickRequest {
        let t = self.time();
        SessionTickRequest {
            t,
            state: StateDto::from(&self.x),
            desired: Some(DesiredUpdateDto {
                position: None,
                heading: Some(self.sc.desired_heading(t)),
            }),
            obstacles: self
                .reports
                .iter()
                .zip(&self.sc.obstacles)
                .enumerate()
                .map(|(i, (r, o))| SessionObstacleDto {
                    id: format!("o{i}"),
                    position: r.position_r.into(),
                    velocity: r.velocity_r.into(),
                    radius: o.radius,
                })
                .collect(),
            diagnostics: self.cloud_due(),
        }
    }

    /// Whether this tick carries the sample cloud (a recording with `mcap_cloud`).
    fn cloud_due(&self) -> bool {
        match self.mcap_cloud {
            CloudEvery::Nth(n) => self.recording.is_some() && self.tick_count.is_multiple_of(n),
            CloudEvery::Never => false,
        }
    }

    /// Records the tick answered by `out` (at the current control step, before it runs).
    fn record_tick(&mut self, out: &TickResponse, elapsed_us: f64) {
        let t = self.time();
        let obstacles: Vec<ObstacleView> = self
            .sc
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| ObstacleView {
                id: format!("o{i}"),
                position_r: o.position(t),
                radius: o.radius,
            })
            .collect();
        let clearance = obstacles
            .iter()
            .map(|o| (self.x.r_r - o.position_r).norm() - self.vehicle.radius() - o.radius)
            .min_by(f64::total_cmp);
        let cloud = out.diagnostics.as_ref().map(|d| {
            SampleCloud::classify(
                d.velocity_samples
                    .iter()
                    .map(|v| Vector3::from(*v))
                    .collect(),
                &d.in_cco,
                &d.first_feasible_heading,
                d.chosen.map(|c| c[0]),
            )
        });
        let rotor = self.controller.rotor_commands().to_vec();
        let frame = TickFrame {
            t,
            position_r: self.x.r_r,
            velocity_r: self.x.v_r,
            attitude_rb: self.x.q_rb,
            vehicle_radius: self.vehicle.radius(),
            goal_r: self.sc.goal_r,
            obstacles: &obstacles,
            target_velocity_r: Vector3::from(out.target_velocity),
            target_heading: out.target_heading,
            preferred_velocity_r: Vector3::from(out.preferred_velocity),
            reference_r: Vector3::from(out.reference.position[0]),
            outcome: out.outcome,
            time_to_collision: out.time_to_collision,
            tick_latency_us: elapsed_us,
            backend: out.backend,
            rotor_thrust_n: if self.k == 0 { &[] } else { &rotor },
            rotor_range_n: self.rotor_since_tick.take(),
            min_clearance_m: clearance,
            cloud: cloud.as_ref(),
            counts: (
                out.counts.velocity_samples,
                out.counts.outside_cco,
                out.counts.feasible_pairs,
            ),
        };
        if let Some(rec) = &mut self.recording {
            rec.tick(&frame);
        }
        if let (Some(cloud), Some(c)) = (cloud, clearance)
            && self
                .closest_cloud
                .as_ref()
                .is_none_or(|b| c < b.clearance_m)
        {
            self.closest_cloud = Some(ClosestCloud {
                t,
                clearance_m: c,
                cloud,
                preferred_velocity_r: Vector3::from(out.preferred_velocity),
                target_velocity_r: Vector3::from(out.target_velocity),
            });
        }
    }

    /// Applies the guidance's answer to [`Self::tick_request`], which took `elapsed_us`.
    ///
    /// # Panics
    /// When no tick is due ([`Self::needs_tick`]): a second answer would replace the held
    /// target mid-interval.
    pub fn apply_tick(&mut self, out: &TickResponse, elapsed_us: f64) {
        assert!(
            self.needs_tick(),
            "no guidance tick is due at t = {}",
            self.time()
        );
        // The session is the source of truth for the reference (it advanced it exactly over
        // the tick; the local copy agrees to roundoff).
        for (row, r) in self
            .reference
            .position
            .iter_mut()
            .zip(&out.reference.position)
        {
            *row = Vector3::from(*r);
        }
        self.reference.heading.clone_from(&out.reference.heading);
        let t = self.time();
        self.fallback.tick(
            TickAnchor {
                tick: self.tick_count,
                t,
                reference: self.reference.clone(),
                hold: Target {
                    velocity_r: self.v_star,
                    heading: self.psi_star,
                },
                desired_heading: self.sc.desired_heading(t),
            },
            out.outcome,
        );
        self.v_star = Vector3::from(out.target_velocity);
        self.psi_star = out.target_heading;
        if out.backend == Backend::Gpu {
            self.gpu_ticks += 1;
            self.adapter.clone_from(&out.adapter);
        }
        self.acc.escalated += u64::from(out.escalated);
        match out.outcome {
            Outcome::CollisionFree => self.acc.outcomes[0] += 1,
            Outcome::MaxTimeToCollision => self.acc.outcomes[1] += 1,
            Outcome::NoFeasibleSample => self.acc.outcomes[2] += 1,
        }
        self.tick_us.push(elapsed_us);
        if self.recording.is_some() || out.diagnostics.is_some() {
            self.record_tick(out, elapsed_us);
        }
        self.tick_count += 1;
        self.ticked = true;
    }

    /// Stops the run here with `kind` and `message` (recorded in `failed`).
    pub fn fail(&mut self, kind: FailureKind, message: String) {
        self.failed = Some(RunFailure {
            kind,
            t: self.time(),
            message,
        });
        self.done = true;
    }

    /// Whether the run has collided so far and not failed (for progress reports).
    #[must_use]
    pub fn collided(&self) -> bool {
        self.acc.collisions > 0 && self.failed.is_none()
    }

    /// Whether the run is over (the scenario's end, or a failure).
    #[must_use]
    pub fn done(&self) -> bool {
        self.done
    }

    /// One control step: the direct stage's targets on a tick step, the controller, the
    /// metrics over this step, the plant and the filters over [t_k, t_k+1]. Returns whether
    /// the run goes on.
    ///
    /// # Panics
    /// When a guidance tick is due and [`Self::apply_tick`] was not called.
    pub fn step(&mut self) -> bool {
        if self.done {
            return false;
        }
        let k = self.k;
        let t = self.time();
        if k.is_multiple_of(self.steps_per_tick) {
            match self.mode.guidance() {
                None => {
                    let t0 = Instant::now();
                    let (v, psi) = match self.direct_target {
                        Some(target) => (target.velocity_r, target.heading),
                        None => (
                            preferred_velocity(
                                &self.reference.position[0],
                                &self.sc.goal_r,
                                // v_pref in V ⊖ B(0, ε^v), as the tightening modes use.
                                self.gp.speed_limit(Mode::Robust),
                                self.gp.k_pref,
                            ),
                            self.sc.desired_heading(t),
                        ),
                    };
                    self.v_star = v;
                    self.psi_star = unwrap_near(psi, self.reference.heading[0]);
                    self.tick_us.push(t0.elapsed().as_secs_f64() * 1e6);
                }
                Some(_) => assert!(self.ticked, "a guidance tick is due at t = {t}"),
            }
        }
        self.ticked = false;
        let signals = ReferenceSignals::from_state(
            &self.filters,
            &self.reference,
            self.v_star,
            self.psi_star,
        );
        let out = match self.controller.command(t, &self.x, &signals) {
            Ok(out) => out,
            Err(e) => {
                self.fail(FailureKind::Command, e.to_string());
                return false;
            }
        };
        let rotor = self.controller.rotor_commands();
        if !self.x.is_finite() || !rotor.iter().all(|f| f.is_finite()) {
            self.fail(
                FailureKind::NonFinite,
                "the state or the rotor commands are not finite".into(),
            );
            return false;
        }
        let (x, acc) = (&self.x, &mut self.acc);
        // Metrics over every step.
        let d_br = x.d_br();
        let att_err = rotation_angle(&(d_br * out.command.d_br.transpose()));
        let speed = x.v_r.norm();
        acc.max_speed = acc.max_speed.max(speed);
        if speed > self.gp.v_max {
            acc.speed_violations += 1;
        }
        if !self.vehicle.thrusts_in_bounds(rotor) {
            acc.thrust_violations += 1;
        }
        for &f in rotor {
            for r in [
                acc.rotor_range.get_or_insert([f, f]),
                self.rotor_since_tick.get_or_insert([f, f]),
            ] {
                r[0] = r[0].min(f);
                r[1] = r[1].max(f);
            }
        }
        acc.max_position_error = acc.max_position_error.max(out.position.r_err.norm());
        acc.max_velocity_error = acc.max_velocity_error.max(out.position.v_err.norm());
        if k > 0 {
            acc.max_attitude_error = acc.max_attitude_error.max(att_err);
        }
        acc.max_sliding_norm = acc.max_sliding_norm.max(out.attitude.s.norm());
        let dw = delta_w(
            &signals,
            &out,
            self.vehicle.inertia_b(),
            self.vehicle.inertia_inv_b(),
            self.gravity,
        );
        for (m, d) in acc.max_delta_w.iter_mut().zip(dw.iter()) {
            *m = m.max(d.abs());
        }
        let to_goal = x.r_r - self.sc.goal_r;
        acc.max_goal_advance = acc.max_goal_advance.max(to_goal.dot(&self.goal_dir));
        if self.time_to_goal.is_none() && to_goal.norm() < GOAL_RADIUS {
            self.time_to_goal = Some(t);
        }
        let mut clearances = Vec::new();
        for (i, ob) in self.sc.obstacles.iter().enumerate() {
            let clearance = (x.r_r - ob.position(t)).norm() - self.collision_distance[i];
            acc.min_clearance = Some(
                acc.min_clearance
                    .map_or(clearance, |c: f64| c.min(clearance)),
            );
            if clearance <= 0.0 {
                if !self.inside[i] {
                    self.inside[i] = true;
                    acc.collisions += 1;
                    self.fallback.contact(t, speed);
                    self.depth[i] = 0.0;
                    if let Some(rec) = &mut self.recording {
                        rec.collision(t, &format!("o{i}"), clearance);
                    }
                }
                self.depth[i] = self.depth[i].max(-clearance);
            } else if self.inside[i] {
                self.inside[i] = false;
                acc.collision_depths.push(self.depth[i]);
            }
            if self.record_every > 0 {
                clearances.push(clearance);
            }
        }

        // Every step is kept for the figures (their decimation keeps each stretch's extremes);
        // `record_every` thins the CSV only.
        if self.record_every > 0 {
            let e = Euler123::from_dcm(&d_br);
            let ec = out.command.euler;
            // ψ̄ is the filter's (unwrapped) heading; show ψ on the same branch.
            let psi = unwrap_near(e.psi, ec.psi);
            self.series.push(Row {
                t,
                r: x.r_r,
                r_cmd: self.reference.position[0],
                v: x.v_r,
                v_cmd: self.reference.position[1],
                euler: Vector3::new(e.phi, e.theta, psi),
                euler_cmd: Vector3::new(ec.phi, ec.theta, ec.psi),
                omega_b: x.omega_b,
                omega_cmd_b: out.command.omega_b,
                rotor: rotor.to_vec(),
                force_cmd: out.position.force.f_r,
                torque_cmd_b: out.attitude.torque_b,
                sliding_norm: out.attitude.s.norm(),
                attitude_error: att_err,
                fd_hat: out.position.fd_hat_r,
                fd: self.plant.disturbance().force_r(t, x),
                clearance: clearances,
                delta_w: dw,
            });
        }
        if k == self.n_steps {
            self.done = true;
            return false;
        }
        let (next, applied) = self
            .plant
            .step(t, &self.x, rotor, self.dt, &mut self.scratch);
        self.controller.applied(applied.thrust);
        self.filters
            .step(&mut self.reference, self.v_star, self.psi_star);
        self.x = next;
        self.k += 1;
        self.observe_if_due();
        true
    }

    /// The hindsight class of the first contact from `anchor` ([`super::hindsight`]); None
    /// in `direct` (and, logged, if the classification could not be set up).
    fn classify(&self, anchor: &TickAnchor) -> Option<CollisionClass> {
        let mode = self.mode.guidance()?;
        let started = Instant::now();
        let input = HindsightInput {
            mode,
            params: &self.gp,
            gains: &self.gains,
            vehicle: &self.vehicle,
            samples: &self.samples,
            tick: anchor.tick,
            t0_s: anchor.t,
            reference: &anchor.reference,
            hold: anchor.hold,
            goal_r: self.sc.goal_r,
            desired_heading: anchor.desired_heading,
            obstacles: &self.sc.obstacles,
        };
        match super::hindsight::classify(&input) {
            Ok(h) => {
                tracing::debug!(
                    seed = self.seed,
                    mode = mode.name(),
                    t0_s = anchor.t,
                    class = h.class.name(),
                    samples = h.samples,
                    reachable = h.reachable,
                    tolerance_m = h.tolerance_m,
                    elapsed_s = started.elapsed().as_secs_f64(),
                    "hindsight classification of the first contact"
                );
                Some(h.class)
            }
            Err(e) => {
                tracing::warn!(
                    seed = self.seed,
                    "cannot classify the collision by hindsight: {e}"
                );
                None
            }
        }
    }

    /// Keeps the tick problems a transport recorded (see [`SimConfig::record_ticks`]).
    pub fn set_recorded_ticks(&mut self, ticks: Vec<OwnedProblem>) {
        self.ticks = ticks;
    }

    /// The run's outputs: the SPEC §5 summary (over every step flown), the series, the
    /// plot data.
    #[must_use]
    pub fn finish(mut self) -> RunOutput {
        for (i, &ins) in self.inside.iter().enumerate() {
            if ins {
                self.acc.collision_depths.push(self.depth[i]);
            }
        }
        let period_s = self.steps_per_tick as f64 * self.dt;
        let contact = self.fallback.first_contact.clone();
        let collision_class = contact
            .as_ref()
            .and_then(|c| c.anchor.as_ref())
            .and_then(|a| self.classify(a));
        if let (Some(rec), Some(c), Some(class)) = (&mut self.recording, &contact, collision_class)
        {
            rec.note(
                self.k as f64 / self.rate,
                format!(
                    "first contact at t = {:.2} s, speed {:.2} m/s, after {:.2} s of max_time_to_collision ticks: collision_class {class} (hindsight from the tick at t = {:.2} s)",
                    c.t,
                    c.speed_mps,
                    c.fallback_ticks as f64 * period_s,
                    c.anchor.as_ref().map_or(c.t, |a| a.t),
                ),
            );
        }
        let acc = &self.acc;
        let summary = Summary {
            scenario: self.sc.name.clone(),
            seed: self.seed,
            sample_seed: self.samples.seed,
            mode: self.mode.name().to_owned(),
            samples: self.samples.preset.name().to_owned(),
            fallback: self.gp.fallback.name().to_owned(),
            duration_s: self.sc.duration,
            failed: self.failed.clone(),
            collisions: acc.collisions,
            collisions_5cm: acc.collision_depths.iter().filter(|&&d| d > 0.05).count() as u32,
            min_clearance_m: acc.min_clearance,
            max_speed_mps: acc.max_speed,
            velocity_constraint_ok: acc.speed_violations == 0,
            thrust_constraint_ok: acc.thrust_violations == 0,
            thrust_violation_steps: acc.thrust_violations,
            rotor_thrust_range_n: acc.rotor_range.unwrap_or([0.0, 0.0]),
            max_position_error_m: acc.max_position_error,
            max_velocity_error_mps: acc.max_velocity_error,
            max_attitude_error_rad: acc.max_attitude_error,
            max_sliding_norm: acc.max_sliding_norm,
            max_delta_w: acc.max_delta_w,
            final_distance_m: (self.x.r_r - self.sc.goal_r).norm(),
            time_to_goal_s: self.time_to_goal,
            goal_overshoot_m: acc.max_goal_advance.max(0.0),
            guidance_ticks: self.tick_us.len() as u64,
            outcomes: super::record::OutcomeCounts {
                collision_free: acc.outcomes[0],
                max_time_to_collision: acc.outcomes[1],
                no_feasible_sample: acc.outcomes[2],
            },
            fallback_ticks: acc.outcomes[1] + acc.outcomes[2],
            escalated_ticks: acc.escalated,
            longest_fallback_s: self.fallback.longest as f64 * period_s,
            fallback_before_contact_s: contact.as_ref().map(|c| c.fallback_ticks as f64 * period_s),
            speed_at_contact_mps: contact.as_ref().map(|c| c.speed_mps),
            collision_class,
            gpu_ticks: self.gpu_ticks,
            adapter: self.adapter.clone(),
            guidance_p50_us: percentile(&mut self.tick_us.clone(), 0.5),
            guidance_p99_us: percentile(&mut self.tick_us, 0.99),
            wall_s: self.started.elapsed().as_secs_f64(),
        };
        RunOutput {
            recorded: self
                .recording
                .take()
                .map(|r| r.close().map_err(|e| e.to_string())),
            closest_cloud: self.closest_cloud.take(),
            ticks: self.ticks,
            summary,
            series: self.series,
            record_every: self.record_every,
            obstacles: self.sc.obstacles.clone(),
            rotor_bounds: (
                self.vehicle.rotor_min().to_vec(),
                self.vehicle.rotor_max().to_vec(),
            ),
            v_max: self.gp.v_max,
            collision_distance: self.collision_distance,
        }
    }
}

/// δω̄ of (70): the commanded `ω̄̇ − J⁻¹[J ω̄×] ω̄` minus its nominal value from the reference
/// alone — n̄ⁿ from `ā + g e3` and its derivatives (68), the heading command and its rates — as
/// the thrust test predicts it, both at the same instant. (The controller feeds ω̄̇ half a step
/// ahead to offset the zero-order hold: that is the same trajectory shifted by δ/2, which the
/// thrust test's continuous-time prediction passes through; it is not part of δω̄.)
fn delta_w(
    signals: &ReferenceSignals,
    out: &crate::control::ControlOutput,
    inertia_b: &nalgebra::Matrix3<f64>,
    inertia_inv_b: &nalgebra::Matrix3<f64>,
    gravity: f64,
) -> Vector3<f64> {
    let p = &signals.position;
    let h = &signals.heading;
    let tilt = Tilt::from_force(&(p.a + Vector3::new(0.0, 0.0, gravity)), &p.j, &p.s);
    let (wn, wn_dot) = tilt.rate_parts().body_rates(h.psi, h.psi_dot, h.psi_ddot);
    let w = out.command.omega_b;
    let gyro = |w: &Vector3<f64>| inertia_inv_b * (inertia_b * w).cross(w);
    (out.command.omega_dot_b - gyro(&w)) - (wn_dot - gyro(&wn))
}

/// Runs one closed loop to the scenario's end, the guidance over `config.transport`. A run that
/// cannot go on (a command the controller refuses, a non-finite state, a refused tick) stops
/// there and says why in `summary.failed`; an invalid configuration is an error, and so is a
/// robust run whose tightened rotor band is empty ([`SimError::EmptyRotorBand`], before
/// anything is set up: [`ClosedLoop::refused`] records such a run as failed instead).
pub fn run(config: &SimConfig) -> Result<RunOutput, SimError> {
    if let Some(e) = empty_rotor_band(config) {
        return Err(SimError::EmptyRotorBand(e));
    }
    let mut cl = ClosedLoop::new(config)?;
    let mut stage = Stage::new(config)?;
    if let (Some(req), Some(client)) = (cl.session_request(), stage.client())
        && let Err(e) = client.start(&req)
    {
        cl.fail(FailureKind::Guidance, e.to_string());
    }
    loop {
        if cl.needs_tick() {
            let client = stage.client().expect("a guided loop has a client");
            let t0 = Instant::now();
            match client.tick(&cl.tick_request()) {
                Ok(out) => cl.apply_tick(&out, t0.elapsed().as_secs_f64() * 1e6),
                Err(e) => cl.fail(FailureKind::Guidance, e.to_string()),
            }
        }
        if !cl.step() {
            break;
        }
    }
    if let Some(client) = stage.client()
        && let Err(e) = client.finish()
    {
        tracing::warn!("could not end the guidance session: {e}");
    }
    if let Stage::InProcess(c) = &mut stage {
        cl.set_recorded_ticks(c.take_recorded());
    }
    let out = cl.finish();
    if let Some(Err(e)) = &out.recorded {
        return Err(SimError::Recording(e.clone()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn anchor(tick: u64) -> TickAnchor {
        TickAnchor {
            tick,
            t: tick as f64 * 0.02,
            reference: ReferenceState {
                position: vec![Vector3::zeros(); 4],
                heading: vec![0.0; 2],
            },
            hold: Target {
                velocity_r: Vector3::zeros(),
                heading: 0.0,
            },
            desired_heading: 0.0,
        }
    }

    #[test]
    fn fallback_stretches_and_the_contact_anchor() {
        // Given ticks free, fallback ×2, hold, fallback ×3, free, fallback: a hold certifies
        // nothing either, so the longest stretch is 6 ticks (1 … 6); a contact now anchors at
        // the last stretch's first tick (8) with 1 tick of fallback; a later contact changes
        // nothing.
        use Outcome::{CollisionFree as F, MaxTimeToCollision as M, NoFeasibleSample as N};
        let mut log = FallbackLog::default();
        for (k, o) in [F, M, M, N, M, M, M, F, M].into_iter().enumerate() {
            log.tick(anchor(k as u64), o);
        }
        assert_eq!((log.current, log.longest), (1, 6));
        log.contact(0.15, 2.0);
        let c = log.first_contact.clone().unwrap();
        assert_eq!((c.fallback_ticks, c.anchor.unwrap().tick), (1, 8));
        assert_eq!((c.t, c.speed_mps), (0.15, 2.0));
        log.tick(anchor(7), F);
        log.contact(0.2, 1.0);
        assert_eq!(log.first_contact.unwrap().t, 0.15);
        // A contact while the tick in force is not a fallback tick anchors at that tick, with 0.
        let mut log = FallbackLog::default();
        for (k, o) in [M, M, F].into_iter().enumerate() {
            log.tick(anchor(k as u64), o);
        }
        log.contact(0.06, 1.0);
        let c = log.first_contact.unwrap();
        assert_eq!((c.fallback_ticks, c.anchor.unwrap().tick), (0, 2));
        assert_eq!(log.longest, 2);
        // No tick at all (direct): no anchor.
        let mut log = FallbackLog::default();
        log.contact(0.0, 0.0);
        assert!(log.first_contact.unwrap().anchor.is_none());
    }
}

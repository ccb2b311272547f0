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

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::record::{Accumulator, Row, Summary, percentile};
use super::scenario::{Scenario, ScenarioKind};
use crate::control::command::Tilt;
use crate::control::{ControlParams, Controller, ReferenceSignals, initial_reference};
use crate::error::{ParamError, SimError};
use crate::guidance::OwnedProblem;
use crate::guidance::backend::{Backend, BackendKind};
use crate::guidance::params::ObstacleTracking;
use crate::guidance::preferred::{preferred_velocity, unwrap_near};
use crate::guidance::samples::SampleSpec;
use crate::guidance::{GuidanceParams, Mode, Outcome};
use crate::math::filter::ReferenceFilters;
use crate::math::so3::{Euler123, rotation_angle};
use crate::model::disturbance::{Disturbance, Sinusoidal};
use crate::model::plant::{Plant, PlantState};
use crate::model::vehicle::Vehicle;
use crate::service::ServiceConfig;
use crate::service::client::{GuidanceClient, HttpClient, InProcess};
use crate::service::server::Loopback;
use crate::service::validate::{samples_dto, state_dto};
use crate::service::wire::{
    CreateSessionRequest, DesiredDto, DesiredUpdateDto, SessionObstacleDto, SessionTickRequest,
    VehicleSpec,
};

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
    /// Controller gains.
    pub control: ControlParams,
    /// Guidance parameters (filters, bounds, v_pref; shared by `direct`).
    pub guidance: GuidanceParams,
    /// Guidance samples.
    pub samples: SampleSpec,
    /// Obstacle differentiators.
    pub tracking: ObstacleTracking,
    /// Disturbance acting on the plant.
    pub disturbance: Arc<dyn Disturbance>,
    /// Plant and controller rate \[Hz\].
    pub control_rate_hz: u32,
    /// Guidance rate \[Hz\]; must divide the control rate.
    pub guidance_rate_hz: u32,
    /// Whether the plant clips rotor thrusts to F.
    pub saturate_rotors: bool,
    /// Record one time-series row every this many control steps (0: none).
    pub record_every: usize,
    /// Sampler backend of the guidance ticks (in-process and loopback; a running service
    /// answers with its own).
    pub backend: BackendKind,
    /// How the guidance is reached.
    pub transport: Transport,
    /// Keep every tick's problem in [`RunOutput::ticks`] (to replay them on another backend).
    pub record_ticks: bool,
}

impl SimConfig {
    /// The SPEC defaults for scenario `kind` drawn from `seed`, flown in `mode` on vehicle
    /// `quad-x`: the paper's disturbances, 1 kHz control, 50 Hz guidance, rotor saturation as
    /// SPEC §3 says (robust only), every step recorded.
    #[must_use]
    pub fn new(kind: ScenarioKind, seed: u64, mode: SimMode) -> Self {
        let control = ControlParams::default();
        Self {
            scenario: Scenario::new(kind, seed),
            seed,
            mode,
            vehicle: Vehicle::quad_x(),
            guidance: GuidanceParams::matching(&control),
            control,
            samples: SampleSpec::default(),
            tracking: ObstacleTracking::default(),
            disturbance: Arc::new(Sinusoidal::paper()),
            control_rate_hz: 1000,
            guidance_rate_hz: 50,
            saturate_rotors: mode.guidance().is_some_and(Mode::saturates_rotors),
            record_every: 1,
            backend: BackendKind::Cpu,
            transport: Transport::InProcess,
            record_ticks: false,
        }
    }
}

/// The result of a run.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// SPEC §5 summary.
    pub summary: Summary,
    /// Recorded rows (every `record_every` steps).
    pub series: Vec<Row>,
    /// Rotor thrust bounds \[N\] (for plots).
    pub rotor_bounds: (Vec<f64>, Vec<f64>),
    /// Speed limit [m/s] (for plots).
    pub v_max: f64,
    /// Sum of the vehicle's and each obstacle's radius \[m\] (for plots).
    pub collision_distance: Vec<f64>,
    /// Every tick's problem when `record_ticks` was set.
    pub ticks: Vec<OwnedProblem>,
}

/// The guidance stage of the loop.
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
    fn client(&mut self) -> Option<&mut dyn GuidanceClient> {
        match self {
            Self::Direct => None,
            Self::InProcess(c) => Some(c.as_mut()),
            Self::Http { client, .. } => Some(client),
        }
    }
}

fn guidance_error(e: crate::service::client::ClientError) -> SimError {
    SimError::Guidance(e.to_string())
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

/// Runs one closed loop to the scenario's end.
pub fn run(config: &SimConfig) -> Result<RunOutput, SimError> {
    let started = Instant::now();
    let sc = &config.scenario;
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
        return Err(ParamError::invalid("guidance_rate_hz", "must divide the control rate").into());
    }
    ParamError::check_positive("duration", sc.duration)?;
    if sc.heading_profile.is_empty() {
        return Err(ParamError::invalid("heading_profile", "needs at least one entry").into());
    }
    if config.guidance.h != config.control.h {
        return Err(ParamError::invalid("guidance.h", "must equal the controller's h").into());
    }
    let rate = f64::from(config.control_rate_hz);
    let dt = 1.0 / rate;
    let steps_per_tick = u64::from(config.control_rate_hz / config.guidance_rate_hz);
    let n_steps = (sc.duration * rate).round() as u64;

    let vehicle = config.vehicle.clone();
    let mass = vehicle.mass();
    let gravity = config.control.gravity;
    let gp = &config.guidance;
    let h = config.control.h;
    let mut filters = ReferenceFilters::new(h, gp.tau_p, gp.tau_psi, dt)?;
    let mut x = PlantState::at_rest(sc.start_r, sc.start_psi);
    // Hovering: the initial total thrust is m g.
    let mut reference = initial_reference(h, &x, mass, gravity, mass * gravity);
    let mut controller = Controller::new(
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
    let mut stage = match (config.mode.guidance(), &config.transport) {
        (None, _) => Stage::Direct,
        (Some(_), Transport::InProcess) => {
            let mut c =
                InProcess::new(config.backend).map_err(|e| SimError::Backend(e.to_string()))?;
            if config.record_ticks {
                c.record_problems();
            }
            Stage::InProcess(Box::new(c))
        }
        (Some(_), Transport::Loopback) => {
            let server = Loopback::start(ServiceConfig {
                backend: config.backend,
                log_requests: false,
                ..ServiceConfig::default()
            })
            .map_err(|e| SimError::Backend(e.to_string()))?;
            Stage::Http {
                client: HttpClient::new(&server.url()),
                _server: Some(server),
            }
        }
        (Some(_), Transport::Service(url)) => Stage::Http {
            client: HttpClient::new(url),
            _server: None,
        },
    };
    if let (Some(mode), Some(client)) = (config.mode.guidance(), stage.client()) {
        client
            .start(&CreateSessionRequest {
                mode,
                vehicle: VehicleSpec::Params(vehicle.params()),
                params: Some(serde_json::to_value(gp).expect("params serialize")),
                samples: samples_dto(&config.samples),
                tracking: Some(config.tracking.clone()),
                control_dt: Some(dt),
                initial_state: state_dto(&x, Some(0.0)),
                desired: DesiredDto {
                    position: sc.goal_r.into(),
                    heading: Some(sc.desired_heading(0.0)),
                },
            })
            .map_err(guidance_error)?;
    }
    let collision_distance: Vec<f64> = sc
        .obstacles
        .iter()
        .map(|o| vehicle.radius() + o.radius)
        .collect();

    let goal_dir = (sc.goal_r - sc.start_r).normalize();
    let mut acc = Accumulator::default();
    let mut series = Vec::new();
    let mut tick_us = Vec::with_capacity((n_steps / steps_per_tick + 1) as usize);
    let mut scratch = Vec::with_capacity(vehicle.rotor_count());
    let mut inside = vec![false; sc.obstacles.len()];
    let mut depth = vec![0.0_f64; sc.obstacles.len()];
    let (mut gpu_ticks, mut adapter) = (0u64, None);
    let mut v_star = reference.position[1];
    let mut psi_star = reference.heading[0];

    for k in 0..=n_steps {
        let t = k as f64 / rate;
        if k % steps_per_tick == 0 {
            let t0 = Instant::now();
            match &mut stage {
                Stage::Direct => {
                    v_star = preferred_velocity(
                        &reference.position[0],
                        &sc.goal_r,
                        // v_pref in V ⊖ B(0, ε^v), as the tightening modes use.
                        gp.speed_limit(Mode::Robust),
                        gp.k_pref,
                    );
                    psi_star = unwrap_near(sc.desired_heading(t), reference.heading[0]);
                }
                Stage::InProcess(_) | Stage::Http { .. } => {
                    let client = stage.client().expect("a guided stage has a client");
                    let out = client
                        .tick(&SessionTickRequest {
                            t,
                            state: state_dto(&x, None),
                            desired: Some(DesiredUpdateDto {
                                position: None,
                                heading: Some(sc.desired_heading(t)),
                            }),
                            obstacles: sc
                                .obstacles
                                .iter()
                                .enumerate()
                                .map(|(i, o)| SessionObstacleDto {
                                    id: format!("o{i}"),
                                    position: o.position(t).into(),
                                    velocity: o.velocity(t).into(),
                                    radius: o.radius,
                                })
                                .collect(),
                        })
                        .map_err(guidance_error)?;
                    // The session is the source of truth for the reference (it advanced it
                    // exactly over the tick; the local copy agrees to roundoff).
                    for (row, r) in reference.position.iter_mut().zip(&out.reference.position) {
                        *row = Vector3::from(*r);
                    }
                    reference.heading.clone_from(&out.reference.heading);
                    v_star = Vector3::from(out.target_velocity);
                    psi_star = out.target_heading;
                    if out.backend == Backend::Gpu {
                        gpu_ticks += 1;
                        adapter.clone_from(&out.adapter);
                    }
                    match out.outcome {
                        Outcome::CollisionFree => acc.outcomes[0] += 1,
                        Outcome::MaxTimeToCollision => acc.outcomes[1] += 1,
                        Outcome::NoFeasibleSample => acc.outcomes[2] += 1,
                    }
                }
            }
            tick_us.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        let signals = ReferenceSignals::from_state(&filters, &reference, v_star, psi_star);
        let out = controller
            .command(t, &x, &signals)
            .map_err(|e| SimError::Diverged {
                t,
                reason: e.to_string(),
            })?;
        let rotor = controller.rotor_commands();
        if !x.is_finite() || !rotor.iter().all(|f| f.is_finite()) {
            return Err(SimError::Diverged {
                t,
                reason: "the state or the rotor commands are not finite".into(),
            });
        }

        // Metrics over every step.
        let d_br = x.d_br();
        let att_err = rotation_angle(&(d_br * out.command.d_br.transpose()));
        let speed = x.v_r.norm();
        acc.max_speed = acc.max_speed.max(speed);
        if speed > gp.v_max {
            acc.speed_violations += 1;
        }
        if !vehicle.thrusts_in_bounds(rotor) {
            acc.thrust_violations += 1;
        }
        for &f in rotor {
            let r = acc.rotor_range.get_or_insert([f, f]);
            r[0] = r[0].min(f);
            r[1] = r[1].max(f);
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
            vehicle.inertia_b(),
            vehicle.inertia_inv_b(),
            gravity,
        );
        for (m, d) in acc.max_delta_w.iter_mut().zip(dw.iter()) {
            *m = m.max(d.abs());
        }
        acc.max_goal_advance = acc.max_goal_advance.max((x.r_r - sc.goal_r).dot(&goal_dir));
        let mut clearances = Vec::new();
        for (i, ob) in sc.obstacles.iter().enumerate() {
            let clearance = (x.r_r - ob.position(t)).norm() - collision_distance[i];
            acc.min_clearance = Some(
                acc.min_clearance
                    .map_or(clearance, |c: f64| c.min(clearance)),
            );
            if clearance <= 0.0 {
                if !inside[i] {
                    inside[i] = true;
                    acc.collisions += 1;
                    depth[i] = 0.0;
                }
                depth[i] = depth[i].max(-clearance);
            } else if inside[i] {
                inside[i] = false;
                acc.collision_depths.push(depth[i]);
            }
            if config.record_every > 0 {
                clearances.push(clearance);
            }
        }

        if config.record_every > 0 && k % config.record_every as u64 == 0 {
            let e = Euler123::from_dcm(&d_br);
            let ec = out.command.euler;
            // ψ̄ is the filter's (unwrapped) heading; show ψ on the same branch.
            let psi = unwrap_near(e.psi, ec.psi);
            series.push(Row {
                t,
                r: x.r_r,
                r_cmd: reference.position[0],
                v: x.v_r,
                v_cmd: reference.position[1],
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
                fd: plant.disturbance().force_r(t, &x),
                clearance: clearances,
                delta_w: dw,
            });
        }
        if k == n_steps {
            break;
        }
        let (next, applied) = plant.step(t, &x, rotor, dt, &mut scratch);
        controller.applied(applied.thrust);
        filters.step(&mut reference, v_star, psi_star);
        x = next;
    }
    for (i, &ins) in inside.iter().enumerate() {
        if ins {
            acc.collision_depths.push(depth[i]);
        }
    }

    let summary = Summary {
        scenario: sc.kind.name().to_owned(),
        seed: config.seed,
        mode: config.mode.name().to_owned(),
        duration_s: sc.duration,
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
        final_distance_m: (x.r_r - sc.goal_r).norm(),
        goal_overshoot_m: acc.max_goal_advance.max(0.0),
        guidance_ticks: tick_us.len() as u64,
        outcomes: super::record::OutcomeCounts {
            collision_free: acc.outcomes[0],
            max_time_to_collision: acc.outcomes[1],
            no_feasible_sample: acc.outcomes[2],
        },
        gpu_ticks,
        adapter,
        guidance_p50_us: percentile(&mut tick_us.clone(), 0.5),
        guidance_p99_us: percentile(&mut tick_us, 0.99),
        wall_s: started.elapsed().as_secs_f64(),
    };
    let ticks = match &mut stage {
        Stage::InProcess(c) => c.take_recorded(),
        Stage::Direct | Stage::Http { .. } => Vec::new(),
    };
    Ok(RunOutput {
        ticks,
        summary,
        series,
        rotor_bounds: (vehicle.rotor_min().to_vec(), vehicle.rotor_max().to_vec()),
        v_max: gp.v_max,
        collision_distance,
    })
}

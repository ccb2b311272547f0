//! The closed loop: target source (guidance stage) → reference filters → controller →
//! allocation → plant, at the rates of SPEC §4 (control and plant 1 kHz, RK4 with zero-order
//! hold; guidance 50 Hz, its targets held between ticks).
//!
//! Order within control step k (t_k = k/f_control):
//! 1. on a guidance tick, the target source sets the filter inputs (v*, ψ*) from the state at t_k;
//! 2. the controller reads the plant state and the filter state at t_k and commands rotor thrusts;
//! 3. the plant integrates [t_k, t_k+1] with those thrusts held; the controller is told the
//!    thrust actually produced; the filters advance exactly over the step with (v*, ψ*) held.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;

use super::record::{Accumulator, Row, Summary, percentile};
use super::scenario::{Scenario, ScenarioKind};
use crate::control::{ControlParams, Controller, ReferenceSignals, initial_reference};
use crate::error::{ParamError, SimError};
use crate::guidance::preferred::{preferred_velocity, unwrap_near};
use crate::math::filter::{ReferenceFilters, ReferenceState};
use crate::math::so3::{Euler123, rotation_angle};
use crate::model::disturbance::{Disturbance, Sinusoidal};
use crate::model::plant::{Plant, PlantState};
use crate::model::vehicle::Vehicle;

/// Reference-filter and preferred-velocity parameters (paper Table 1, SPEC §4).
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceParams {
    /// Position filter time constant τ_p [s].
    pub tau_p: f64,
    /// Heading filter time constant τ_ψ [s].
    pub tau_psi: f64,
    /// Speed limit v_max of V [m/s].
    pub v_max: f64,
    /// Velocity tracking bound ε^v [m/s] (V ⊖ B(0, ε^v)).
    pub epsilon_v: f64,
    /// Gain k of v_pref's magnitude min(v_max − ε^v, k·distance) [1/s].
    pub k_pref: f64,
}

impl Default for ReferenceParams {
    fn default() -> Self {
        Self {
            tau_p: 0.15,
            tau_psi: 0.2,
            v_max: 5.0,
            epsilon_v: 0.1,
            k_pref: 0.5,
        }
    }
}

/// Everything one closed-loop run needs.
#[derive(Debug)]
pub struct SimConfig {
    /// Scenario set-up.
    pub scenario: Scenario,
    /// Seed (recorded in the summary; scenarios that draw use it).
    pub seed: u64,
    /// Vehicle model.
    pub vehicle: Vehicle,
    /// Controller gains.
    pub control: ControlParams,
    /// Reference filters and v_pref.
    pub reference: ReferenceParams,
    /// Disturbance acting on the plant.
    pub disturbance: Arc<dyn Disturbance>,
    /// Plant and controller rate [Hz].
    pub control_rate_hz: u32,
    /// Guidance rate [Hz]; must divide the control rate.
    pub guidance_rate_hz: u32,
    /// Whether the plant clips rotor thrusts to F.
    pub saturate_rotors: bool,
    /// Record one time-series row every this many control steps (0: none).
    pub record_every: usize,
}

impl SimConfig {
    /// The SPEC defaults for `kind` on vehicle `quad-x`: the paper's disturbances, 1 kHz control,
    /// 50 Hz guidance; `track` does not saturate the rotors; every step recorded.
    #[must_use]
    pub fn new(kind: ScenarioKind) -> Self {
        Self {
            scenario: Scenario::new(kind),
            seed: 0,
            vehicle: Vehicle::quad_x(),
            control: ControlParams::default(),
            reference: ReferenceParams::default(),
            disturbance: Arc::new(Sinusoidal::paper()),
            control_rate_hz: 1000,
            guidance_rate_hz: 50,
            saturate_rotors: false,
            record_every: 1,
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
    /// Rotor thrust bounds [N] (for plots).
    pub rotor_bounds: (Vec<f64>, Vec<f64>),
    /// Speed limit [m/s] (for plots).
    pub v_max: f64,
}

/// The `track` target source: v* = v_pref from r̄ toward the goal, ψ* = ψ̌(t) unwrapped to the
/// representative nearest the heading command.
fn track_targets(
    scenario: &Scenario,
    reference: &ReferenceParams,
    state: &ReferenceState,
    t: f64,
) -> (Vector3<f64>, f64) {
    let v_star = preferred_velocity(
        &state.position[0],
        &scenario.goal_r,
        reference.v_max - reference.epsilon_v,
        reference.k_pref,
    );
    let psi_star = unwrap_near(scenario.desired_heading(t), state.heading[0]);
    (v_star, psi_star)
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
    let rate = f64::from(config.control_rate_hz);
    let dt = 1.0 / rate;
    let steps_per_tick = (config.control_rate_hz / config.guidance_rate_hz) as u64;
    let n_steps = (sc.duration * rate).round() as u64;

    let vehicle = config.vehicle.clone();
    let mass = vehicle.mass();
    let gravity = config.control.gravity;
    let h = config.control.h;
    let mut filters =
        ReferenceFilters::new(h, config.reference.tau_p, config.reference.tau_psi, dt)?;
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

    let goal_dir = (sc.goal_r - sc.start_r).normalize();
    let mut acc = Accumulator::default();
    let mut series = Vec::new();
    let mut tick_us = Vec::with_capacity((n_steps / steps_per_tick + 1) as usize);
    let mut scratch = Vec::with_capacity(vehicle.rotor_count());
    let mut v_star = reference.position[1];
    let mut psi_star = reference.heading[0];

    for k in 0..=n_steps {
        let t = k as f64 / rate;
        if k % steps_per_tick == 0 {
            let t0 = Instant::now();
            (v_star, psi_star) = track_targets(sc, &config.reference, &reference, t);
            tick_us.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        let signals = ReferenceSignals::from_state(&filters, &reference, v_star, psi_star);
        let out = controller.command(t, &x, &signals);
        let rotor = controller.rotor_commands();
        if !out.command.thrust.is_finite() || !x.is_finite() || out.command.euler.theta.abs() > 1.5
        {
            return Err(SimError::Diverged {
                t,
                reason: format!(
                    "thrust {:.3} N, pitch command {:.3} rad",
                    out.command.thrust, out.command.euler.theta
                ),
            });
        }

        // Metrics over every step.
        let d_br = x.d_br();
        let att_err = rotation_angle(&(d_br * out.command.d_br.transpose()));
        let speed = x.v_r.norm();
        acc.max_speed = acc.max_speed.max(speed);
        if speed > config.reference.v_max {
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
        acc.max_goal_advance = acc.max_goal_advance.max((x.r_r - sc.goal_r).dot(&goal_dir));

        if config.record_every > 0 && k % config.record_every as u64 == 0 {
            let e = Euler123::from_dcm(&d_br);
            let ec = out.command.euler;
            series.push(Row {
                t,
                r: x.r_r,
                r_cmd: reference.position[0],
                v: x.v_r,
                v_cmd: reference.position[1],
                euler: Vector3::new(e.phi, e.theta, e.psi),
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

    let summary = Summary {
        scenario: sc.kind.name().to_owned(),
        seed: config.seed,
        mode: "none".to_owned(),
        duration_s: sc.duration,
        collisions: 0,
        min_clearance_m: None,
        max_speed_mps: acc.max_speed,
        velocity_constraint_ok: acc.speed_violations == 0,
        thrust_constraint_ok: acc.thrust_violations == 0,
        thrust_violation_steps: acc.thrust_violations,
        rotor_thrust_range_n: acc.rotor_range.unwrap_or([0.0, 0.0]),
        max_position_error_m: acc.max_position_error,
        max_velocity_error_mps: acc.max_velocity_error,
        max_attitude_error_rad: acc.max_attitude_error,
        max_sliding_norm: acc.max_sliding_norm,
        final_distance_m: (x.r_r - sc.goal_r).norm(),
        goal_overshoot_m: acc.max_goal_advance.max(0.0),
        guidance_ticks: tick_us.len() as u64,
        guidance_p50_us: percentile(&mut tick_us.clone(), 0.5),
        guidance_p99_us: percentile(&mut tick_us, 0.99),
        wall_s: started.elapsed().as_secs_f64(),
    };
    Ok(RunOutput {
        summary,
        series,
        rotor_bounds: (vehicle.rotor_min().to_vec(), vehicle.rotor_max().to_vec()),
        v_max: config.reference.v_max,
    })
}

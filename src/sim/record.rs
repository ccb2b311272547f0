//! What a closed-loop run records: a time series (one row per recorded control step) and the
//! summary of SPEC §5, accumulated over **every** control step whatever the recording stride.

use nalgebra::Vector3;
use serde::Serialize;

/// One recorded control instant. Vectors in the reference frame unless named `_b` (body).
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Time \[s\].
    pub t: f64,
    /// Position r \[m\].
    pub r: Vector3<f64>,
    /// Position command r̄ \[m\].
    pub r_cmd: Vector3<f64>,
    /// Velocity v [m/s].
    pub v: Vector3<f64>,
    /// Velocity command v̄ [m/s].
    pub v_cmd: Vector3<f64>,
    /// Attitude as 1-2-3 Euler angles (φ, θ, ψ) \[rad\].
    pub euler: Vector3<f64>,
    /// Attitude command (φ̄, θ̄, ψ̄) \[rad\].
    pub euler_cmd: Vector3<f64>,
    /// Angular velocity ω_b [rad/s].
    pub omega_b: Vector3<f64>,
    /// Angular velocity command ω̄_b [rad/s].
    pub omega_cmd_b: Vector3<f64>,
    /// Rotor thrust commands f̄^r \[N\].
    pub rotor: Vec<f64>,
    /// Force command f̄_c \[N\].
    pub force_cmd: Vector3<f64>,
    /// Torque command τ̄_b^c [N·m].
    pub torque_cmd_b: Vector3<f64>,
    /// ‖s‖ of (21) [1/s].
    pub sliding_norm: f64,
    /// Attitude error: rotation angle of D̃ \[rad\].
    pub attitude_error: f64,
    /// Disturbance force estimate f̂_d \[N\].
    pub fd_hat: Vector3<f64>,
    /// True disturbance force f_d \[N\].
    pub fd: Vector3<f64>,
    /// Clearance ‖r − r_i‖ − ρ_b − ρ_i to each obstacle \[m\].
    pub clearance: Vec<f64>,
    /// δω̄ of (70) [rad/s²] (what ΔW̄ must cover).
    pub delta_w: Vector3<f64>,
}

impl Row {
    /// CSV header, in the order of [`Row::values`]; units in the names.
    #[must_use]
    pub fn header(rotors: usize, obstacles: usize) -> Vec<String> {
        let mut h = vec!["t_s".to_owned()];
        let v3 = |h: &mut Vec<String>, name: &str, unit: &str| {
            for ax in ["x", "y", "z"] {
                h.push(format!("{name}_{ax}_{unit}"));
            }
        };
        v3(&mut h, "r", "m");
        v3(&mut h, "r_cmd", "m");
        v3(&mut h, "v", "mps");
        v3(&mut h, "v_cmd", "mps");
        for (name, cols) in [
            ("euler", ["phi", "theta", "psi"]),
            ("euler_cmd", ["phi", "theta", "psi"]),
        ] {
            for c in cols {
                h.push(format!("{name}_{c}_rad"));
            }
        }
        v3(&mut h, "omega_b", "radps");
        v3(&mut h, "omega_cmd_b", "radps");
        for i in 0..rotors {
            h.push(format!("rotor{}_n", i + 1));
        }
        v3(&mut h, "force_cmd", "n");
        v3(&mut h, "torque_cmd_b", "nm");
        h.push("sliding_norm".to_owned());
        h.push("attitude_error_rad".to_owned());
        v3(&mut h, "fd_hat", "n");
        v3(&mut h, "fd", "n");
        for i in 0..obstacles {
            h.push(format!("clearance{}_m", i + 1));
        }
        v3(&mut h, "delta_w", "radps2");
        h
    }

    /// The row's values in the order of [`Row::header`].
    #[must_use]
    pub fn values(&self) -> Vec<f64> {
        let mut v = vec![self.t];
        for x in [
            &self.r,
            &self.r_cmd,
            &self.v,
            &self.v_cmd,
            &self.euler,
            &self.euler_cmd,
            &self.omega_b,
            &self.omega_cmd_b,
        ] {
            v.extend(x.iter());
        }
        v.extend(&self.rotor);
        v.extend(self.force_cmd.iter());
        v.extend(self.torque_cmd_b.iter());
        v.push(self.sliding_norm);
        v.push(self.attitude_error);
        v.extend(self.fd_hat.iter());
        v.extend(self.fd.iter());
        v.extend(&self.clearance);
        v.extend(self.delta_w.iter());
        v
    }
}

/// The run summary of SPEC §5 (`summary.json`), plus a few fields that help read it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Scenario seed (the obstacles and the sensing are drawn from it).
    pub seed: u64,
    /// Seed of the guidance's velocity samples (derived from `seed` unless fixed).
    pub sample_seed: u64,
    /// Guidance mode (`direct`: no guidance).
    pub mode: String,
    /// Sample-set preset of the guidance.
    pub samples: String,
    /// How the fallback of (77) ranked candidates: `continuous` or `grid`.
    pub fallback: String,
    /// Simulated duration \[s\].
    pub duration_s: f64,
    /// `false`, or why the run stopped before `duration_s` (the figures cover the steps flown).
    #[serde(serialize_with = "false_or")]
    pub failed: Option<super::closed_loop::RunFailure>,
    /// Number of collisions (entries into ‖r − r_i‖ ≤ ρ_b + ρ_i).
    pub collisions: u32,
    /// Collisions whose deepest penetration exceeded 5 cm.
    pub collisions_5cm: u32,
    /// Smallest ‖r − r_i‖ − ρ_b − ρ_i \[m\]; null without obstacles.
    pub min_clearance_m: Option<f64>,
    /// max ‖v‖ [m/s].
    pub max_speed_mps: f64,
    /// Whether ‖v‖ ≤ v_max at every control step.
    pub velocity_constraint_ok: bool,
    /// Whether every rotor thrust command lay in F at every control step.
    pub thrust_constraint_ok: bool,
    /// Control steps whose rotor commands left F.
    pub thrust_violation_steps: u64,
    /// Smallest and largest rotor thrust command \[N\].
    pub rotor_thrust_range_n: [f64; 2],
    /// max ‖r − r̄‖ \[m\].
    pub max_position_error_m: f64,
    /// max ‖v − v̄‖ [m/s].
    pub max_velocity_error_mps: f64,
    /// max rotation angle of D̃ for t > 0 \[rad\].
    pub max_attitude_error_rad: f64,
    /// max ‖s‖ [1/s].
    pub max_sliding_norm: f64,
    /// Per-axis max |δω̄| [rad/s²]: the part of (70)'s angular-acceleration term that the
    /// nominal prediction (from the reference alone) misses; what ΔW̄ must cover.
    pub max_delta_w: [f64; 3],
    /// ‖r(T) − ř‖ \[m\] (at the last step flown).
    pub final_distance_m: f64,
    /// First time within 0.5 m of the goal \[s\]; null if never.
    pub time_to_goal_s: Option<f64>,
    /// Largest advance past the goal along the start→goal direction \[m\] (0 = no overshoot).
    pub goal_overshoot_m: f64,
    /// Guidance ticks.
    pub guidance_ticks: u64,
    /// How the guidance ticks ended (all zero in `direct`).
    pub outcomes: OutcomeCounts,
    /// Fallback ticks: ticks that certified nothing — `max_time_to_collision` (the fallback of
    /// eq. (77): every candidate inside the CCO, the one with the largest time to collision
    /// flown) and `no_feasible_sample` (the hold).
    pub fallback_ticks: u64,
    /// Ticks whose samples certified nothing and that were solved again with
    /// `samples.escalate` times more (adaptive escalation).
    pub escalated_ticks: u64,
    /// The longest uninterrupted stretch of fallback ticks \[s\] (ticks × the
    /// guidance period).
    pub longest_fallback_s: f64,
    /// With a collision: the length of the stretch of fallback ticks going on
    /// when the first contact began \[s\] (0 when the tick in force then was not one); null
    /// without a collision.
    pub fallback_before_contact_s: Option<f64>,
    /// With a collision: the vehicle's speed ‖v‖ at the first contact [m/s]; null without.
    pub speed_at_contact_mps: Option<f64>,
    /// With a collision in a guided mode: `avoidable` or `trapped`, by hindsight
    /// ([`super::hindsight`]: could a target within the rotor band, from the start of the
    /// fallback stretch before the first contact, have cleared the obstacles' true paths?);
    /// null without a collision (and in `direct`).
    pub collision_class: Option<super::hindsight::CollisionClass>,
    /// Ticks the GPU answered (the others ran on the CPU).
    pub gpu_ticks: u64,
    /// The GPU adapter, when the GPU answered.
    pub adapter: Option<String>,
    /// Median guidance tick time \[µs\].
    pub guidance_p50_us: f64,
    /// 99th-percentile guidance tick time \[µs\].
    pub guidance_p99_us: f64,
    /// Wall-clock time of the run \[s\].
    pub wall_s: f64,
}

/// `false` for None, the value otherwise.
fn false_or<S: serde::Serializer, T: Serialize>(v: &Option<T>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(x) => x.serialize(s),
        None => s.serialize_bool(false),
    }
}

/// Guidance ticks per outcome.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct OutcomeCounts {
    /// `collision_free` ticks.
    pub collision_free: u64,
    /// `max_time_to_collision` ticks.
    pub max_time_to_collision: u64,
    /// `no_feasible_sample` ticks.
    pub no_feasible_sample: u64,
}

/// Running maxima and counts over every control step.
#[derive(Clone, Debug, Default)]
pub struct Accumulator {
    /// max ‖v‖.
    pub max_speed: f64,
    /// Steps with ‖v‖ > v_max.
    pub speed_violations: u64,
    /// Steps with a rotor command outside F.
    pub thrust_violations: u64,
    /// min and max rotor command.
    pub rotor_range: Option<[f64; 2]>,
    /// max ‖r − r̄‖.
    pub max_position_error: f64,
    /// max ‖v − v̄‖.
    pub max_velocity_error: f64,
    /// max attitude error for t > 0.
    pub max_attitude_error: f64,
    /// max ‖s‖.
    pub max_sliding_norm: f64,
    /// Per-axis max |δω̄|.
    pub max_delta_w: [f64; 3],
    /// max of (r − ř)·u, u the start→goal direction.
    pub max_goal_advance: f64,
    /// Smallest clearance to any obstacle.
    pub min_clearance: Option<f64>,
    /// Collisions counted.
    pub collisions: u32,
    /// Deepest penetration of each finished collision.
    pub collision_depths: Vec<f64>,
    /// Ticks per outcome (collision_free, max_time_to_collision, no_feasible_sample).
    pub outcomes: [u64; 3],
    /// Ticks solved again with their escalation.
    pub escalated: u64,
}

/// `p`-quantile (0…1) of `samples` by the nearest-rank rule; 0 for an empty list.
#[must_use]
pub fn percentile(samples: &mut [f64], p: f64) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    samples.sort_by(f64::total_cmp);
    let rank = ((p * samples.len() as f64).ceil() as usize).clamp(1, samples.len());
    samples[rank - 1]
}

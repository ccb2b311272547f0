//! Hindsight classification of a collided run (`collision_class` in `summary.json` and
//! `runs.csv`): when the guidance flew into a contact, was there a target it could have flown
//! instead — one its own thrust test admits — that keeps clear of where the obstacles really
//! went? `avoidable` if so, `trapped` if not.
//!
//! **Definition.** The *anchor* is the guidance tick at t₀ where the uninterrupted stretch of
//! fallback ticks (ticks that certified nothing: the fallback of eq. (77) or the hold) going on
//! at the first contact began;
//! when the tick in force at the contact was not a fallback tick, the anchor is that tick (the
//! last one before the contact). From the anchor's reference-filter state y(t₀) (the input of
//! the guidance's prediction, eq. (53)):
//!
//! - the **reachable** targets are the velocity samples of a dense set — [`UNIFORM_SAMPLES`]
//!   uniform in the mode's sample ball (V ⊖ B(0, ε^v), or V in `original-cco`), [`LOCAL_SAMPLES`]
//!   uniform in the run's local ball around the target held before the anchor (radius
//!   `samples.local_radius`, 0.5 m/s when the run's is 0), the run's bridge toward v_pref, and
//!   v_pref — that have at least one heading (the run's heading set and heading bridge) passing
//!   the mode's own thrust test (72) on the run's grid; in modes without the thrust test, every
//!   sample. The set is drawn from the run's sample seed for the anchor's tick, so it holds the
//!   anchor tick's own samples (the first draws of the same streams). This is the guidance's own
//!   solver, run exhaustively with no obstacles ([`Guidance::solve`]);
//! - a reachable v is **clear** when its predicted reference path r̂(δ; v) (eq. (53), v held over
//!   δ ∈ (0, τ], τ the run's horizon) keeps, for every obstacle i,
//!   ‖r̂(δ; v) − r_i(t₀ + δ)‖ > ρ_b + ρ_i + ε^r (ε^r only in the modes that tighten), r_i the
//!   obstacle's **true** path (the scenario's motion model: no acceleration bound, no sensing
//!   noise or delay);
//! - the collision is `avoidable` when some reachable v is clear, `trapped` when none is.
//!
//! **Grid and tolerance.** r̂ is evaluated in closed form ([`GridTables`], [`Prediction`]) on
//! δ_k = k Δ_f, Δ_f = τ/⌈τ / [`FINE_STEP_S`]⌉ (5 ms for the horizons flown). Between two grid
//! points the relative position d(δ) = r̂(δ; v) − r_i(t₀ + δ) departs from the chord from d(δ_k)
//! to d(δ_{k+1}) by at most Δ_f²/8 · sup ‖d''‖, so an interval counts as clear only when the
//! chord's distance to the origin exceeds ρ_b + ρ_i + ε^r by that bound: clear on the grid is
//! clear on all of (0, τ]. sup ‖d''‖ is bounded by the prediction's bound on the free
//! acceleration, plus twice the grid maximum of the acceleration's gain times the sample ball's
//! radius, plus the obstacle's largest acceleration ([`MovingObstacle::max_acceleration`]); the
//! clearance this adds ([`Hindsight::tolerance_m`]) was 0.07–0.13 mm at Δ_f = 5 ms on the
//! collided runs of `paper-mc` and `fast` measured. The class leans to `trapped`: a target that grazes the
//! obstacle by less than that does not count as clear.
//!
//! Only collided runs pay for it (`ClosedLoop::finish`): one exhaustive thrust test of
//! ~18 500 samples and a path test of the reachable ones, stopping at the first clear one —
//! 6–105 ms per collided run on 2 cores (`paper-mc` with the paper's samples and τ = 5 s,
//! `fast` with the defaults; the debug log `hindsight classification` prints each one's).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::scenario::MovingObstacle;
use crate::control::ControlGains;
use crate::error::ParamError;
use crate::guidance::prediction::{GridTables, MAX_GRID_STEPS, Prediction};
use crate::guidance::samples::{SampleSet, SampleSpec};
use crate::guidance::{Guidance, GuidanceParams, Mode, Problem, Target};
use crate::math::filter::ReferenceState;
use crate::model::vehicle::Vehicle;

/// Uniform velocity samples of the reachable set (at least; more when the run drew more).
pub const UNIFORM_SAMPLES: usize = 16_384;
/// Samples around the held target (at least; more when the run drew more).
pub const LOCAL_SAMPLES: usize = 2_048;
/// Local radius used when the run's is 0 [m/s].
pub const FALLBACK_LOCAL_RADIUS_MPS: f64 = 0.5;
/// The path grid's step (at most; the grid divides the horizon) \[s\].
pub const FINE_STEP_S: f64 = 0.005;

/// `collision_class`: whether a collided run had a way out (module header).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionClass {
    /// A target reachable within the rotor band at the anchor tick clears the obstacles' true
    /// paths over the horizon.
    Avoidable,
    /// No reachable target clears them.
    Trapped,
}

impl CollisionClass {
    /// The JSON and CSV name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Avoidable => "avoidable",
            Self::Trapped => "trapped",
        }
    }
}

impl std::fmt::Display for CollisionClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The anchor tick and everything the guidance knew or assumed there.
#[derive(Clone, Debug)]
pub struct HindsightInput<'a> {
    /// The run's guidance mode.
    pub mode: Mode,
    /// The run's guidance parameters (τ, ε^r, ε^v, bounds).
    pub params: &'a GuidanceParams,
    /// The controller gains the guidance assumes.
    pub gains: &'a ControlGains,
    /// The vehicle (ρ_b, the thrust test's rotors).
    pub vehicle: &'a Vehicle,
    /// The run's sample sets (grid step, headings, bridge, local radius, seed).
    pub samples: &'a SampleSpec,
    /// The anchor's tick index (its samples' seed).
    pub tick: u64,
    /// The anchor's time t₀ \[s\].
    pub t0_s: f64,
    /// The reference-filter state at t₀ (the prediction's input).
    pub reference: &'a ReferenceState,
    /// The target held before the anchor tick (the local samples' centre, the bridge's start).
    pub hold: Target,
    /// The goal ř \[m\] (v_pref and the bridge).
    pub goal_r: Vector3<f64>,
    /// The desired heading ψ̌(t₀) \[rad\] (the heading bridge).
    pub desired_heading: f64,
    /// The obstacles, on their true paths.
    pub obstacles: &'a [MovingObstacle],
}

/// What the classification found.
#[derive(Clone, Debug, PartialEq)]
pub struct Hindsight {
    /// `avoidable` or `trapped`.
    pub class: CollisionClass,
    /// Velocity samples tested (v_pref included).
    pub samples: usize,
    /// Samples with a heading passing the thrust test (every sample without it).
    pub reachable: usize,
    /// The first reachable sample (in sample order) that is clear [m/s]; None when trapped.
    pub witness_velocity_r: Option<Vector3<f64>>,
    /// The path grid's step Δ_f \[s\].
    pub grid_step_s: f64,
    /// The clearance added between grid points, Δ_f²/8 · sup ‖d''‖ \[m\].
    pub tolerance_m: f64,
}

/// The sample sets of the reachable test: the run's, with at least [`UNIFORM_SAMPLES`] uniform
/// and [`LOCAL_SAMPLES`] local samples (the module header).
#[must_use]
pub fn reachable_samples(run: &SampleSpec) -> SampleSpec {
    SampleSpec {
        velocity: SampleSet::Count(run.velocity.len().max(UNIFORM_SAMPLES)),
        local: run.local.max(LOCAL_SAMPLES),
        local_radius: if run.local_radius > 0.0 {
            run.local_radius
        } else {
            FALLBACK_LOCAL_RADIUS_MPS
        },
        ..run.clone()
    }
}

/// The path grid's number of steps for horizon `horizon_s`: ⌈τ / [`FINE_STEP_S`]⌉, at most
/// [`MAX_GRID_STEPS`].
fn fine_steps(horizon_s: f64) -> usize {
    ((horizon_s / FINE_STEP_S - 1e-9).ceil() as usize).clamp(1, MAX_GRID_STEPS)
}

/// Distance from the origin to the segment from `a` to `b` \[m\].
fn segment_distance(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let e = b - a;
    let ee = e.norm_squared();
    let s = if ee > 0.0 {
        (-a.dot(&e) / ee).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + e * s).norm()
}

/// Classifies the collision of the run described by `input` (module header): the reachable
/// targets by the run's own thrust test (72), then each one's predicted path (53) against the
/// obstacles' true paths on the fine grid.
pub fn classify(input: &HindsightInput<'_>) -> Result<Hindsight, ParamError> {
    let mode = input.mode;
    let params = input.params;
    let samples = reachable_samples(input.samples);
    let mut guidance = Guidance::new(
        mode,
        params.clone(),
        input.gains,
        input.vehicle,
        samples.time_step,
    )?;
    let speed_limit = params.speed_limit(mode);
    let v_pref = guidance.preferred_velocity(input.reference, &input.goal_r);
    let (velocity_samples, heading_samples) = samples.tick_samples(
        input.tick,
        speed_limit,
        &input.hold,
        &v_pref,
        input.desired_heading,
    );
    let problem = Problem {
        reference: input.reference,
        goal_r: input.goal_r,
        desired_heading: input.desired_heading,
        obstacles: &[],
        velocity_samples: &velocity_samples,
        heading_samples: &heading_samples,
        previous_target: Some(input.hold),
        // The dense set is the whole question: nothing to escalate to.
        escalation: None,
    };
    let solution = guidance.solve(&problem, true);
    let eval = solution
        .evaluation
        .expect("an exhaustive solve returns its evaluation");
    let reachable: Vec<Vector3<f64>> = eval
        .velocity_samples
        .iter()
        .zip(&eval.first_feasible_heading)
        .filter(|(_, h)| h.is_some())
        .map(|(v, _)| *v)
        .collect();

    // The predicted path on the fine grid.
    let k_fine = fine_steps(params.horizon);
    let step = params.horizon / k_fine as f64;
    let grid = GridTables::new(params, input.gains, step)?;
    let mut pred = Prediction::default();
    pred.compute(&grid, input.reference);
    let eps_r = if mode.tightens() {
        params.epsilon_r
    } else {
        0.0
    };
    let rho_b = input.vehicle.radius();
    // sup ‖â(δ; v)‖ over the horizon for ‖v‖ ≤ the sample ball's radius (header).
    let gain_sup = pred.accel.iter().map(|a| a.gain.abs()).fold(0.0, f64::max);
    let accel_ref = pred.free_accel_sup + 2.0 * gain_sup * speed_limit;
    let slack = step * step / 8.0;
    struct Track {
        path: Vec<Vector3<f64>>,
        clearance_m: f64,
        tolerance_m: f64,
    }
    let tracks: Vec<Track> = input
        .obstacles
        .iter()
        .map(|o| {
            let tolerance_m = slack * (accel_ref + o.max_acceleration());
            Track {
                path: grid
                    .delta
                    .iter()
                    .map(|d| o.position(input.t0_s + d))
                    .collect(),
                clearance_m: rho_b + o.radius + eps_r + tolerance_m,
                tolerance_m,
            }
        })
        .collect();
    let tolerance_m = tracks.iter().map(|t| t.tolerance_m).fold(0.0, f64::max);
    let clear = |v: &Vector3<f64>| -> bool {
        let at = |k: usize| pred.position[k].free + v * pred.position[k].gain;
        let mut prev = at(0);
        for k in 1..grid.delta.len() {
            let next = at(k);
            for t in &tracks {
                if segment_distance(&(prev - t.path[k - 1]), &(next - t.path[k])) <= t.clearance_m {
                    return false;
                }
            }
            prev = next;
        }
        true
    };
    let witness = {
        use rayon::prelude::*;
        reachable.par_iter().find_first(|v| clear(v)).copied()
    };
    Ok(Hindsight {
        class: if witness.is_some() {
            CollisionClass::Avoidable
        } else {
            CollisionClass::Trapped
        },
        samples: eval.velocity_samples.len(),
        reachable: reachable.len(),
        witness_velocity_r: witness,
        grid_step_s: step,
        tolerance_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distance_is_the_closest_point_of_the_chord() {
        // The foot of the perpendicular inside the segment, else the nearer end (exact, 1e-12).
        let d = segment_distance(&Vector3::new(-1.0, 2.0, 0.0), &Vector3::new(3.0, 2.0, 0.0));
        assert!((d - 2.0).abs() < 1e-12);
        let d = segment_distance(&Vector3::new(1.0, 1.0, 0.0), &Vector3::new(3.0, 1.0, 0.0));
        assert!((d - 2f64.sqrt()).abs() < 1e-12);
        let p = Vector3::new(0.0, 0.0, 5.0);
        assert!((segment_distance(&p, &p) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn the_fine_grid_divides_the_horizon_in_steps_of_at_most_5_ms() {
        for tau in [2.5, 5.0, 3.3, 0.01] {
            let k = fine_steps(tau);
            let step = tau / k as f64;
            assert!(step <= FINE_STEP_S * (1.0 + 1e-12), "τ = {tau}: {step}");
            assert!((k as f64 * step - tau).abs() < 1e-12);
        }
        assert_eq!(fine_steps(2.5), 500);
    }
}

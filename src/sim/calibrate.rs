//! `ccoguide calibrate`: estimates the tracking bounds ε^r, ε^v of (49)–(50) and the half-widths
//! of ΔW̄ (Remark 3) by simulating the closed loop — filters, controller, plant — over many random
//! disturbance signals inside the bounds of Assumptions 3–4 and many target sequences (the text
//! after (50), Remark 3).
//!
//! The target sequences are those the robust guidance itself produces when it flies to random
//! goals with random heading profiles, with and without `paper-mc` obstacles, and 50 or 120
//! heading samples (so that heading changes occur). Each run measures, at every control step,
//! ‖r − r̄‖, ‖v − v̄‖ and δω̄ of (70) (see `closed_loop::delta_w`).
//!
//! δω̄ is largest right after a target change: its size is the tilt offset between the command
//! and its nominal part (mostly f̂_d/(m g)) times the jump of the reference snap, and the jumps
//! the guidance makes are limited by the thrust test — which ΔW̄ itself tightens. So the
//! estimate is a fixed point, found by iterating: the first iteration flies with ΔW̄ = 0 (the
//! least conservative test, the hardest manoeuvres), each next one with the average of the ΔW̄
//! flown and `margin` × the maxima measured. The recommendation is `margin` × the largest maxima
//! of the iterations after the first (every flight seen under a realistic ΔW̄; the first
//! iteration's manoeuvres are harder than any the recommended test lets through). A last
//! verification flies every run once more with the recommendation: `consistent` says whether
//! its maxima stay within it, no run failed, and every run kept the rotor commands in F. Failed
//! runs are reported per iteration and left out of the maxima. An iteration whose ΔW̄ empties the
//! tightened rotor band (no target passes the thrust test, so a robust run is refused) flies
//! what the robust guidance would do then, hold its start target, in `direct` mode.
//!
//! Run i uses the seed SplitMix64(seed, i + 1), so any run replays alone and the result does not
//! depend on the number of threads.
//!
//! The vehicle and the bounds of Assumptions 3–4 (f^max, τ^max, and K1) are a scenario's
//! (`calibrate --scenario`, default `track`: quad-x with the paper's bounds): the estimate is
//! for that vehicle under any disturbance inside those bounds. The scenario's goal, headings,
//! obstacles and disturbance are replaced by the random ones above.

use std::sync::Arc;

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tracing::info;

use super::closed_loop::{SimConfig, SimMode, empty_rotor_band, run};
use super::runner::run_parallel;
use super::scenario::{ScenarioKind, paper_mc_obstacles};
use super::scenario_file::ScenarioSpec;
use crate::error::{ParamError, SimError};
use crate::guidance::Target;
use crate::guidance::samples::{SampleSet, tick_seed};
use crate::model::disturbance::SumOfSines;

/// What to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrateConfig {
    /// Number of runs.
    pub runs: usize,
    /// Master seed.
    pub seed: u64,
    /// Simulated time per run \[s\].
    pub duration: f64,
    /// Factor applied to the measured maxima for the recommendation.
    pub margin: f64,
    /// Worker threads (0: all cores).
    pub threads: usize,
    /// Fixed-point iterations (≥ 1).
    pub iterations: usize,
    /// Whose vehicle and bounds (f^max, τ^max, K1) are calibrated.
    pub scenario: ScenarioSpec,
}

impl Default for CalibrateConfig {
    fn default() -> Self {
        Self {
            runs: 64,
            seed: 1,
            duration: 20.0,
            margin: 1.5,
            threads: 0,
            iterations: 4,
            scenario: ScenarioKind::Track.spec(),
        }
    }
}

/// Bounds measured or recommended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Bounds {
    /// ε^r \[m\].
    pub epsilon_r: f64,
    /// ε^v [m/s].
    pub epsilon_v: f64,
    /// ΔW̄ half-widths [rad/s²].
    pub delta_w: [f64; 3],
}

/// One run's maxima.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunMaxima {
    /// Run index.
    pub run: usize,
    /// Its seed.
    pub seed: u64,
    /// Whether it flew among obstacles.
    pub obstacles: bool,
    /// Heading samples.
    pub heading_samples: usize,
    /// The measured maxima (ΔW̄ as |δω̄| per axis).
    pub measured: Bounds,
    /// Whether the rotor commands stayed in F.
    pub thrust_constraint_ok: bool,
    /// The run's error, when it failed (recorded, the calibration goes on).
    pub error: Option<String>,
}

/// One fixed-point iteration.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Iteration {
    /// ΔW̄ the guidance flew with [rad/s²].
    pub delta_w_flown: [f64; 3],
    /// Maxima over the iteration's runs.
    pub measured: Bounds,
    /// Runs that failed.
    pub failed_runs: usize,
}

/// The result printed by `ccoguide calibrate`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Calibration {
    /// Runs simulated.
    pub runs: usize,
    /// Runs that failed.
    pub failed_runs: usize,
    /// Master seed.
    pub seed: u64,
    /// Simulated time per run \[s\].
    pub duration_s: f64,
    /// Margin factor of the recommendation.
    pub margin: f64,
    /// Maxima over the last iteration's runs.
    pub measured: Bounds,
    /// margin × the largest maxima of the iterations after the first.
    pub recommended: Bounds,
    /// The verification: every run flown once more with the recommended ΔW̄.
    pub verification: Iteration,
    /// Whether the verification's maxima stay within the recommendation, no run failed, and
    /// every run kept its rotor commands in F.
    pub consistent: bool,
    /// The fixed-point iterations.
    pub iterations: Vec<Iteration>,
    /// Per-run maxima of the last iteration.
    pub per_run: Vec<RunMaxima>,
}

fn one_run(cfg: &CalibrateConfig, delta_w: [f64; 3], i: usize) -> RunMaxima {
    let seed = tick_seed(cfg.seed, i as u64 + 1);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut c = match SimConfig::from_scenario(&cfg.scenario, seed, SimMode::Robust) {
        Ok(c) => c,
        Err(e) => return RunMaxima::failed(i, seed, e.to_string()),
    };
    c.scenario.obstacles.clear();
    c.record_every = 0;
    c.scenario.duration = cfg.duration;
    c.guidance.delta_w = delta_w;
    let goal = Vector3::from_fn(|_, _| rng.random_range(-25.0..25.0));
    c.scenario.goal_r = goal;
    let mut profile = vec![(0.0, 0.0)];
    let mut t = rng.random_range(0.5..4.0);
    while t < cfg.duration {
        profile.push((
            t,
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        ));
        t += rng.random_range(1.0..5.0);
    }
    c.scenario.heading_profile = profile;
    let obstacles = rng.random_bool(0.5);
    if obstacles && goal.norm() > 8.0 {
        c.scenario.obstacles = paper_mc_obstacles(seed, &c.scenario.start_r, &goal, cfg.duration);
    }
    let heading_samples = if rng.random_bool(0.5) { 50 } else { 120 };
    c.samples.heading = SampleSet::Count(heading_samples);
    c.samples.seed = seed;
    c.disturbance = Arc::new(SumOfSines::random(
        &mut rng,
        3,
        &Vector3::from(c.guidance.f_max),
        1.0,
        &Vector3::from(c.control.tau_max),
        5.0,
    ));
    if empty_rotor_band(&c).is_some() {
        // A ΔW̄ that empties the rotor band leaves the robust guidance nothing but its hold:
        // every tick `no_feasible_sample`, the start target (at rest, the start heading) held.
        // Robust runs with an empty band are refused (`empty_rotor_band`), so such a run flies
        // that hold directly, its rotors saturated as a robust run's: the controller's own
        // errors under the disturbance, as the robust loop measured them.
        c.mode = SimMode::Direct;
        c.direct_target = Some(Target {
            velocity_r: Vector3::zeros(),
            heading: c.scenario.start_psi,
        });
    }
    match run(&c) {
        Ok(out) if out.summary.failed.is_none() => {
            let s = out.summary;
            RunMaxima {
                run: i,
                seed,
                obstacles: !c.scenario.obstacles.is_empty(),
                heading_samples,
                measured: Bounds {
                    epsilon_r: s.max_position_error_m,
                    epsilon_v: s.max_velocity_error_mps,
                    delta_w: s.max_delta_w,
                },
                thrust_constraint_ok: s.thrust_constraint_ok,
                error: None,
            }
        }
        other => RunMaxima {
            obstacles: !c.scenario.obstacles.is_empty(),
            heading_samples,
            ..RunMaxima::failed(
                i,
                seed,
                match other {
                    Ok(out) => out
                        .summary
                        .failed
                        .map(|f| f.to_string())
                        .unwrap_or_default(),
                    Err(e) => e.to_string(),
                },
            )
        },
    }
}

impl RunMaxima {
    /// Run `run` (seed `seed`) that failed with `error`.
    fn failed(run: usize, seed: u64, error: String) -> Self {
        Self {
            run,
            seed,
            obstacles: false,
            heading_samples: 0,
            measured: Bounds {
                epsilon_r: 0.0,
                epsilon_v: 0.0,
                delta_w: [0.0; 3],
            },
            thrust_constraint_ok: false,
            error: Some(error),
        }
    }
}

/// Runs every run of one iteration in parallel, with ΔW̄ = `delta_w`.
fn iterate(cfg: &CalibrateConfig, delta_w: [f64; 3], threads: usize) -> Vec<RunMaxima> {
    run_parallel(
        cfg.runs,
        threads,
        |i| one_run(cfg, delta_w, i),
        |_, n| {
            if n.is_multiple_of(8) || n == cfg.runs {
                info!(done = n, of = cfg.runs, "calibration runs");
            }
        },
    )
}

fn maxima(per_run: &[RunMaxima]) -> Bounds {
    let mut m = Bounds {
        epsilon_r: 0.0,
        epsilon_v: 0.0,
        delta_w: [0.0; 3],
    };
    for r in per_run.iter().filter(|r| r.error.is_none()) {
        m.epsilon_r = m.epsilon_r.max(r.measured.epsilon_r);
        m.epsilon_v = m.epsilon_v.max(r.measured.epsilon_v);
        for k in 0..3 {
            m.delta_w[k] = m.delta_w[k].max(r.measured.delta_w[k]);
        }
    }
    m
}

/// Runs the calibration (in parallel over runs).
pub fn calibrate(cfg: &CalibrateConfig) -> Result<Calibration, SimError> {
    ParamError::check_range("runs", cfg.runs as f64, 1.0, 100_000.0)?;
    ParamError::check_positive_at_most("duration", cfg.duration, 3600.0)?;
    ParamError::check_range("margin", cfg.margin, 1.0, 100.0)?;
    ParamError::check_range("iterations", cfg.iterations as f64, 1.0, 100.0)?;
    let threads = cfg.threads;
    let m = cfg.margin;
    let mut delta_w = [0.0; 3];
    let mut iterations = Vec::with_capacity(cfg.iterations);
    let mut per_run = Vec::new();
    for it in 0..cfg.iterations {
        per_run = iterate(cfg, delta_w, threads);
        let measured = maxima(&per_run);
        info!(iteration = it, ?delta_w, measured = ?measured.delta_w, "calibration iteration");
        iterations.push(Iteration {
            delta_w_flown: delta_w,
            measured,
            failed_runs: per_run.iter().filter(|r| r.error.is_some()).count(),
        });
        delta_w = [0, 1, 2].map(|k| 0.5 * (delta_w[k] + m * measured.delta_w[k]));
    }
    let last = iterations.last().expect("at least one iteration");
    let measured = last.measured;
    let skip = usize::from(iterations.len() > 1);
    let mut envelope = Bounds {
        epsilon_r: 0.0,
        epsilon_v: 0.0,
        delta_w: [0.0; 3],
    };
    for it in &iterations[skip..] {
        envelope.epsilon_r = envelope.epsilon_r.max(it.measured.epsilon_r);
        envelope.epsilon_v = envelope.epsilon_v.max(it.measured.epsilon_v);
        for k in 0..3 {
            envelope.delta_w[k] = envelope.delta_w[k].max(it.measured.delta_w[k]);
        }
    }
    let recommended = Bounds {
        epsilon_r: m * envelope.epsilon_r,
        epsilon_v: m * envelope.epsilon_v,
        delta_w: envelope.delta_w.map(|x| m * x),
    };
    let check = iterate(cfg, recommended.delta_w, threads);
    let verification = Iteration {
        delta_w_flown: recommended.delta_w,
        measured: maxima(&check),
        failed_runs: check.iter().filter(|r| r.error.is_some()).count(),
    };
    info!(measured = ?verification.measured.delta_w, "calibration verification");
    let consistent = (0..3).all(|k| verification.measured.delta_w[k] <= recommended.delta_w[k])
        && verification.failed_runs == 0
        && check.iter().all(|r| r.thrust_constraint_ok);
    Ok(Calibration {
        runs: cfg.runs,
        failed_runs: last.failed_runs,
        seed: cfg.seed,
        duration_s: cfg.duration,
        margin: m,
        measured,
        recommended,
        verification,
        consistent,
        iterations,
        per_run,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_whose_rotor_band_is_empty_fly_the_hold_instead_of_failing() {
        // Given `gusty` (quad-x under 3× the paper's bounds: its tightened rotor band is empty,
        // so a robust run is refused), a calibration's runs fly the hold the robust guidance
        // would fly (at rest at the start) and none fails; under the disturbance the
        // controller's own errors are measured (nonzero).
        let spec = ScenarioKind::Gusty.spec();
        let c = SimConfig::from_scenario(&spec, 0, SimMode::Robust).unwrap();
        assert!(empty_rotor_band(&c).is_some());
        let cal = calibrate(&CalibrateConfig {
            runs: 2,
            duration: 1.0,
            iterations: 1,
            scenario: spec,
            ..CalibrateConfig::default()
        })
        .unwrap();
        assert_eq!((cal.failed_runs, cal.verification.failed_runs), (0, 0));
        assert!(cal.measured.epsilon_r > 0.0 && cal.measured.epsilon_v > 0.0);
    }
}

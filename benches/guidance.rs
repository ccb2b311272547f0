//! Guidance tick speed (one core): one paper-size tick — 801 velocity × 50 heading samples,
//! 5 obstacles, τ = 5 s on the default grid (Δ = 0.05 s, K = 100) — with the early-exit
//! Algorithm 1 (target: median ≤ 1 ms) and with every pair evaluated (what the GPU will do);
//! and a whole `paper-mc` robust run, whose per-tick median and p99 are printed; and the cost
//! order of a `default` and a `dense` tick's samples (`cost_order/*`), and the drawing of those
//! samples (`tick_samples/*`: every session tick draws its own, SPEC §4 *Sample sets*).
//!
//! The tick problems: seed 1's `paper-mc` obstacles at t = 1 s and 2.5 s (the obstacles are
//! crossing the path then), the reference cruising at 4 m/s along the start–goal line, the
//! obstacles' true acceleration amplitudes as their bounds, and the product's sample sets
//! (800 uniform + v_pref + the bridge from the held cruise target; 50 + 9 headings).
//!
//! Results log (`cargo bench --bench guidance`, medians): see the README's "Performance".

use std::hint::black_box;

use ccoguide::control::ControlGains;
use ccoguide::guidance::Target;
use ccoguide::guidance::cco::Obstacle;
use ccoguide::guidance::samples::SamplePreset;
use ccoguide::guidance::{Guidance, GuidanceParams, Mode, Problem};
use ccoguide::math::filter::ReferenceState;
use ccoguide::model::vehicle::Vehicle;
use ccoguide::sim::closed_loop::{SimConfig, SimMode, run};
use ccoguide::sim::scenario::{Scenario, ScenarioKind};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;

/// A paper-size problem at time `t` of seed 1's scenario, the reference cruising at 4 m/s
/// toward the goal from the straight-line position.
fn problem_at(t: f64) -> (ReferenceState, Vec<Obstacle>, Vector3<f64>) {
    let sc = Scenario::new(ScenarioKind::PaperMc, 1);
    let dir = (sc.goal_r - sc.start_r).normalize();
    let reference = ReferenceState::initial(2, sc.start_r + dir * 4.0 * t, dir * 4.0, 0.0, 0.0);
    let obstacles = sc
        .obstacles
        .iter()
        .map(|o| Obstacle {
            position_r: o.position(t),
            velocity_r: o.velocity(t),
            radius: o.radius,
            accel_bound: o.max_acceleration(),
        })
        .collect();
    (reference, obstacles, sc.goal_r)
}

fn tick(c: &mut Criterion) {
    let vehicle = Vehicle::quad_x();
    let params = GuidanceParams::paper();
    let mut group = c.benchmark_group("tick");
    for t in [1.0, 2.5] {
        let (reference, obstacles, goal) = problem_at(t);
        let g0 = Guidance::new(
            Mode::Robust,
            params.clone(),
            &ControlGains::default(),
            &vehicle,
            0.05,
        )
        .unwrap();
        // The paper's samples as a session builds them: 800 uniform + the bridge from the held
        // (cruise) target.
        let hold = Target {
            velocity_r: reference.position[1],
            heading: 0.0,
        };
        let v_pref = g0.preferred_velocity(&reference, &goal);
        let (vs, hs) = SamplePreset::Paper.spec().tick_samples(
            0,
            params.speed_limit(Mode::Robust),
            &hold,
            &v_pref,
            0.0,
        );
        let problem = Problem {
            reference: &reference,
            goal_r: goal,
            desired_heading: 0.0,
            obstacles: &obstacles,
            velocity_samples: &vs,
            heading_samples: &hs,
            previous_target: None,
            escalation: None,
        };
        let mut g = Guidance::new(
            Mode::Robust,
            params.clone(),
            &ControlGains::default(),
            &vehicle,
            0.05,
        )
        .unwrap();
        let s = g.solve(&problem, true);
        eprintln!(
            "t = {t} s: outcome {:?}, outside_cco {:?}, feasible_pairs {:?}",
            s.outcome, s.counts.outside_cco, s.counts.feasible_pairs
        );
        group.bench_function(format!("paper_size_early_exit/t{t}"), |b| {
            b.iter(|| black_box(g.solve(black_box(&problem), false).target))
        });
        group.bench_function(format!("paper_size_exhaustive/t{t}"), |b| {
            b.iter(|| black_box(g.solve(black_box(&problem), true).target))
        });
    }
    group.finish();
}

fn paper_mc_run(c: &mut Criterion) {
    // The paper's set-up (its samples, τ = 5 s), as the README's figures were measured.
    let mut config = SimConfig::new(ScenarioKind::PaperMc, 1, SimMode::Robust);
    config.record_every = 0;
    config.guidance = GuidanceParams::paper();
    config.samples = ccoguide::guidance::samples::SamplePreset::Paper.spec();
    let s = run(&config).unwrap().summary;
    eprintln!(
        "paper-mc seed 1 robust: {} ticks, per-tick p50 {:.0} µs, p99 {:.0} µs",
        s.guidance_ticks, s.guidance_p50_us, s.guidance_p99_us
    );
    let mut group = c.benchmark_group("closed_loop");
    group.sample_size(10);
    group.bench_function("paper_mc_robust_20s", |b| {
        b.iter(|| black_box(run(black_box(&config)).unwrap().summary.collisions))
    });
    group.finish();
}

/// The cost order (SPEC §2) of about a `default` and a `dense` tick's number of velocity
/// samples (1 001 and 9 217, uniform in a 6 m/s ball; a tick's 1 010 and 9 225 add a local
/// cluster and the bridge), by `guidance::samples::CostOrder` (buffers kept, as the scans and
/// the upload keep them), next to a comparison sort of the same (cost bits, index) keys.
fn cost_order(c: &mut Criterion) {
    use ccoguide::guidance::samples::{CostOrder, velocity_ball};
    let mut group = c.benchmark_group("cost_order");
    let v_pref = Vector3::new(3.0, 1.0, 0.5);
    for n in [1_001, 9_217] {
        let samples = velocity_ball(n, 6.0, 7);
        let mut order = CostOrder::default();
        group.bench_function(format!("bucket/{n}"), |b| {
            b.iter(|| black_box(order.sort(black_box(&samples), &v_pref)[0]))
        });
        let mut keys: Vec<(u64, u32)> = Vec::with_capacity(n);
        group.bench_function(format!("comparison/{n}"), |b| {
            b.iter(|| {
                keys.clear();
                keys.extend(
                    samples
                        .iter()
                        .enumerate()
                        .map(|(i, v)| ((v_pref - v).norm().to_bits(), i as u32)),
                );
                keys.sort_unstable();
                black_box(keys[0])
            })
        });
    }
    group.finish();
}

/// The samples of one tick of the `default` and `dense` presets (`SampleSpec::tick_samples`: the
/// uniform set drawn from the tick's seed, the local cluster around the held target, the
/// bridge toward v_pref), as a session draws them every tick; the sample ball of radius
/// 4.9 m/s. A different tick each iteration, so each draws from a fresh seed.
fn tick_samples(c: &mut Criterion) {
    let mut group = c.benchmark_group("tick_samples");
    let hold = Target {
        velocity_r: Vector3::new(2.0, 1.0, 0.3),
        heading: 0.2,
    };
    let v_pref = Vector3::new(3.0, 1.0, 0.5);
    for preset in [SamplePreset::Default, SamplePreset::Dense] {
        let spec = preset.spec();
        let mut tick = 0_u64;
        group.bench_function(preset.name(), |b| {
            b.iter(|| {
                tick += 1;
                let (v, h) = spec.tick_samples(tick, 4.9, &hold, &v_pref, 0.3);
                black_box((v.len(), h.len()))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, tick, paper_mc_run, cost_order, tick_samples);
criterion_main!(benches);

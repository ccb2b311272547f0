//! Sampler speed across sizes: one tick end to end (prediction, tables, evaluation, selection;
//! for the GPU also the upload, the dispatch and the readback), for the CPU on one core with the
//! early-exit Algorithm 1 (`cpu_early_exit`), the CPU evaluating every pair on all cores
//! (`cpu_exhaustive`, rayon), and the GPU evaluating every pair (`gpu`, the adapter `auto`
//! picks; lavapipe on CI machines), at 801×50 (paper), 4 096×64, 16 384×64 and 65 536×64
//! (velocity × heading samples), with 5 and 16 obstacles. The problems are seeded: a reference cruising at 2 m/s with small acceleration,
//! obstacles within 12 m, acceleration bounds up to 2 m/s², robust mode.
//!
//! Also: a batch of 8 paper-size problems (801×50, 5 obstacles; e.g. 8 vehicles or 8 Monte
//! Carlo runs) in one GPU submission against the CPU batch on all cores, and the selection
//! alone over 65 536 per-sample results (what a GPU reduction could save).
//!
//! Work counted in `shaders/thrust.wgsl` and `shaders/cco.wgsl` (quad-x, 4 rotors): per
//! pair-step the heading-dependent part is 88 flops and 8 compares (body rates 18, J ω and J ω̇
//! 30, (J ω) × ω and the difference 12, 4 rotors 28); the heading-independent part, once per
//! velocity sample and step, is 110 flops (10 divisions, a square root) and 3 transcendentals
//! (asin, sin, cos); CCO: 19 flops and one square root per sample-obstacle-interval (each grid
//! point's margin is carried to the next interval).
//!
//! Results: see the README's "Performance" (`cargo bench --bench sampler`).

use std::hint::black_box;

use ccoguide::compute::GpuSampler;
use ccoguide::control::ControlGains;
use ccoguide::guidance::cco::Obstacle;
use ccoguide::guidance::samples::{headings, velocity_ball};
use ccoguide::guidance::solver::select;
use ccoguide::guidance::{
    EvalJob, Guidance, GuidanceParams, Mode, Problem, solve_batch, solve_gpu_batch,
};
use ccoguide::math::filter::ReferenceState;
use ccoguide::model::vehicle::Vehicle;
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Case {
    reference: ReferenceState,
    obstacles: Vec<Obstacle>,
    velocities: Vec<Vector3<f64>>,
    headings: Vec<f64>,
}

fn case(nv: usize, nh: usize, n_obs: usize) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut v3 = |a: f64| Vector3::from_fn(|_, _| rng.random_range(-a..a));
    let mut reference =
        ReferenceState::initial(2, Vector3::zeros(), Vector3::new(1.5, 1.0, 0.5), 0.0, 0.0);
    reference.position[2] = v3(0.3);
    reference.position[3] = v3(0.5);
    let obstacles = (0..n_obs)
        .map(|i| Obstacle {
            position_r: v3(12.0),
            velocity_r: v3(3.0),
            radius: 0.7,
            accel_bound: 2.0 * (i as f64 + 1.0) / n_obs as f64,
        })
        .collect();
    Case {
        reference,
        obstacles,
        velocities: velocity_ball(nv - 1, 4.9, 7),
        headings: headings(nh),
    }
}

fn problem(c: &Case) -> Problem<'_> {
    Problem {
        reference: &c.reference,
        goal_r: Vector3::new(20.0, 20.0, 10.0),
        desired_heading: 0.3,
        obstacles: &c.obstacles,
        velocity_samples: &c.velocities,
        heading_samples: &c.headings,
        previous_target: None,
    }
}

/// One batch job per (guidance, case).
fn jobs<'a>(guidance: &'a mut [Guidance], cases: &'a [Case]) -> Vec<EvalJob<'a>> {
    guidance
        .iter_mut()
        .zip(cases)
        .map(|(g, c)| EvalJob {
            guidance: g,
            problem: problem(c),
            exhaustive: true,
        })
        .collect()
}

fn sampler(c: &mut Criterion) {
    let vehicle = Vehicle::quad_x();
    let mut gpu = match GpuSampler::new() {
        Ok(g) => {
            eprintln!("GPU adapter: {:?}", g.adapter());
            Some(g)
        }
        Err(e) => {
            eprintln!("no GPU bench: {e}");
            None
        }
    };
    let mut group = c.benchmark_group("sampler");
    group.sample_size(10);
    for &(nv, nh) in &[(801, 50), (4_096, 64), (16_384, 64), (65_536, 64)] {
        for &n_obs in &[5, 16] {
            let cs = case(nv, nh, n_obs);
            let p = problem(&cs);
            let id = format!("{nv}x{nh}/{n_obs}obs");
            let mut g = Guidance::new(
                Mode::Robust,
                GuidanceParams::paper(),
                &ControlGains::default(),
                &vehicle,
                0.05,
            )
            .unwrap();
            let s = g.solve(&p, true);
            eprintln!(
                "{id}: outcome {:?}, outside_cco {:?}, feasible_pairs {:?}",
                s.outcome, s.counts.outside_cco, s.counts.feasible_pairs
            );
            group.bench_function(BenchmarkId::new("cpu_early_exit", &id), |b| {
                b.iter(|| black_box(g.solve(black_box(&p), false).target))
            });
            group.bench_function(BenchmarkId::new("cpu_exhaustive", &id), |b| {
                b.iter(|| black_box(g.solve(black_box(&p), true).target))
            });
            if let Some(gpu) = gpu.as_mut() {
                group.bench_function(BenchmarkId::new("gpu", &id), |b| {
                    b.iter(|| black_box(g.solve_gpu(black_box(&p), gpu).unwrap().target))
                });
            }
        }
    }
    // Eight paper-size ticks in one call.
    let cases: Vec<Case> = (0..8).map(|_| case(801, 50, 5)).collect();
    let mut guidance: Vec<Guidance> = (0..8)
        .map(|_| {
            Guidance::new(
                Mode::Robust,
                GuidanceParams::paper(),
                &ControlGains::default(),
                &vehicle,
                0.05,
            )
            .unwrap()
        })
        .collect();
    group.bench_function("batch_8x801x50/5obs/cpu_all_cores", |b| {
        b.iter(|| black_box(solve_batch(&mut jobs(&mut guidance, &cases)).len()))
    });
    if let Some(gpu) = gpu.as_mut() {
        group.bench_function("batch_8x801x50/5obs/gpu_one_submission", |b| {
            b.iter(|| {
                let mut jobs = jobs(&mut guidance, &cases);
                black_box(solve_gpu_batch(&mut jobs, gpu).unwrap().len())
            })
        });
        group.bench_function("batch_8x801x50/5obs/gpu_one_by_one", |b| {
            b.iter(|| {
                for (g, c) in guidance.iter_mut().zip(&cases) {
                    black_box(g.solve_gpu(&problem(c), gpu).unwrap().target);
                }
            })
        });
    }
    // The selection over 65 536 per-sample results (a third of them outside the CCO).
    let n = 65_536;
    let cost: Vec<f64> = (0..n).map(|i| ((i * 7919) % n) as f64).collect();
    let t_col: Vec<Option<f64>> = (0..n)
        .map(|i| (i % 3 != 0).then_some((i % 101) as f64 * 0.05))
        .collect();
    let first: Vec<Option<usize>> = (0..n).map(|i| (i % 5 != 0).then_some(i % 64)).collect();
    group.bench_function("select/65536", |b| {
        b.iter(|| black_box(select(black_box(&cost), &t_col, &first)))
    });
    group.finish();
}

criterion_group!(benches, sampler);
criterion_main!(benches);

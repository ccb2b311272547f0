//! Sampler speed and work across sizes: one tick end to end (prediction, tables, evaluation,
//! selection; for the GPU also the upload, the dispatches and the readback), for
//!
//! - `cpu_early_exit`: the CPU's Algorithm 1 (sequential below 200 000 pairs, on every core
//!   from there: `Guidance::scan_parallel`);
//! - `cpu_exhaustive`: the CPU evaluating every pair (on every core from 50 000 pairs);
//! - `gpu`: the GPU's early exit (`shaders/early.wgsl`: cost-ordered phase 1, phase 2 by an
//!   indirect dispatch, selection on the device), on the adapter `gpu` opens (lavapipe on CI
//!   machines);
//! - `gpu_exhaustive`: the GPU evaluating every pair (the diagnostics path; before issue 12 the
//!   only GPU path),
//!
//! at 801×50 (paper), 4 096×64, 16 384×64 and 65 536×64 (velocity × heading samples), with 5
//! and 16 obstacles, on the seeded `guidance::backend::SyntheticTick` problems (a reference
//! cruising at 2 m/s with small acceleration, obstacles within 12 m, acceleration bounds up to
//! 2 m/s², robust mode, the paper's parameters).
//!
//! Also: the floor of a call (`floor_1x1/0obs`: one velocity sample, one heading, no obstacle),
//! the fixed cost every GPU tick pays on this adapter (with where it goes) against the CPU's;
//! a batch of 8 paper-size problems (801×50, 5 obstacles; e.g. 8 vehicles or 8 Monte
//! Carlo runs) in one GPU submission against one by one and against the CPU batch on all cores,
//! and the selection alone over 65 536 per-sample results (the exhaustive path's host step).
//!
//! Before the timings the bench prints, per size, the outcome and the **work** of each path
//! (`counts.pairs_evaluated`, `counts.pair_steps`: `guidance::solver::Work`), and, for the
//! paper-size tick on the GPU, where its time goes (the kernels from timestamp queries, when
//! the adapter has them; the host stages of `compute::Timing`).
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
use std::time::Instant;

use ccoguide::compute::GpuSampler;
use ccoguide::control::ControlGains;
use ccoguide::guidance::backend::SyntheticTick;
use ccoguide::guidance::solver::select;
use ccoguide::guidance::{
    EvalJob, Guidance, GuidanceParams, Mode, Solution, solve_batch, solve_gpu_batch,
};
use ccoguide::model::vehicle::Vehicle;
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

/// One batch job per (guidance, tick), early exit.
fn jobs<'a>(guidance: &'a mut [Guidance], ticks: &'a [SyntheticTick]) -> Vec<EvalJob<'a>> {
    guidance
        .iter_mut()
        .zip(ticks)
        .map(|(g, t)| EvalJob {
            guidance: g,
            problem: t.problem(),
            exhaustive: false,
        })
        .collect()
}

/// Robust guidance with the paper's parameters on the 0.05 s grid, every tick's guidance here.
fn robust_paper(vehicle: &Vehicle) -> Guidance {
    Guidance::new(
        Mode::Robust,
        GuidanceParams::paper(),
        &ControlGains::default(),
        vehicle,
        0.05,
    )
    .unwrap()
}

fn work(s: &Solution) -> String {
    format!(
        "{} pairs, {} pair-steps",
        s.work.pairs_evaluated, s.work.pair_steps
    )
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Where the GPU's tick `what` spends its time (medians of 200 ticks).
fn overhead(what: &str, g: &mut Guidance, tick: &SyntheticTick, gpu: &mut GpuSampler) {
    gpu.set_timing(true);
    let p = tick.problem();
    // Per tick: total, kernels, then `Timing::split` (upload, submit, wait beyond the kernels,
    // readback, tables and selection) [µs].
    let mut rows: Vec<[f64; 7]> = Vec::new();
    for i in 0..220 {
        let t0 = Instant::now();
        let s = g.solve_gpu(&p, gpu, false).unwrap();
        let total = t0.elapsed().as_secs_f64() * 1e6;
        black_box(s.target);
        let t = gpu.timing();
        if let (Some(k), Some(split), true) = (t.kernels_us, t.split(total), i >= 20) {
            rows.push([total, k, split[0], split[1], split[2], split[3], split[4]]);
        }
    }
    gpu.set_timing(false);
    if rows.is_empty() {
        eprintln!("{what} GPU tick: no timestamp queries on this adapter, no breakdown");
        return;
    }
    let med = |f: &dyn Fn(&[f64; 7]) -> f64| median(&mut rows.iter().map(f).collect::<Vec<_>>());
    eprintln!(
        "{what} GPU tick (medians of 200): total {:.0} us, kernels {:.0} us (timestamps), outside the kernels {:.0} us = tables and selection {:.0} us + upload {:.0} + submit {:.0} + wait beyond the kernels {:.0} + readback {:.0}; the GPU path's own host work {:.0} us",
        med(&|r| r[0]),
        med(&|r| r[1]),
        med(&|r| r[0] - r[1]),
        med(&|r| r[6]),
        med(&|r| r[2]),
        med(&|r| r[3]),
        med(&|r| r[4]),
        med(&|r| r[5]),
        med(&|r| r[2] + r[3] + r[4] + r[5]),
    );
}

fn sampler(c: &mut Criterion) {
    let vehicle = Vehicle::quad_x();
    let mut gpu = match GpuSampler::new() {
        Ok(g) => {
            eprintln!("GPU adapter: {:?}, shape {:?}", g.adapter(), g.shape());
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
            let tick = SyntheticTick::new(nv, nh, n_obs);
            let p = tick.problem();
            let id = format!("{nv}x{nh}/{n_obs}obs");
            let mut g = robust_paper(&vehicle);
            let all = g.solve(&p, true);
            let early = g.solve(&p, false);
            eprintln!(
                "{id}: outcome {:?}, outside_cco {:?}, feasible_pairs {:?}; work: CPU early exit {}, CPU exhaustive {}",
                all.outcome,
                all.counts.outside_cco,
                all.counts.feasible_pairs,
                work(&early),
                work(&all)
            );
            if let Some(gpu) = gpu.as_mut() {
                let ge = g.solve_gpu(&p, gpu, false).unwrap();
                let ga = g.solve_gpu(&p, gpu, true).unwrap();
                eprintln!(
                    "{id}: work: GPU early exit {} ({:?}, same choice as the CPU: {}), GPU exhaustive {}",
                    work(&ge),
                    ge.outcome,
                    ge.chosen == early.chosen,
                    work(&ga)
                );
            }
            group.bench_function(BenchmarkId::new("cpu_early_exit", &id), |b| {
                b.iter(|| black_box(g.solve(black_box(&p), false).target))
            });
            group.bench_function(BenchmarkId::new("cpu_exhaustive", &id), |b| {
                b.iter(|| black_box(g.solve(black_box(&p), true).target))
            });
            if let Some(gpu) = gpu.as_mut() {
                group.bench_function(BenchmarkId::new("gpu", &id), |b| {
                    b.iter(|| black_box(g.solve_gpu(black_box(&p), gpu, false).unwrap().target))
                });
                group.bench_function(BenchmarkId::new("gpu_exhaustive", &id), |b| {
                    b.iter(|| black_box(g.solve_gpu(black_box(&p), gpu, true).unwrap().target))
                });
            }
            if let (Some(gpu), (801, 5)) = (gpu.as_mut(), (nv, n_obs)) {
                overhead("paper-size (801x50/5obs)", &mut g, &tick, gpu);
            }
        }
    }
    // The fixed cost of a call: one velocity sample (v_pref), one heading, no obstacle.
    {
        let tick = SyntheticTick::new(1, 1, 0);
        let p = tick.problem();
        let mut g = robust_paper(&vehicle);
        group.bench_function("floor_1x1/0obs/cpu_early_exit", |b| {
            b.iter(|| black_box(g.solve(black_box(&p), false).target))
        });
        if let Some(gpu) = gpu.as_mut() {
            group.bench_function("floor_1x1/0obs/gpu", |b| {
                b.iter(|| black_box(g.solve_gpu(black_box(&p), gpu, false).unwrap().target))
            });
            overhead("floor (1x1/0obs)", &mut g, &tick, gpu);
        }
    }
    // Eight paper-size ticks in one call.
    let ticks: Vec<SyntheticTick> = (0..8).map(|_| SyntheticTick::new(801, 50, 5)).collect();
    let mut guidance: Vec<Guidance> = (0..8).map(|_| robust_paper(&vehicle)).collect();
    group.bench_function("batch_8x801x50/5obs/cpu_all_cores", |b| {
        b.iter(|| black_box(solve_batch(&mut jobs(&mut guidance, &ticks)).len()))
    });
    if let Some(gpu) = gpu.as_mut() {
        group.bench_function("batch_8x801x50/5obs/gpu_one_submission", |b| {
            b.iter(|| {
                let mut jobs = jobs(&mut guidance, &ticks);
                black_box(solve_gpu_batch(&mut jobs, gpu).unwrap().len())
            })
        });
        group.bench_function("batch_8x801x50/5obs/gpu_one_by_one", |b| {
            b.iter(|| {
                for (g, t) in guidance.iter_mut().zip(&ticks) {
                    black_box(g.solve_gpu(&t.problem(), gpu, false).unwrap().target);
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

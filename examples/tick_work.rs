//! The GPU's work and time on closed-loop ticks (issue 12): `paper-mc` seeds 0–4 flown robust on
//! the CPU with every tick recorded, then each tick solved again by the CPU's early exit and
//! the GPU's (`shaders/early.wgsl`), on the same guidance tables. Per sample preset it prints
//! one JSON line: the pair-steps and pairs of both (`guidance::solver::Work`, summed over the
//! ticks) and their ratio, the per-tick time p50 and p99 of both (warm: the GPU sampler is
//! opened once, each tick's problem is uploaded and solved as a session tick would be), and the
//! ticks on which the two chose different pairs; with `--kernel-time`, also the p50 of the
//! GPU's kernel time (timestamp queries, where the adapter has them) and the ticks per outcome,
//! which say how much of a GPU tick is the kernels and how many ticks end in phase 1.
//!
//! ```sh
//! cargo run --release --example tick_work -- [--seeds 5] [--presets default,dense] [--mode robust] [--kernel-time] [--cco-first after-fallback]
//! ```

use std::time::Instant;

use ccoguide::compute::GpuSampler;
use ccoguide::guidance::samples::SamplePreset;
use ccoguide::guidance::{CcoFirst, Guidance, Mode};
use ccoguide::sim::closed_loop::{SimConfig, run, run_samples};
use ccoguide::sim::scenario::ScenarioKind;
use clap::Parser;
use serde_json::json;

#[derive(Parser)]
struct Args {
    /// Scenario seeds 0 … N − 1.
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Sample presets, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "default,dense"
    )]
    presets: Vec<SamplePreset>,
    /// Guidance mode flown.
    #[arg(long, value_enum, default_value = "robust")]
    mode: Mode,
    /// Also measure the GPU's kernel time per tick (timestamp queries) and count the outcomes.
    #[arg(long)]
    kernel_time: bool,
    /// When the GPU's ticks run the CCO test first, in a spatial order.
    #[arg(long, value_enum, default_value = "after-fallback")]
    cco_first: CcoFirst,
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let args = Args::parse();
    let mut gpu = GpuSampler::new().expect("a GPU adapter (lavapipe: mesa-vulkan-drivers)");
    eprintln!("adapter: {}", gpu.adapter().name);
    gpu.set_timing(args.kernel_time);
    for preset in args.presets {
        let (mut cpu_work, mut gpu_work) = (Default::default(), Default::default());
        let (mut cpu_us, mut gpu_us) = (Vec::new(), Vec::new());
        let mut differ = 0;
        let mut kernel_us = Vec::new();
        // Per GPU tick: `Timing::split` (µs).
        let mut host_us: Vec<[f64; 5]> = Vec::new();
        let mut outcomes = std::collections::BTreeMap::<&str, usize>::new();
        for seed in 0..args.seeds {
            let mut c = SimConfig::new(ScenarioKind::PaperMc, seed, args.mode.into());
            c.samples = run_samples(preset, seed, None);
            c.record_every = 0;
            c.record_ticks = true;
            let out = run(&c).expect("the run flies");
            let mut g = Guidance::new(
                args.mode,
                c.guidance.clone(),
                &c.control.gains,
                &c.vehicle,
                c.samples.time_step,
            )
            .expect("valid parameters");
            g.set_gpu_cco_first(args.cco_first);
            for rec in &out.ticks {
                let p = rec.problem();
                let t0 = Instant::now();
                let a = g.solve(&p, false);
                cpu_us.push(t0.elapsed().as_secs_f64() * 1e6);
                let t0 = Instant::now();
                let b = g.solve_gpu(&p, &mut gpu, false).expect("the GPU answers");
                gpu_us.push(t0.elapsed().as_secs_f64() * 1e6);
                let tm = gpu.timing();
                if let (Some(k), Some(split)) = (tm.kernels_us, tm.split(gpu_us[gpu_us.len() - 1]))
                    && args.kernel_time
                {
                    kernel_us.push(k);
                    host_us.push(split);
                }
                *outcomes.entry(b.outcome.name()).or_default() += 1;
                cpu_work += a.work;
                gpu_work += b.work;
                differ += usize::from(a.chosen != b.chosen);
            }
        }
        let (cw, gw): (
            ccoguide::guidance::solver::Work,
            ccoguide::guidance::solver::Work,
        ) = (cpu_work, gpu_work);
        let ticks = cpu_us.len();
        let (cp50, gp50) = (percentile(&mut cpu_us, 0.5), percentile(&mut gpu_us, 0.5));
        let kernels_p50 = (!kernel_us.is_empty()).then(|| percentile(&mut kernel_us, 0.5));
        println!(
            "{}",
            json!({
                "gpu_kernels_p50_us": kernels_p50,
                "gpu_host_p50_us": (!host_us.is_empty()).then(|| {
                    let col = |c: usize| percentile(&mut host_us.iter().map(|r| r[c]).collect::<Vec<_>>(), 0.5);
                    json!({"upload": col(0), "submit": col(1), "wait_beyond_kernels": col(2),
                           "readback": col(3), "tables_and_selection": col(4)})
                }),
                "gpu_outcomes": outcomes,
                "preset": preset.name(),
                "mode": args.mode.name(),
                "seeds": args.seeds,
                "cco_first": format!("{:?}", args.cco_first),
                "ticks": ticks,
                "cpu": {"pair_steps": cw.pair_steps, "pairs": cw.pairs_evaluated,
                        "tick_p50_us": cp50, "tick_p99_us": percentile(&mut cpu_us, 0.99)},
                "gpu": {"pair_steps": gw.pair_steps, "pairs": gw.pairs_evaluated,
                        "tick_p50_us": gp50, "tick_p99_us": percentile(&mut gpu_us, 0.99)},
                "pair_steps_gpu_over_cpu": gw.pair_steps as f64 / cw.pair_steps.max(1) as f64,
                "tick_p50_gpu_over_cpu": gp50 / cp50,
                "ticks_choosing_differently": differ,
            })
        );
    }
}

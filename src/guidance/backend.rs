//! The guidance's GPU path and the backend choice.
//!
//! The GPU path packs a prepared tick's f64 tables into the f32 rows of [`crate::compute`]
//! ([`GpuInput`]), evaluates every pair there, and selects from the per-sample results as the
//! exhaustive CPU evaluation does ([`Guidance::solve_gpu`], [`solve_gpu_batch`]).
//!
//! Backend choice for the sampler: `auto` (a hardware GPU when one exists, else the CPU: a CPU
//! driver such as lavapipe runs on the CPU path's cores and loses to its early exit), `cpu`, or
//! `gpu` (any adapter, lavapipe included). A failed GPU dispatch (device lost, validation) falls back to the CPU for that tick
//! with a warning, and the GPU is tried again after [`RETRY_AFTER`] ticks; a problem outside the
//! kernels (more rotors than they take, tables past the adapter's limits) is answered on the
//! CPU with a warning the first time. The caller always gets an answer.

use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use tracing::warn;

use super::prediction::Affine;
use super::samples::heading_order;
pub use super::solver::EvalJob;
use super::solver::{Evaluation, Guidance, Problem, Solution, solve_batch};
use crate::compute::layout::{MAX_ROTORS, NONE, ObstacleRow, PredRow, RotorRow};
use crate::compute::{GpuError, GpuInput, GpuOutput, GpuSampler};

/// Ticks on the CPU after a GPU failure before the GPU is tried again.
pub const RETRY_AFTER: u32 = 50;

/// Which evaluator a caller asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// A hardware GPU when one exists (or the adapter `CCOGUIDE_ADAPTER` names), else the CPU.
    #[default]
    Auto,
    /// The CPU path.
    Cpu,
    /// The GPU path on any adapter, a CPU driver included (an error when none exists).
    Gpu,
}

/// Which evaluator answered a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The CPU path.
    Cpu,
    /// The GPU path.
    Gpu,
}

impl Backend {
    /// The JSON name: `cpu` or `gpu`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Gpu => "gpu",
        }
    }
}

/// The backend that answered a tick.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Used {
    /// The CPU or the GPU.
    pub backend: Backend,
    /// The GPU adapter's name, when the GPU answered.
    pub adapter: Option<String>,
}

/// The sampler's evaluator: the GPU (kept open across ticks) and the CPU fallback.
#[derive(Debug)]
pub struct Evaluator {
    gpu: Option<GpuSampler>,
    /// Ticks left on the CPU before the GPU is tried again.
    cooldown: u32,
    /// Whether the GPU failed and must be reopened before it is tried again (a lost device).
    reopen: bool,
    /// Whether a problem outside the GPU path was reported already.
    warned_unsupported: bool,
    /// Backend calls answered on the CPU although a GPU is open.
    fallbacks: u64,
    /// Test hook: every GPU dispatch fails.
    fail_gpu: bool,
}

impl Evaluator {
    /// The evaluator for `kind`: `gpu` fails without an adapter, `auto` falls back to the CPU
    /// (logging why).
    pub fn new(kind: BackendKind) -> Result<Self, GpuError> {
        let gpu = match kind {
            BackendKind::Cpu => None,
            BackendKind::Gpu => Some(GpuSampler::new()?),
            BackendKind::Auto => match crate::compute::auto_adapter() {
                None => {
                    tracing::info!(
                        "auto backend: using the CPU (no hardware GPU adapter; `gpu` opens a CPU driver such as lavapipe)"
                    );
                    None
                }
                Some(_) => match GpuSampler::new() {
                    Ok(g) => Some(g),
                    Err(e) => {
                        tracing::info!("auto backend: using the CPU ({e})");
                        None
                    }
                },
            },
        };
        Ok(Self { gpu, ..Self::cpu() })
    }

    /// A CPU-only evaluator.
    #[must_use]
    pub fn cpu() -> Self {
        Self {
            gpu: None,
            cooldown: 0,
            reopen: false,
            warned_unsupported: false,
            fallbacks: 0,
            fail_gpu: false,
        }
    }

    /// Test hook: from now on every GPU dispatch fails as a lost device would (the calls are
    /// answered on the CPU, counted in [`Self::gpu_fallbacks`]).
    pub fn inject_gpu_failures(&mut self) {
        self.fail_gpu = true;
    }

    /// The backend this evaluator tries first: the GPU when one is open.
    #[must_use]
    pub fn backend(&self) -> Backend {
        if self.gpu.is_some() {
            Backend::Gpu
        } else {
            Backend::Cpu
        }
    }

    /// The GPU adapter, when a GPU is in use.
    #[must_use]
    pub fn adapter(&self) -> Option<&str> {
        self.gpu.as_ref().map(|g| g.adapter().name.as_str())
    }

    /// Backend calls answered on the CPU although a GPU is open (a failed dispatch, the cool
    /// down after it, a problem outside the kernels).
    #[must_use]
    pub fn gpu_fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// Solves one tick: on the GPU (every pair) when one is in use and not cooling down after a
    /// failure, else on the CPU (early exit, or every pair with `exhaustive`).
    pub fn solve(&mut self, g: &mut Guidance, p: &Problem, exhaustive: bool) -> (Solution, Used) {
        let mut jobs = [EvalJob {
            guidance: g,
            problem: *p,
            exhaustive,
        }];
        let (mut s, used) = self.solve_batch(&mut jobs);
        (s.remove(0), used)
    }

    /// Solves a batch of independent ticks (several vehicles, several Monte Carlo runs, the
    /// service's coalesced requests): on the GPU in one submission ([`solve_gpu_batch`]) when
    /// one is in use and not cooling down, else on the CPU ([`solve_batch`]); the solutions come
    /// in `jobs` order.
    pub fn solve_batch(&mut self, jobs: &mut [EvalJob<'_>]) -> (Vec<Solution>, Used) {
        if self.gpu.is_some() && self.cooldown == 0 && self.reopen {
            match GpuSampler::new() {
                Ok(fresh) => {
                    self.gpu = Some(fresh);
                    self.reopen = false;
                }
                Err(e) => {
                    warn!("cannot reopen the GPU, staying on the CPU for {RETRY_AFTER} ticks: {e}");
                    self.cooldown = RETRY_AFTER;
                }
            }
        }
        if let Some(gpu) = &mut self.gpu {
            if self.cooldown == 0 {
                let answer = if self.fail_gpu {
                    Err(GpuError::Dispatch("injected failure (test hook)".into()))
                } else {
                    solve_gpu_batch(jobs, gpu)
                };
                match answer {
                    Ok(s) => {
                        let adapter = Some(gpu.adapter().name.clone());
                        return (
                            s,
                            Used {
                                backend: Backend::Gpu,
                                adapter,
                            },
                        );
                    }
                    Err(GpuError::Unsupported(why)) => {
                        if !self.warned_unsupported {
                            warn!("answering on the CPU: {why}");
                            self.warned_unsupported = true;
                        }
                    }
                    Err(e) => {
                        warn!(
                            "GPU tick failed, answering on the CPU and retrying the GPU in {RETRY_AFTER} ticks: {e}"
                        );
                        self.cooldown = RETRY_AFTER;
                        self.reopen = true;
                    }
                }
            } else {
                self.cooldown -= 1;
            }
            self.fallbacks += 1;
        }
        (
            solve_batch(jobs),
            Used {
                backend: Backend::Cpu,
                adapter: None,
            },
        )
    }
}

/// The f32 tables of one tick for the GPU kernels.
struct GpuTables {
    n_heading: u32,
    step: f32,
    gravity: f32,
    mass: f32,
    inertia: [[f32; 4]; 3],
    check_thrust: bool,
    velocity: Vec<[f32; 4]>,
    grid: Vec<[f32; 4]>,
    obstacles: Vec<ObstacleRow>,
    start: Vec<u32>,
    pred: Vec<PredRow>,
    heading: Vec<[f32; 4]>,
    rotors: Vec<RotorRow>,
}

impl GpuTables {
    fn input(&self) -> GpuInput<'_> {
        GpuInput {
            n_heading: self.n_heading,
            step: self.step,
            gravity: self.gravity,
            mass: self.mass,
            inertia: self.inertia,
            velocity: &self.velocity,
            grid: &self.grid,
            obstacles: &self.obstacles,
            obstacle_start: &self.start,
            pred: &self.pred,
            heading: &self.heading,
            rotors: &self.rotors,
            check_thrust: self.check_thrust,
        }
    }
}

/// A tick prepared for the GPU: its tables and what the selection needs afterwards.
struct GpuTick {
    started: Instant,
    v_pref: Vector3<f64>,
    order_h: Vec<usize>,
    tables: GpuTables,
}

impl Guidance {
    /// Solves one tick with every pair evaluated on the GPU (f32 kernels over the f64 tables of
    /// this tick), then the same selection as [`Self::solve`]. On an error the caller falls back
    /// to the CPU.
    pub fn solve_gpu(&mut self, p: &Problem, gpu: &mut GpuSampler) -> Result<Solution, GpuError> {
        self.gpu_supported()?;
        let tick = self.gpu_begin(p);
        let out = gpu.evaluate(&tick.tables.input())?;
        Ok(self.gpu_finish(p, tick, &out))
    }

    /// Whether the GPU kernels take this guidance's problems (checked before any preparation,
    /// so that a refused tick is prepared once, on the CPU).
    fn gpu_supported(&self) -> Result<(), GpuError> {
        let n_r = self.tables.thrust.rotor_count();
        if self.tables.mode.checks_thrust() && n_r > MAX_ROTORS {
            return Err(GpuError::Unsupported(format!(
                "{n_r} rotors, the kernels take at most {MAX_ROTORS}"
            )));
        }
        Ok(())
    }

    /// Prepares a tick for the GPU.
    fn gpu_begin(&mut self, p: &Problem) -> GpuTick {
        let started = Instant::now();
        let v_pref = self.prepare(p);
        let order_h = heading_order(p.heading_samples, p.desired_heading);
        let tables = self.gpu_tables(&order_h);
        GpuTick {
            started,
            v_pref,
            order_h,
            tables,
        }
    }

    /// The solution of a tick from the GPU's per-sample results.
    fn gpu_finish(&self, p: &Problem, tick: GpuTick, out: &GpuOutput) -> Solution {
        let step = self.tables.grid.step;
        let t_col: Vec<Option<f64>> = out
            .first_interval
            .iter()
            .map(|&k| (k != NONE).then(|| f64::from(k - 1) * step))
            .collect();
        let first: Vec<Option<usize>> = out
            .first_heading_rank
            .iter()
            .map(|&r| (r != NONE).then(|| tick.order_h[r as usize]))
            .collect();
        let eval = Evaluation::new(&self.samples, t_col, first, out.feasible_pairs as usize);
        let choice = self.select_from(&tick.v_pref, &eval);
        self.solution(p, tick.v_pref, choice, Some(eval), tick.started)
    }

    /// The f32 tables of the prepared tick for the GPU kernels (headings in cost order).
    fn gpu_tables(&self, order_h: &[usize]) -> GpuTables {
        let f = |x: f64| x as f32;
        let velocity = self
            .samples
            .iter()
            .map(|v| [f(v.x), f(v.y), f(v.z), f(v.norm())])
            .collect();
        let (grid, obstacles, start) = self.cco.gpu_rows();
        let pred = (0..self.pred.accel.len())
            .map(|k| {
                let row =
                    |a: &Affine<Vector3<f64>>| [f(a.free.x), f(a.free.y), f(a.free.z), f(a.gain)];
                PredRow {
                    accel: row(&self.pred.accel[k]),
                    jerk: row(&self.pred.jerk[k]),
                    snap: row(&self.pred.snap[k]),
                }
            })
            .collect();
        let heading = if self.tables.mode.checks_thrust() {
            order_h
                .iter()
                .flat_map(|&j| {
                    self.heading_tables[j]
                        .iter()
                        .map(|h| [f(h.cos), f(h.sin), f(h.rate), f(h.accel)])
                })
                .collect()
        } else {
            Vec::new()
        };
        let (rotors, mass, gravity, inertia) = self.tables.thrust.gpu_rows();
        GpuTables {
            n_heading: order_h.len() as u32,
            step: f(self.tables.grid.step),
            gravity,
            mass,
            inertia,
            check_thrust: self.tables.mode.checks_thrust(),
            velocity,
            grid,
            obstacles,
            start,
            pred,
            heading,
            rotors,
        }
    }
}

/// Solves a batch of independent ticks (several vehicles, several Monte Carlo runs) with one GPU
/// submission: every tick is prepared on the CPU, all are evaluated in one dispatch per kernel,
/// and each is selected as [`Guidance::solve_gpu`] would. The solutions come in `jobs` order.
pub fn solve_gpu_batch(
    jobs: &mut [EvalJob<'_>],
    gpu: &mut GpuSampler,
) -> Result<Vec<Solution>, GpuError> {
    use rayon::prelude::*;
    for j in jobs.iter() {
        j.guidance.gpu_supported()?;
    }
    // The CPU-side preparation and selection of the ticks spread over every core.
    let ticks: Vec<GpuTick> = jobs
        .par_iter_mut()
        .map(|j| j.guidance.gpu_begin(&j.problem))
        .collect();
    let inputs: Vec<GpuInput> = ticks.iter().map(|t| t.tables.input()).collect();
    let outputs = gpu.evaluate_batch(&inputs)?;
    drop(inputs);
    Ok(jobs
        .par_iter()
        .zip(ticks.into_par_iter().zip(outputs.par_iter()))
        .map(|(j, (tick, out))| j.guidance.gpu_finish(&j.problem, tick, out))
        .collect())
}

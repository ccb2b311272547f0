//! The guidance's GPU path and the backend choice.
//!
//! The GPU path packs a prepared tick's f64 tables into the f32 rows of [`crate::compute`]
//! ([`GpuInput`]), kept in the guidance between ticks ([`GpuScratch`]), and answers in one of
//! two ways ([`Guidance::solve_gpu`], [`solve_gpu_batch`]):
//!
//! - **early exit** (the default, as the CPU's Algorithm 1): the velocity samples are sorted on
//!   the host in the CPU's exact f64 (cost, index) order and uploaded in it, so that a sample's
//!   rank is its position; the kernels (`shaders/early.wgsl`) stop as the CPU's scan stops and
//!   select on the device; a few words per problem come back. Such an answer has no per-sample
//!   results: `counts.outside_cco` and `counts.feasible_pairs` are None, as on the CPU.
//! - **every pair** (`exhaustive`, diagnostics): the per-sample results come back, and the
//!   selection runs on the CPU ([`super::solver::select`], the exhaustive CPU path's own).
//!
//! Backend choice for the sampler: `auto` (a hardware GPU when one exists, else the CPU: a CPU
//! driver such as lavapipe runs on the CPU path's cores; on a hardware GPU, each backend call
//! goes to the faster of the two for its size, from the crossover measured when the evaluator
//! opens, [`measure_crossover`]), `cpu`, or `gpu` (any adapter, lavapipe included, every call).
//! A failed GPU dispatch (device lost, validation) falls back to the CPU for that tick with a
//! warning, and the GPU is tried again after [`RETRY_AFTER`] ticks; a problem outside the
//! kernels (more rotors than they take, tables past the adapter's limits, a fallback key that
//! does not fit 32 bits) is answered on the CPU with a warning the first time. The caller always
//! gets an answer.

use std::time::Instant;

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tracing::warn;

use super::cco::{Obstacle, t_col_seconds};
use super::params::{GuidanceParams, Mode};
use super::prediction::Affine;
use super::samples::{heading_order, headings, velocity_ball};
pub use super::solver::EvalJob;
use super::solver::{
    Evaluation, Guidance, Problem, Solution, Work, merge_escalated, needs_escalation, solve_batch,
};
use crate::compute::layout::{MAX_ROTORS, NONE, ObstacleRow, PredRow, RotorRow};
use crate::compute::{
    Crossover, CrossoverPoint, EarlyAnswer, EarlyChoice, GpuError, GpuInput, GpuOutput, GpuSampler,
    ThrustTest,
};
use crate::math::filter::ReferenceState;
use crate::model::vehicle::Vehicle;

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

/// A GPU that the [`Evaluator`] sends backend calls to: the wgpu sampler ([`GpuSampler`]), or
/// any other device that answers a batch of ticks in one submission (a test's failing device,
/// say: the evaluator's fallback is the same for every device).
pub trait GpuDevice: Send + std::fmt::Debug {
    /// The adapter's name, reported with each GPU answer.
    fn adapter_name(&self) -> &str;
    /// Answers a batch of ticks in one submission, the solutions in `jobs` order
    /// ([`solve_gpu_batch`] for the sampler). [`GpuError::Unsupported`] sends the call to the
    /// CPU; any other error counts as a lost device (the CPU answers, the device is reopened
    /// after [`RETRY_AFTER`] calls).
    fn solve_batch(&mut self, jobs: &mut [EvalJob<'_>]) -> Result<Vec<Solution>, GpuError>;
    /// Opens the device afresh after a failure.
    fn reopen(&mut self) -> Result<(), GpuError>;
}

impl GpuDevice for GpuSampler {
    fn adapter_name(&self) -> &str {
        &self.adapter().name
    }

    fn solve_batch(&mut self, jobs: &mut [EvalJob<'_>]) -> Result<Vec<Solution>, GpuError> {
        solve_gpu_batch(jobs, self)
    }

    fn reopen(&mut self) -> Result<(), GpuError> {
        *self = GpuSampler::new()?;
        Ok(())
    }
}

/// The sampler's evaluator: the GPU (kept open across ticks) and the CPU fallback.
#[derive(Debug)]
pub struct Evaluator {
    gpu: Option<Box<dyn GpuDevice>>,
    /// Ticks left on the CPU before the GPU is tried again.
    cooldown: u32,
    /// Whether the GPU failed and must be reopened before it is tried again (a lost device).
    reopen: bool,
    /// Whether a problem outside the GPU path was reported already.
    warned_unsupported: bool,
    /// Backend calls answered on the CPU although a GPU is open.
    fallbacks: u64,
    /// `auto` on a hardware GPU: the measured crossover (calls below it go to the CPU).
    crossover: Option<Crossover>,
}

impl Evaluator {
    /// The evaluator for `kind`: `gpu` fails without an adapter, `auto` falls back to the CPU
    /// (logging why).
    pub fn new(kind: BackendKind) -> Result<Self, GpuError> {
        let gpu = match kind {
            BackendKind::Cpu => None,
            BackendKind::Gpu => Some(Box::new(GpuSampler::new()?) as Box<dyn GpuDevice>),
            BackendKind::Auto => match crate::compute::auto_adapter() {
                None => {
                    tracing::info!(
                        "auto backend: using the CPU (no hardware GPU adapter; `gpu` opens a CPU driver such as lavapipe)"
                    );
                    None
                }
                Some(_) => match GpuSampler::new() {
                    Ok(mut g) => {
                        let c = measure_crossover(&mut g);
                        tracing::info!(crossover_pairs = ?c.pairs, "auto backend: GPU/CPU crossover measured");
                        return Ok(Self {
                            gpu: Some(Box::new(g)),
                            crossover: Some(c),
                            ..Self::cpu()
                        });
                    }
                    Err(e) => {
                        tracing::info!("auto backend: using the CPU ({e})");
                        None
                    }
                },
            },
        };
        Ok(Self { gpu, ..Self::cpu() })
    }

    /// `auto`'s measured GPU/CPU crossover, when `auto` opened a GPU.
    #[must_use]
    pub fn crossover(&self) -> Option<&Crossover> {
        self.crossover.as_ref()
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
            crossover: None,
        }
    }

    /// An evaluator over `device` (no crossover: every call goes to the device first).
    #[must_use]
    pub fn with_gpu(device: Box<dyn GpuDevice>) -> Self {
        Self {
            gpu: Some(device),
            ..Self::cpu()
        }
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
        self.gpu.as_ref().map(|g| g.adapter_name())
    }

    /// Backend calls answered on the CPU although a GPU is open (a failed dispatch, the cool
    /// down after it, a problem outside the kernels).
    #[must_use]
    pub fn gpu_fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// Solves one tick: on the GPU when one is in use (not cooling down after a failure, and,
    /// for `auto`, at a size past the crossover), else on the CPU; early exit, or every pair
    /// with `exhaustive`.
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
    /// in `jobs` order. With `auto`'s crossover, a call of fewer pairs than the crossover goes
    /// to the CPU (not counted as a fallback).
    pub fn solve_batch(&mut self, jobs: &mut [EvalJob<'_>]) -> (Vec<Solution>, Used) {
        if let Some(c) = &self.crossover
            && !c.takes_gpu(call_pairs(jobs))
        {
            return (
                solve_batch(jobs),
                Used {
                    backend: Backend::Cpu,
                    adapter: None,
                },
            );
        }
        if let Some(gpu) = &mut self.gpu
            && self.cooldown == 0
            && self.reopen
        {
            match gpu.reopen() {
                Ok(()) => self.reopen = false,
                Err(e) => {
                    warn!("cannot reopen the GPU, staying on the CPU for {RETRY_AFTER} ticks: {e}");
                    self.cooldown = RETRY_AFTER;
                }
            }
        }
        if let Some(gpu) = &mut self.gpu {
            if self.cooldown == 0 {
                match gpu.solve_batch(jobs) {
                    Ok(s) => {
                        let adapter = Some(gpu.adapter_name().to_owned());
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

/// The pairs of a backend call (velocity × heading samples over its ticks, v_pref included).
fn call_pairs(jobs: &[EvalJob<'_>]) -> u64 {
    jobs.iter()
        .map(|j| {
            (j.problem.velocity_samples.len() as u64 + 1)
                * j.problem.heading_samples.len().max(1) as u64
        })
        .sum()
}

/// When a GPU early-exit tick runs the CCO test of every sample first, in a spatial order
/// ([`GpuInput::cco_first`]), rather than in phase 1 in cost order. Only the time changes: the
/// decision is the same in every case.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum CcoFirst {
    /// When this guidance's last GPU early-exit answer was not collision-free: the fallback
    /// ran, which tests every sample, and the next tick is likely to end there too (a vehicle
    /// hemmed in stays so for a while).
    #[default]
    AfterFallback,
    /// Never: phase 1 tests the samples in cost order and stops at the first collision-free
    /// pair.
    Never,
    /// Every tick.
    Always,
}

/// The f32 rows of a guidance's tick for the GPU kernels, kept in the guidance between ticks
/// (cleared and refilled: no allocation once warm).
#[derive(Clone, Debug, Default)]
pub struct GpuScratch {
    velocity: Vec<[f32; 4]>,
    grid: Vec<[f32; 4]>,
    obstacles: Vec<ObstacleRow>,
    start: Vec<u32>,
    pred: Vec<PredRow>,
    heading: Vec<[f32; 4]>,
    /// What `heading` was built from: the heading tables' generation and the heading order.
    heading_of: (u64, Vec<usize>),
    /// Identifies `heading`'s content for the sampler (a fresh value when it is rebuilt).
    heading_token: u64,
    rotors: Vec<RotorRow>,
    vehicle: Option<(f32, f32, [[f32; 4]; 3])>,
    /// Rank → sample index (the cost order).
    order: Vec<u32>,
    order_h: Vec<usize>,
    v_pref: Vector3<f64>,
    /// When the CCO test runs first.
    cco_first: CcoFirst,
    /// Whether the last GPU early-exit answer was not collision-free.
    after_fallback: bool,
}

impl GpuScratch {
    fn input(&self, g: &Guidance) -> GpuInput<'_> {
        let (mass, gravity, inertia) = self.vehicle.unwrap_or_default();
        let mode = g.tables.mode;
        GpuInput {
            n_heading: self.order_h.len() as u32,
            step: g.tables.grid.step as f32,
            gravity,
            mass,
            inertia,
            velocity: &self.velocity,
            grid: &self.grid,
            obstacles: &self.obstacles,
            obstacle_start: &self.start,
            pred: &self.pred,
            heading: &self.heading,
            heading_token: self.heading_token,
            rotors: &self.rotors,
            thrust: if !mode.checks_thrust() {
                ThrustTest::Skip
            } else if g.tables.thrust.impossible() {
                ThrustTest::Impossible
            } else {
                ThrustTest::Run
            },
            cco_first: self.cco_first_now(),
            substeps: g.cco.substeps(),
        }
    }

    /// Whether this tick runs the CCO test first.
    fn cco_first_now(&self) -> bool {
        match self.cco_first {
            CcoFirst::AfterFallback => self.after_fallback,
            CcoFirst::Never => false,
            CcoFirst::Always => true,
        }
    }
}

/// A fresh [`GpuScratch::heading_token`].
fn next_token() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

impl Guidance {
    /// Sets when this guidance's GPU early-exit ticks run the CCO test first
    /// ([`CcoFirst::AfterFallback`] unless set).
    pub fn set_gpu_cco_first(&mut self, when: CcoFirst) {
        self.gpu.cco_first = when;
    }

    /// Whether this guidance's next GPU early-exit tick runs the CCO test first.
    #[must_use]
    pub fn gpu_cco_first_next(&self) -> bool {
        self.gpu.cco_first_now()
    }

    /// Solves one tick on the GPU (f32 kernels over the f64 tables of this tick): the early
    /// exit, or with `exhaustive` every pair and the per-sample results, then the same selection
    /// as [`Self::solve`]. On an error the caller falls back to the CPU.
    pub fn solve_gpu(
        &mut self,
        p: &Problem,
        gpu: &mut GpuSampler,
        exhaustive: bool,
    ) -> Result<Solution, GpuError> {
        let mut jobs = [EvalJob {
            guidance: self,
            problem: *p,
            exhaustive,
        }];
        Ok(solve_gpu_batch(&mut jobs, gpu)?.remove(0))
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

    /// Prepares a tick for the GPU: the CPU's tables, then their f32 rows in the scratch, the
    /// velocity samples in cost order for the early exit (as given for every pair: the
    /// sampler orders them itself).
    fn gpu_begin(&mut self, p: &Problem, early: bool) -> Instant {
        let started = Instant::now();
        let v_pref = self.prepare(p);
        let mut gs = std::mem::take(&mut self.gpu);
        gs.v_pref = v_pref;
        gs.order_h = heading_order(p.heading_samples, p.desired_heading);
        gs.order.clear();
        if early {
            // The cost order of SPEC §2: (cost, index), as the CPU's scans take it.
            let order = self.cost.sort(&self.samples, &v_pref);
            gs.order.extend(order.iter().map(|&(_, i)| i));
        }
        self.gpu_rows(&mut gs, early);
        self.gpu = gs;
        started
    }

    /// Fills the scratch's f32 rows from the prepared tick: the velocities in `gs.order` (the
    /// cost order) for the early exit, else in index order; the headings in cost order.
    fn gpu_rows(&self, gs: &mut GpuScratch, early: bool) {
        let f = |x: f64| x as f32;
        let row = |v: &Vector3<f64>| [f(v.x), f(v.y), f(v.z), f(v.norm())];
        gs.velocity.clear();
        if early {
            gs.velocity
                .extend(gs.order.iter().map(|&i| row(&self.samples[i as usize])));
        } else {
            gs.velocity.extend(self.samples.iter().map(row));
        }
        self.cco
            .gpu_rows(&mut gs.grid, &mut gs.obstacles, &mut gs.start);
        gs.pred.clear();
        gs.pred.extend((0..self.pred.accel.len()).map(|k| {
            let row = |a: &Affine<Vector3<f64>>| [f(a.free.x), f(a.free.y), f(a.free.z), f(a.gain)];
            PredRow {
                accel: row(&self.pred.accel[k]),
                jerk: row(&self.pred.jerk[k]),
                snap: row(&self.pred.snap[k]),
            }
        }));
        if self.tables.mode.checks_thrust() {
            // Rebuilt only when the heading tables or their order changed.
            if gs.heading_of.0 != self.heading_generation || gs.heading_of.1 != gs.order_h {
                gs.heading.clear();
                gs.heading.extend(gs.order_h.iter().flat_map(|&j| {
                    self.heading_tables[j]
                        .iter()
                        .map(|h| [f(h.cos), f(h.sin), f(h.rate), f(h.accel)])
                }));
                gs.heading_of.0 = self.heading_generation;
                gs.heading_of.1.clone_from(&gs.order_h);
                gs.heading_token = next_token();
            }
            if gs.vehicle.is_none() {
                let (rotors, mass, gravity, inertia) = self.tables.thrust.gpu_rows();
                gs.rotors = rotors;
                gs.vehicle = Some((mass, gravity, inertia));
            }
        } else {
            gs.heading.clear();
            gs.heading_token = 0;
            gs.heading_of = (0, Vec::new());
        }
        if gs.vehicle.is_none() {
            let (_, mass, gravity, inertia) = self.tables.thrust.gpu_rows();
            gs.vehicle = Some((mass, gravity, inertia));
        }
    }

    /// The solution of an exhaustive GPU tick from its per-sample results.
    fn gpu_finish_all(&self, p: &Problem, started: Instant, out: &GpuOutput) -> Solution {
        let gs = &self.gpu;
        let (step, subs) = (self.tables.grid.step, self.cco.substeps());
        let t_col: Vec<Option<f64>> = out
            .collision_key
            .iter()
            .map(|&key| (key != NONE).then(|| t_col_seconds(key, step, subs)))
            .collect();
        let first: Vec<Option<usize>> = out
            .first_heading_rank
            .iter()
            .map(|&r| (r != NONE).then(|| gs.order_h[r as usize]))
            .collect();
        let work = Work {
            pairs_evaluated: out.pairs_evaluated,
            pair_steps: out.pair_steps,
        };
        let eval = Evaluation::new(
            &self.samples,
            t_col,
            first,
            out.feasible_pairs as usize,
            work,
        );
        let choice = self.select_from(&gs.v_pref, &eval);
        self.solution(p, gs.v_pref, choice, Some(eval), None, started)
    }

    /// The solution of an early-exit GPU tick from its answer (ranks back to indices).
    fn gpu_finish_early(&mut self, p: &Problem, started: Instant, a: &EarlyAnswer) -> Solution {
        self.gpu.after_fallback = !matches!(a.choice, EarlyChoice::CollisionFree { .. });
        let gs = &self.gpu;
        let sample = |rank: u32| gs.order[rank as usize] as usize;
        let choice = match a.choice {
            EarlyChoice::CollisionFree { rank, heading_rank } => {
                Some((sample(rank), gs.order_h[heading_rank as usize], None))
            }
            EarlyChoice::MaxTimeToCollision {
                rank,
                heading_rank,
                key,
            } => Some((
                sample(rank),
                gs.order_h[heading_rank as usize],
                Some(t_col_seconds(
                    key,
                    self.tables.grid.step,
                    self.cco.substeps(),
                )),
            )),
            EarlyChoice::NoFeasibleSample => None,
        };
        let work = Work {
            pairs_evaluated: a.pairs_evaluated,
            pair_steps: a.pair_steps,
        };
        self.solution(p, gs.v_pref, choice, None, Some(work), started)
    }
}

/// Solves a batch of independent ticks (several vehicles, several Monte Carlo runs) on the GPU:
/// every tick is prepared on the CPU (in parallel), the early-exit ticks are answered in one
/// submission and the exhaustive ones (diagnostics) in another, and each is selected as
/// [`Guidance::solve_gpu`] would. The ticks whose samples certified nothing and that carry an
/// escalation are then solved again, together, over their escalated samples
/// ([`super::solver::escalate`], as on the CPU). The solutions come in `jobs` order.
pub fn solve_gpu_batch(
    jobs: &mut [EvalJob<'_>],
    gpu: &mut GpuSampler,
) -> Result<Vec<Solution>, GpuError> {
    let mut out = solve_gpu_batch_once(jobs, gpu)?;
    let wider: Vec<usize> = (0..jobs.len())
        .filter(|&i| needs_escalation(&out[i], &jobs[i].problem))
        .collect();
    if wider.is_empty() {
        return Ok(out);
    }
    let samples: Vec<Vec<Vector3<f64>>> = wider
        .iter()
        .map(|&i| {
            let p = &jobs[i].problem;
            let mut v = p.velocity_samples.to_vec();
            if let Some(e) = &p.escalation {
                e.draw(&mut v);
            }
            v
        })
        .collect();
    let problems: Vec<Problem<'_>> = wider
        .iter()
        .zip(&samples)
        .map(|(&i, v)| Problem {
            velocity_samples: v,
            escalation: None,
            ..jobs[i].problem
        })
        .collect();
    let mut again: Vec<EvalJob<'_>> = Vec::with_capacity(wider.len());
    let mut rest: &mut [EvalJob<'_>] = jobs;
    let mut taken = 0;
    for (&i, problem) in wider.iter().zip(problems) {
        let (_, tail) = std::mem::take(&mut rest).split_at_mut(i - taken);
        let (job, tail) = tail.split_first_mut().expect("an index of the batch");
        again.push(EvalJob {
            guidance: job.guidance,
            problem,
            exhaustive: job.exhaustive,
        });
        rest = tail;
        taken = i + 1;
    }
    let solved = solve_gpu_batch_once(&mut again, gpu)?;
    for (&i, mut s) in wider.iter().zip(solved) {
        merge_escalated(&mut s, &out[i]);
        out[i] = s;
    }
    Ok(out)
}

/// [`solve_gpu_batch`] without the escalation.
fn solve_gpu_batch_once(
    jobs: &mut [EvalJob<'_>],
    gpu: &mut GpuSampler,
) -> Result<Vec<Solution>, GpuError> {
    use rayon::prelude::*;
    for j in jobs.iter() {
        j.guidance.gpu_supported()?;
    }
    // The CPU-side preparation of the ticks spread over every core (one alone: this thread).
    let started: Vec<Instant> = if jobs.len() == 1 {
        let j = &mut jobs[0];
        vec![j.guidance.gpu_begin(&j.problem, !j.exhaustive)]
    } else {
        jobs.par_iter_mut()
            .map(|j| j.guidance.gpu_begin(&j.problem, !j.exhaustive))
            .collect()
    };
    let mut out: Vec<Option<Solution>> = (0..jobs.len()).map(|_| None).collect();
    let early: Vec<usize> = (0..jobs.len()).filter(|&i| !jobs[i].exhaustive).collect();
    if !early.is_empty() {
        let inputs: Vec<GpuInput> = early
            .iter()
            .map(|&i| jobs[i].guidance.gpu.input(jobs[i].guidance))
            .collect();
        let answers = gpu.select_batch(&inputs)?;
        for (&i, a) in early.iter().zip(answers) {
            let j = &mut jobs[i];
            out[i] = Some(j.guidance.gpu_finish_early(&j.problem, started[i], a));
        }
    }
    let all: Vec<usize> = (0..jobs.len()).filter(|&i| jobs[i].exhaustive).collect();
    if !all.is_empty() {
        let inputs: Vec<GpuInput> = all
            .iter()
            .map(|&i| jobs[i].guidance.gpu.input(jobs[i].guidance))
            .collect();
        let outputs = gpu.evaluate_batch(&inputs)?;
        drop(inputs);
        let solved: Vec<Solution> = all
            .par_iter()
            .zip(outputs.par_iter())
            .map(|(&i, o)| {
                jobs[i]
                    .guidance
                    .gpu_finish_all(&jobs[i].problem, started[i], o)
            })
            .collect();
        for (&i, s) in all.iter().zip(solved) {
            out[i] = Some(s);
        }
    }
    Ok(out
        .into_iter()
        .map(|s| s.expect("every job answered"))
        .collect())
}

/// A seeded synthetic tick: a reference cruising at (1.5, 1, 0.5) m/s with small acceleration
/// and jerk, obstacles within 12 m moving at up to 3 m/s per axis with acceleration bounds up
/// to 2 m/s², `velocity` − 1 samples uniform in the 4.9 m/s ball (v_pref makes `velocity`),
/// `heading` equally spaced headings, goal (20, 20, 10) m, desired heading 0.3 rad. The
/// sampler bench's problems and `auto`'s crossover measurement.
#[derive(Clone, Debug)]
pub struct SyntheticTick {
    /// The reference state.
    pub reference: ReferenceState,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// The velocity samples (v_pref not included).
    pub velocities: Vec<Vector3<f64>>,
    /// The heading samples.
    pub headings: Vec<f64>,
}

impl SyntheticTick {
    /// The tick of `velocity` × `heading` samples with `obstacles` obstacles (seeded).
    #[must_use]
    pub fn new(velocity: usize, heading: usize, obstacles: usize) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let mut v3 = |a: f64| Vector3::from_fn(|_, _| rng.random_range(-a..a));
        let mut reference =
            ReferenceState::initial(2, Vector3::zeros(), Vector3::new(1.5, 1.0, 0.5), 0.0, 0.0);
        reference.position[2] = v3(0.3);
        reference.position[3] = v3(0.5);
        let obstacles = (0..obstacles)
            .map(|i| Obstacle {
                position_r: v3(12.0),
                velocity_r: v3(3.0),
                radius: 0.7,
                accel_bound: 2.0 * (i as f64 + 1.0) / obstacles as f64,
            })
            .collect();
        Self {
            reference,
            obstacles,
            velocities: velocity_ball(velocity.saturating_sub(1), 4.9, 7),
            headings: headings(heading),
        }
    }

    /// The tick as a problem.
    #[must_use]
    pub fn problem(&self) -> Problem<'_> {
        Problem {
            reference: &self.reference,
            goal_r: Vector3::new(20.0, 20.0, 10.0),
            desired_heading: 0.3,
            obstacles: &self.obstacles,
            velocity_samples: &self.velocities,
            heading_samples: &self.headings,
            previous_target: None,
            escalation: None,
        }
    }
}

/// `auto`'s crossover on this machine: measured on the adapter `auto` would open (a hardware
/// GPU, or the one `CCOGUIDE_ADAPTER` names), None where `auto` answers on the CPU (what
/// `ccoguide info` reports; the service measures its own when its evaluator opens).
#[must_use]
pub fn auto_crossover() -> Option<Crossover> {
    crate::compute::auto_adapter()?;
    let mut gpu = GpuSampler::new().ok()?;
    Some(measure_crossover(&mut gpu))
}

/// The sizes `auto`'s crossover is measured at: velocity × heading samples (5 obstacles each),
/// from a paper-size tick to the 65 536 × 64 of the sampler bench.
pub const CROSSOVER_SIZES: [(usize, usize); 6] = [
    (801, 50),
    (2_048, 64),
    (4_096, 64),
    (9_225, 72),
    (16_384, 64),
    (65_536, 64),
];

/// Measures the GPU/CPU crossover of the early exit on `gpu`: at each of [`CROSSOVER_SIZES`]
/// (robust mode, quad-x, the paper's parameters), the median of 5 ticks on each path after a
/// warm-up tick; the crossover is the smallest size from which the GPU was faster at every
/// measured size (None: the GPU was never faster). The measurement stops once the GPU has won
/// at two sizes in a row, or when a GPU tick fails (the sizes measured so far decide).
pub fn measure_crossover(gpu: &mut GpuSampler) -> Crossover {
    let vehicle = Vehicle::quad_x();
    let mut measured = Vec::new();
    let mut wins = 0;
    for &(nv, nh) in &CROSSOVER_SIZES {
        let tick = SyntheticTick::new(nv, nh, 5);
        let p = tick.problem();
        let Ok(mut g) = Guidance::new(
            Mode::Robust,
            GuidanceParams::paper(),
            &crate::control::ControlGains::default(),
            &vehicle,
            0.05,
        ) else {
            break;
        };
        let median = |f: &mut dyn FnMut() -> bool| -> Option<f64> {
            if !f() {
                return None;
            }
            let mut t: Vec<f64> = (0..5)
                .map(|_| {
                    let t0 = Instant::now();
                    f();
                    t0.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            t.sort_by(f64::total_cmp);
            Some(t[2])
        };
        let Some(gpu_us) = median(&mut || g.solve_gpu(&p, gpu, false).is_ok()) else {
            break;
        };
        let cpu_us = median(&mut || {
            std::hint::black_box(g.solve(&p, false));
            true
        })
        .unwrap_or(f64::INFINITY);
        measured.push(CrossoverPoint {
            velocity_samples: nv,
            heading_samples: nh,
            pairs: (nv * nh) as u64,
            cpu_us,
            gpu_us,
        });
        wins = if gpu_us <= cpu_us { wins + 1 } else { 0 };
        if wins >= 2 {
            break;
        }
    }
    Crossover::from_points(measured)
}

//! `ccoguide montecarlo`: the paper's Table 2 (SPEC §4–§5). N runs of a scenario per guidance
//! mode, run i of every mode on the scenario seed S + i with its own sample seed derived from
//! it (`closed_loop::run_sample_seed`; so `ccoguide sim --seed S+i --mode M --samples P`
//! replays it alone), aggregated per mode with the collision rate's 95 % Wilson interval.
//! Suites of scenarios, shards and their merge are in [`super::suite`].
//!
//! Two ways to run them, with the same results but where an f32 decision of the GPU lies at a
//! boundary (README, *Monte Carlo*):
//! - `--backend cpu`: the runs in parallel over every core, each with its own in-process
//!   session and CPU evaluator ([`super::runner::run_parallel`]);
//! - `--backend gpu`: the runs advance in **lockstep**: every live run steps to its next
//!   guidance tick, then the ticks of all of them are evaluated together, [`LOCKSTEP_BATCH`]
//!   problems per GPU submission (the service's fleet case inside one process), through the
//!   service's session host (`SessionHost::begin`, one backend call, `SessionHost::finish`).
//!
//! Rates are over the runs that did not fail; a failed run (a command the controller refused,
//! a non-finite state, a session or tick the guidance refused, a robust run refused before it
//! flew because its tightened rotor band is empty: kind `empty_rotor_band`) is counted in
//! `failed_runs` and kept in `runs.csv` with its reason and `failure_kind`; a mode whose runs
//! all failed has null rates. A collided run is classed `avoidable` or `trapped` by hindsight
//! ([`super::hindsight`]); the table splits CR by the class.
//! `table.json` lists the modes in the order the user gave them (and records it in
//! `mode_order`), as `table.md` and the figures do.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::closed_loop::{
    ClosedLoop, FailureKind, RunOutput, SimConfig, Transport, empty_rotor_band, run, run_samples,
};
use super::hindsight::CollisionClass;
use super::record::{Summary, percentile};
use super::runner::run_parallel;
use super::scenario::ScenarioKind;
use super::scenario_file::{ScenarioError, ScenarioSpec};
use super::suite::{OrderedMap, Shard, code_version, digest};
use crate::control::ControlGains;
use crate::error::{ParamError, SimError};
use crate::guidance::backend::{BackendKind, Evaluator};
use crate::guidance::samples::{SamplePreset, SampleSpec};
use crate::guidance::{GuidanceParams, Mode};
use crate::service::client::ClientError;
use crate::service::dispatch::evaluate;
use crate::service::host::{HostedSession, SessionHost};
use crate::service::wire::{ResolvedSamplesDto, TickResponse};

/// Most ticks in one GPU submission of the lockstep runner (the batch tables of 64 `dense`
/// ticks stay well inside a 128 MiB storage binding).
pub const LOCKSTEP_BATCH: usize = 64;

/// What to run.
#[derive(Clone, Debug)]
pub struct MonteCarloConfig {
    /// Runs per mode.
    pub runs: usize,
    /// Modes (each once; the runs of `runs.csv` come in this order).
    pub modes: Vec<Mode>,
    /// Sample sets.
    pub samples: SamplePreset,
    /// The preset's local sample count replaced (`--local`).
    pub local: Option<usize>,
    /// The preset's escalation factor replaced (`--escalate`).
    pub escalate: Option<usize>,
    /// The sample seed of every run when fixed (`--sample-seed`); None: run i draws its own,
    /// [`run_sample_seed`](super::closed_loop::run_sample_seed) of its scenario seed S + i.
    pub sample_seed: Option<u64>,
    /// `cpu` (parallel runs) or `gpu` (lockstep batches).
    pub backend: BackendKind,
    /// Master seed S: run i uses scenario seed S + i.
    pub seed: u64,
    /// Worker threads of the CPU runner (0: every core).
    pub threads: usize,
    /// Guidance parameters flown (build them and `gains` with [`ScenarioSpec::flight_params`],
    /// so that the scenario's bounds apply, and `--params` over them).
    pub params: GuidanceParams,
    /// The controller's h, gravity and gains (K1 from the scenario's bounds, `--params`
    /// overrides applied), which the guidance assumes too.
    pub gains: ControlGains,
    /// Scenario.
    pub scenario: ScenarioSpec,
    /// Which runs this process flies (None: all).
    pub shard: Option<Shard>,
    /// Which runs are kept as MCAP files (in `mcap_dir`).
    pub mcap: McapRuns,
    /// Where the MCAP files go (None: no recordings).
    pub mcap_dir: Option<PathBuf>,
}

/// Which runs of a Monte Carlo are written as MCAP files for Foxglove (`--mcap`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum McapRuns {
    /// The runs that collided or failed (a run refused before it flew, `empty_rotor_band`,
    /// has nothing to record).
    #[default]
    Collided,
    /// Every run.
    All,
    /// None.
    None,
}

impl McapRuns {
    /// Whether a run with this summary is kept.
    #[must_use]
    pub fn keeps(self, s: &Summary) -> bool {
        match self {
            Self::Collided => s.collisions > 0 || s.failed.is_some(),
            Self::All => true,
            Self::None => false,
        }
    }
}

/// Creates the folder of `cfg`'s recordings, when it keeps any.
fn create_mcap_dir(cfg: &MonteCarloConfig) -> Result<(), SimError> {
    if let Some(dir) = cfg.recording_dir() {
        std::fs::create_dir_all(dir).map_err(|source| SimError::Io {
            path: dir.display().to_string(),
            source,
        })?;
    }
    Ok(())
}

/// Keeps or removes a run's recording (written as `….mcap.part` while it flies): renamed to
/// `<mode>-seed<S>.mcap` when `runs` keeps the run, else removed. A recording that failed is
/// logged as a warning (the run's figures stand).
fn settle_recording(out: &mut RunOutput, runs: McapRuns) {
    let Some(recorded) = out.recorded.take() else {
        return;
    };
    match recorded {
        Ok(r) if runs.keeps(&out.summary) => {
            let kept = r.path.with_extension("");
            if let Err(e) = std::fs::rename(&r.path, &kept) {
                tracing::warn!("cannot keep {}: {e}", kept.display());
            }
        }
        Ok(r) => {
            let _ = std::fs::remove_file(&r.path);
        }
        Err(e) => tracing::warn!("run seed {} {}: {e}", out.summary.seed, out.summary.mode),
    }
}

impl Default for MonteCarloConfig {
    fn default() -> Self {
        Self {
            runs: 100,
            modes: Mode::ALL.to_vec(),
            samples: SamplePreset::Default,
            local: None,
            escalate: None,
            sample_seed: None,
            backend: BackendKind::Cpu,
            seed: 0,
            threads: 0,
            params: GuidanceParams::default(),
            gains: ControlGains::default(),
            scenario: ScenarioKind::PaperMc.spec(),
            shard: None,
            mcap: McapRuns::Collided,
            mcap_dir: None,
        }
    }
}

impl MonteCarloConfig {
    /// The defaults on scenario `spec`, its bounds in the guidance parameters.
    pub fn for_scenario(spec: ScenarioSpec) -> Result<Self, ScenarioError> {
        let (params, gains) = spec.flight_params(None)?;
        Ok(Self {
            params,
            gains,
            scenario: spec,
            ..Self::default()
        })
    }

    /// The run indices i this process flies: 0 … runs − 1, or those with i mod N = K in shard
    /// K/N.
    #[must_use]
    pub fn run_indices(&self) -> Vec<usize> {
        (0..self.runs)
            .filter(|i| self.shard.is_none_or(|s| s.holds(*i)))
            .collect()
    }

    /// The `sim` configuration of run `i` of `mode` (in process, nothing recorded): scenario
    /// seed S + i, its sample seed derived from it unless fixed.
    pub fn sim_config(&self, mode: Mode, i: usize) -> Result<SimConfig, SimError> {
        let seed = self.seed + i as u64;
        let mut c = SimConfig::from_scenario(&self.scenario, seed, mode.into())
            .map_err(ParamError::from)?;
        c.record_every = 0;
        c.samples = self.run_samples(seed);
        c.guidance = self.params.clone();
        c.control.gains = self.gains.clone();
        c.backend = BackendKind::Cpu;
        c.transport = Transport::InProcess;
        if let Some(dir) = self.recording_dir() {
            c.mcap = Some(dir.join(format!("{}-seed{}.mcap.part", mode.name(), c.seed)));
        }
        Ok(c)
    }

    /// The sample sets of the run of scenario seed `seed`: the preset's, with `local` and
    /// `escalate` over it, seeded as [`run_samples`] seeds them.
    #[must_use]
    pub fn run_samples(&self, seed: u64) -> SampleSpec {
        let mut s = run_samples(self.samples, seed, self.sample_seed);
        if let Some(n) = self.local {
            s.local = n;
        }
        if let Some(e) = self.escalate {
            s.escalate = e;
        }
        s
    }

    /// Where the recordings go: `mcap_dir`, unless no run is kept.
    #[must_use]
    pub fn recording_dir(&self) -> Option<&Path> {
        self.mcap_dir
            .as_deref()
            .filter(|_| self.mcap != McapRuns::None)
    }

    /// Checks what every Monte Carlo needs: runs, modes once each, the parameters and gains,
    /// the shard.
    pub fn validate(&self) -> Result<(), SimError> {
        ParamError::check_range("runs", self.runs as f64, 1.0, 1e6)?;
        if self.modes.is_empty() {
            return Err(ParamError::invalid("modes", "needs at least one mode").into());
        }
        if (1..self.modes.len()).any(|i| self.modes[..i].contains(&self.modes[i])) {
            return Err(ParamError::invalid("modes", "lists a mode twice").into());
        }
        self.params.validate()?;
        self.gains.validate()?;
        self.run_samples(self.seed)
            .validate(self.params.speed_limit(Mode::Robust))?;
        if let Some(s) = self.shard {
            s.validate()?;
        }
        Ok(())
    }
}

/// One run, as `runs.csv` holds it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Scenario seed.
    pub seed: u64,
    /// Mode.
    pub mode: String,
    /// Sample preset.
    pub preset: String,
    /// Collisions.
    pub collisions: u32,
    /// Collisions deeper than 5 cm.
    pub collisions_5cm: u32,
    /// Smallest clearance \[m\].
    pub min_clearance_m: Option<f64>,
    /// Largest speed [m/s].
    pub max_speed_mps: f64,
    /// Speed stayed in V.
    pub velocity_ok: bool,
    /// Rotor commands stayed in F.
    pub thrust_ok: bool,
    /// Why the run stopped early (empty: it did not).
    pub failed: String,
    /// Distance to the goal at the end \[m\].
    pub final_distance_m: f64,
    /// First time within 0.5 m of the goal \[s\].
    pub time_to_goal_s: Option<f64>,
    /// Guidance tick p50 \[µs\].
    pub guidance_p50_us: f64,
    /// Guidance tick p99 \[µs\].
    pub guidance_p99_us: f64,
    /// Guidance ticks.
    pub guidance_ticks: u64,
    /// Ticks the GPU answered.
    pub gpu_ticks: u64,
    /// Scenario.
    pub scenario: String,
    /// Seed of the run's velocity samples.
    pub sample_seed: u64,
    /// What stopped the run early (`command`, `non_finite`, `guidance`, `empty_rotor_band`:
    /// refused before it flew); empty when it did not stop.
    pub failure_kind: Option<FailureKind>,
    /// Fallback ticks: ticks that certified nothing (`max_time_to_collision`, the fallback of
    /// eq. (77), and `no_feasible_sample`, the hold).
    pub fallback_ticks: u64,
    /// Ticks solved again with their escalation (`samples.escalate`).
    pub escalated_ticks: u64,
    /// Longest uninterrupted stretch of them \[s\].
    pub longest_fallback_s: f64,
    /// With a collision: the stretch of them going on at the first contact \[s\].
    pub fallback_before_contact_s: Option<f64>,
    /// With a collision: ‖v‖ at the first contact [m/s].
    pub speed_at_contact_mps: Option<f64>,
    /// With a collision: `avoidable` or `trapped` (`sim::hindsight`).
    pub collision_class: Option<CollisionClass>,
}

impl RunRecord {
    fn of(s: &Summary, preset: SamplePreset) -> Self {
        Self {
            seed: s.seed,
            mode: s.mode.clone(),
            preset: preset.name().to_owned(),
            collisions: s.collisions,
            collisions_5cm: s.collisions_5cm,
            min_clearance_m: s.min_clearance_m,
            max_speed_mps: s.max_speed_mps,
            velocity_ok: s.velocity_constraint_ok,
            thrust_ok: s.thrust_constraint_ok,
            failed: s
                .failed
                .as_ref()
                .map(ToString::to_string)
                .unwrap_or_default(),
            final_distance_m: s.final_distance_m,
            time_to_goal_s: s.time_to_goal_s,
            guidance_p50_us: s.guidance_p50_us,
            guidance_p99_us: s.guidance_p99_us,
            guidance_ticks: s.guidance_ticks,
            gpu_ticks: s.gpu_ticks,
            scenario: s.scenario.clone(),
            sample_seed: s.sample_seed,
            failure_kind: s.failed.as_ref().map(|f| f.kind),
            fallback_ticks: s.fallback_ticks,
            escalated_ticks: s.escalated_ticks,
            longest_fallback_s: s.longest_fallback_s,
            fallback_before_contact_s: s.fallback_before_contact_s,
            speed_at_contact_mps: s.speed_at_contact_mps,
            collision_class: s.collision_class,
        }
    }
}

/// The 95 % Wilson score interval of `k` successes in `n` trials ([0, 1] for n = 0).
#[must_use]
pub fn wilson95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let denom = 1.0 + z * z / n;
    let center = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    // Exact ends for 0 and n successes (the closed form leaves a rounding residue there).
    let lo = if k == 0 {
        0.0
    } else {
        (center - half).max(0.0)
    };
    let hi = if k as f64 == n {
        1.0
    } else {
        (center + half).min(1.0)
    };
    [lo, hi]
}

/// One mode's row of the table (rates over the runs that did not fail; null when every run
/// failed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModeStats {
    /// Runs that did not fail (the rates' denominator).
    pub completed_runs: usize,
    /// Runs with at least one collision ÷ completed runs (CR).
    pub collision_rate: Option<f64>,
    /// 95 % Wilson interval of CR.
    pub collision_rate_ci95: Option<[f64; 2]>,
    /// CR counting only collisions deeper than 5 cm.
    pub collision_rate_5cm: Option<f64>,
    /// Runs whose first collision was `avoidable` by hindsight ÷ completed runs (a target
    /// within the rotor band cleared the obstacles' true paths: `sim::hindsight`).
    pub collision_rate_avoidable: Option<f64>,
    /// 95 % Wilson interval of it.
    pub collision_rate_avoidable_ci95: Option<[f64; 2]>,
    /// Runs whose first collision was `trapped` (no such target) ÷ completed runs.
    pub collision_rate_trapped: Option<f64>,
    /// 95 % Wilson interval of it.
    pub collision_rate_trapped_ci95: Option<[f64; 2]>,
    /// Mean fallback ticks (certifying nothing) per completed run.
    pub fallback_ticks_mean: Option<f64>,
    /// Mean escalated ticks (`samples.escalate`) per completed run.
    pub escalated_ticks_mean: Option<f64>,
    /// Median (nearest rank) over the completed runs of their longest stretch of fallback
    /// ticks \[s\].
    pub longest_fallback_s_p50: Option<f64>,
    /// Collisions ÷ runs with collisions (the paper's ACI); null without collisions.
    pub aci: Option<f64>,
    /// Runs whose speed stayed ≤ v_max.
    pub velocity_ok_rate: Option<f64>,
    /// Runs whose rotor commands stayed in F.
    pub thrust_ok_rate: Option<f64>,
    /// Runs that stopped early.
    pub failed_runs: usize,
    /// Smallest clearance over the completed runs \[m\].
    pub min_clearance_m: Option<f64>,
    /// Runs ending within 0.5 m of the goal.
    pub goal_reached_rate: Option<f64>,
    /// 95 % Wilson interval of the goal-reach rate.
    pub goal_reached_rate_ci95: Option<[f64; 2]>,
    /// Median first time within 0.5 m of the goal, over the runs that got there \[s\].
    pub time_to_goal_p50_s: Option<f64>,
    /// Median of the runs' guidance tick p50 \[µs\].
    pub guidance_p50_us: f64,
}

impl ModeStats {
    /// The row of `runs` (one mode's).
    #[must_use]
    pub fn of(runs: &[RunRecord]) -> Self {
        let done: Vec<&RunRecord> = runs.iter().filter(|r| r.failed.is_empty()).collect();
        let n = done.len();
        let rate = |k: usize| (n > 0).then(|| k as f64 / n as f64);
        let ci = |k: usize| (n > 0).then(|| wilson95(k, n));
        let collided = done.iter().filter(|r| r.collisions > 0).count();
        let of_class = |c: CollisionClass| {
            done.iter()
                .filter(|r| r.collisions > 0 && r.collision_class == Some(c))
                .count()
        };
        let (avoidable, trapped) = (
            of_class(CollisionClass::Avoidable),
            of_class(CollisionClass::Trapped),
        );
        let mut longest: Vec<f64> = done.iter().map(|r| r.longest_fallback_s).collect();
        let total: u32 = done.iter().map(|r| r.collisions).sum();
        let reached = done
            .iter()
            .filter(|r| r.final_distance_m < super::closed_loop::GOAL_RADIUS)
            .count();
        let mut ttg: Vec<f64> = done.iter().filter_map(|r| r.time_to_goal_s).collect();
        let mut p50: Vec<f64> = runs
            .iter()
            .filter(|r| r.guidance_ticks > 0)
            .map(|r| r.guidance_p50_us)
            .collect();
        Self {
            completed_runs: n,
            collision_rate: rate(collided),
            collision_rate_ci95: ci(collided),
            collision_rate_5cm: rate(done.iter().filter(|r| r.collisions_5cm > 0).count()),
            collision_rate_avoidable: rate(avoidable),
            collision_rate_avoidable_ci95: ci(avoidable),
            collision_rate_trapped: rate(trapped),
            collision_rate_trapped_ci95: ci(trapped),
            fallback_ticks_mean: (n > 0)
                .then(|| done.iter().map(|r| r.fallback_ticks as f64).sum::<f64>() / n as f64),
            escalated_ticks_mean: (n > 0)
                .then(|| done.iter().map(|r| r.escalated_ticks as f64).sum::<f64>() / n as f64),
            longest_fallback_s_p50: (n > 0).then(|| percentile(&mut longest, 0.5)),
            aci: (collided > 0).then(|| f64::from(total) / collided as f64),
            velocity_ok_rate: rate(done.iter().filter(|r| r.velocity_ok).count()),
            thrust_ok_rate: rate(done.iter().filter(|r| r.thrust_ok).count()),
            failed_runs: runs.len() - n,
            min_clearance_m: done
                .iter()
                .filter_map(|r| r.min_clearance_m)
                .min_by(f64::total_cmp),
            goal_reached_rate: rate(reached),
            goal_reached_rate_ci95: ci(reached),
            time_to_goal_p50_s: (!ttg.is_empty()).then(|| percentile(&mut ttg, 0.5)),
            guidance_p50_us: percentile(&mut p50, 0.5),
        }
    }
}

/// `table.json` (SPEC §5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Runs per mode.
    pub runs: usize,
    /// Scenario.
    pub scenario: String,
    /// FNV-1a 64 of the scenario file's canonical JSON (what `merge` compares).
    pub scenario_digest: String,
    /// Master seed.
    pub seed: u64,
    /// Sample sets (as a session reports them; `seed` is run 0's when each run derives its
    /// own).
    pub samples: ResolvedSamplesDto,
    /// The sample seed of every run when fixed; null: run i's is derived from seed S + i.
    pub sample_seed: Option<u64>,
    /// Guidance horizon τ \[s\] (the parameter the Monte Carlo sweeps most).
    pub horizon_s: f64,
    /// Guidance parameters flown.
    pub params: GuidanceParams,
    /// The controller's h, gravity and gains flown (the guidance assumed the same).
    pub gains: ControlGains,
    /// Who answered the ticks: `cpu`, `gpu`, or `mixed` (a GPU that fell back to the CPU).
    pub backend: String,
    /// Wall-clock time of the whole Monte Carlo \[s\].
    pub wall_s: f64,
    /// The program that flew the runs (package version and a digest of the executable).
    pub code_version: String,
    /// Which runs: absent for all of them, else shard K/N (the runs i with i mod N = K).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// The modes in the order given.
    pub mode_order: Vec<String>,
    /// Per mode, in that order.
    pub modes: OrderedMap<ModeStats>,
}

/// What a Monte Carlo returns.
#[derive(Clone, Debug)]
pub struct MonteCarlo {
    /// The table.
    pub table: Table,
    /// Every run, modes in the config's order, seeds ascending.
    pub runs: Vec<RunRecord>,
}

/// Progress after each finished run: (runs done, of, runs with a collision so far).
pub type Progress<'a> = &'a (dyn Fn(usize, usize, usize) + Sync);

/// Runs the Monte Carlo.
pub fn montecarlo(cfg: &MonteCarloConfig, progress: Progress) -> Result<MonteCarlo, SimError> {
    cfg.validate()?;
    let started = Instant::now();
    let total = cfg.run_indices().len() * cfg.modes.len();
    let collided_runs = std::sync::atomic::AtomicUsize::new(0);
    // Progress: a run finished, with or without a collision (failed runs count as done).
    let note = |collided: bool, n: usize| {
        let c = collided_runs
            .fetch_add(usize::from(collided), std::sync::atomic::Ordering::Relaxed)
            + usize::from(collided);
        progress(n, total, c);
    };
    let runs = fly(cfg, &note)?;
    Ok(MonteCarlo {
        table: table_of(cfg, &runs, started.elapsed().as_secs_f64()),
        runs,
    })
}

/// Every run of `cfg` (its shard's), modes in the config's order, seeds ascending; `note`
/// after each (whether it collided, runs finished so far).
pub(super) fn fly(
    cfg: &MonteCarloConfig,
    note: &(dyn Fn(bool, usize) + Sync),
) -> Result<Vec<RunRecord>, SimError> {
    create_mcap_dir(cfg)?;
    let indices = cfg.run_indices();
    let per_mode = indices.len();
    let summaries: Vec<Summary> = match cfg.backend {
        BackendKind::Cpu => {
            let results = run_parallel(
                per_mode * cfg.modes.len(),
                cfg.threads,
                |j| {
                    let c = cfg.sim_config(cfg.modes[j / per_mode], indices[j % per_mode])?;
                    if let Some(e) = empty_rotor_band(&c) {
                        // Refused before it flew: failed, the others go on.
                        return Ok(ClosedLoop::refused(&c, &e)?.finish());
                    }
                    run(&c).map(|mut out| {
                        settle_recording(&mut out, cfg.mcap);
                        out
                    })
                },
                |r, n| {
                    let collided = r.as_ref().is_ok_and(|out| {
                        out.summary.collisions > 0 && out.summary.failed.is_none()
                    });
                    note(collided, n);
                },
            );
            results
                .into_iter()
                .map(|r| r.map(|out| out.summary))
                .collect::<Result<_, _>>()?
        }
        BackendKind::Gpu | BackendKind::Auto => lockstep(cfg, note)?,
    };
    Ok(summaries
        .iter()
        .map(|s| RunRecord::of(s, cfg.samples))
        .collect())
}

/// The table of `runs` (those of `cfg`, in [`fly`]'s order) flown in `wall_s`.
pub(super) fn table_of(cfg: &MonteCarloConfig, runs: &[RunRecord], wall_s: f64) -> Table {
    let mut modes = OrderedMap::default();
    for m in &cfg.modes {
        let mine: Vec<RunRecord> = runs
            .iter()
            .filter(|r| r.mode == m.name())
            .cloned()
            .collect();
        modes.insert(m.name(), ModeStats::of(&mine));
    }
    Table {
        runs: cfg.runs,
        scenario: cfg.scenario.name.clone(),
        scenario_digest: digest(&cfg.scenario),
        seed: cfg.seed,
        samples: ResolvedSamplesDto::from(&cfg.run_samples(cfg.seed)),
        sample_seed: cfg.sample_seed,
        horizon_s: cfg.params.horizon,
        params: cfg.params.clone(),
        gains: cfg.gains.clone(),
        backend: answered_by(runs),
        wall_s,
        code_version: code_version(),
        shard: cfg.shard,
        mode_order: cfg.modes.iter().map(|m| m.name().to_owned()).collect(),
        modes,
    }
}

/// Which evaluator answered the ticks: `gpu`, `cpu`, or `mixed` (a GPU that fell back).
pub(super) fn answered_by(runs: &[RunRecord]) -> String {
    let ticks: u64 = runs.iter().map(|r| r.guidance_ticks).sum();
    let gpu: u64 = runs.iter().map(|r| r.gpu_ticks).sum();
    match gpu {
        0 => "cpu",
        g if g == ticks => "gpu",
        _ => "mixed",
    }
    .to_owned()
}

/// One run of the lockstep runner: its loop and its session (None when the session could not
/// open: the run failed at once).
struct Lane {
    cl: ClosedLoop,
    session: Option<HostedSession>,
}

/// Every run advanced together; each round's ticks evaluated in batches of [`LOCKSTEP_BATCH`]
/// by one evaluator (the GPU for `gpu`), every session step through the service's session host
/// (as the in-process transport and the HTTP handlers run them).
fn lockstep(
    cfg: &MonteCarloConfig,
    note: &(dyn Fn(bool, usize) + Sync),
) -> Result<Vec<Summary>, SimError> {
    use rayon::prelude::*;
    let mut evaluator =
        Evaluator::new(cfg.backend).map_err(|e| SimError::Backend(e.to_string()))?;
    let host = SessionHost::new();
    let indices = cfg.run_indices();
    let mut lanes = Vec::with_capacity(indices.len() * cfg.modes.len());
    for &mode in &cfg.modes {
        for &i in &indices {
            let c = cfg.sim_config(mode, i)?;
            if let Some(e) = empty_rotor_band(&c) {
                // Refused before it flew, as the CPU runner records it.
                lanes.push(Lane {
                    cl: ClosedLoop::refused(&c, &e)?,
                    session: None,
                });
                continue;
            }
            let mut cl = ClosedLoop::new(&c)?;
            let req = cl
                .session_request()
                .expect("the Monte Carlo flies guided modes");
            let session = match host.open(&req) {
                Ok((s, _)) => Some(s),
                Err(e) => {
                    // As `run` records a session that cannot open: the run fails, the rest go on.
                    cl.fail(FailureKind::Guidance, ClientError::from(e).to_string());
                    None
                }
            };
            lanes.push(Lane { cl, session });
        }
    }
    let mut finished = 0;
    let mut reported = vec![false; lanes.len()];
    loop {
        // Every live run to its next tick (or its end), in parallel.
        lanes.par_iter_mut().for_each(|l| {
            while !l.cl.done() && !l.cl.needs_tick() {
                l.cl.step();
            }
        });
        for (i, l) in lanes.iter().enumerate() {
            if l.cl.done() && !reported[i] {
                reported[i] = true;
                finished += 1;
                note(l.cl.collided(), finished);
            }
        }
        let due: Vec<usize> = (0..lanes.len())
            .filter(|&i| lanes[i].cl.needs_tick())
            .collect();
        if due.is_empty() {
            break;
        }
        for group in due.chunks(LOCKSTEP_BATCH) {
            // Begin every tick of the group (a refused tick fails its run, with the message the
            // in-process transport gives).
            let started = Instant::now();
            let mut items = Vec::with_capacity(group.len());
            let mut begun = Vec::with_capacity(group.len());
            for &i in group {
                let l = &mut lanes[i];
                let session = l.session.as_mut().expect("a ticking run has a session");
                match host.begin(session, &l.cl.tick_request()) {
                    Ok((item, pending)) => {
                        items.push(item);
                        begun.push((i, pending));
                    }
                    Err(e) => {
                        l.cl.fail(FailureKind::Guidance, ClientError::from(e).to_string())
                    }
                }
            }
            if items.is_empty() {
                continue;
            }
            // One backend call for the group, then every tick committed.
            let answers = evaluate(&mut evaluator, items);
            let answered: Vec<(usize, TickResponse)> = begun
                .into_iter()
                .zip(answers)
                .map(|((i, pending), answer)| {
                    let session = lanes[i]
                        .session
                        .as_mut()
                        .expect("a ticking run has a session");
                    (i, host.finish(session, pending, answer))
                })
                .collect();
            // Each run's tick time is its batch's latency (validation, the one backend call,
            // the commits): what a run waits for in lockstep.
            let us = started.elapsed().as_secs_f64() * 1e6;
            for (i, resp) in answered {
                lanes[i].cl.apply_tick(&resp, us);
            }
        }
    }
    Ok(lanes
        .into_iter()
        .map(|l| {
            let mut out = l.cl.finish();
            settle_recording(&mut out, cfg.mcap);
            out.summary
        })
        .collect())
}

/// Writes `table.json` (`table` as pretty JSON), `table.md` (`md`) and `runs.csv` (`runs`)
/// into `dir` (created if missing); the files written.
pub(super) fn write_tables<T: Serialize>(
    dir: &Path,
    table: &T,
    md: &str,
    runs: &[RunRecord],
) -> Result<Vec<PathBuf>, SimError> {
    let io = |path: &Path| {
        let p = path.display().to_string();
        move |source: std::io::Error| SimError::Io {
            path: p.clone(),
            source,
        }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut files = Vec::new();
    let path = dir.join("table.json");
    let json = serde_json::to_string_pretty(table).expect("a table serializes");
    std::fs::write(&path, json + "\n").map_err(io(&path))?;
    files.push(path);
    let path = dir.join("table.md");
    std::fs::write(&path, md).map_err(io(&path))?;
    files.push(path);
    let path = dir.join("runs.csv");
    let to_err = |e: csv::Error| SimError::Io {
        path: dir.join("runs.csv").display().to_string(),
        source: std::io::Error::other(e.to_string()),
    };
    let mut w = csv::Writer::from_path(&path).map_err(to_err)?;
    for r in runs {
        w.serialize(r).map_err(to_err)?;
    }
    w.flush().map_err(io(&path))?;
    files.push(path);
    Ok(files)
}

/// Writes `table.json`, `table.md`, `runs.csv` and the plots into `dir`; the files written.
pub fn write(dir: &Path, mc: &MonteCarlo) -> Result<Vec<PathBuf>, SimError> {
    let mut files = write_tables(dir, &mc.table, &markdown(&mc.table), &mc.runs)?;
    files.extend(super::mc_plots::draw_all(dir, mc)?);
    Ok(files)
}

/// The paper's Table 2 (its own scenario): CR, ACI, constraint rates.
pub const PAPER_TABLE_2: [(&str, f64, Option<f64>); 3] = [
    ("robust", 0.25, Some(2.16)),
    ("robust-no-thrust", 0.0, None),
    ("original-cco", 0.50, Some(1.74)),
];

/// A rate as a percentage, "—" when null (every run failed).
fn pct(x: Option<f64>) -> String {
    x.map_or("—".into(), |x| format!("{:.0} %", 100.0 * x))
}

/// A rate with its interval: `2 % [1, 7]`.
fn pct_ci(x: Option<f64>, ci: Option<[f64; 2]>) -> String {
    match (x, ci) {
        (Some(x), Some(ci)) => format!(
            "{:.0} % [{:.0}, {:.0}]",
            100.0 * x,
            100.0 * ci[0],
            100.0 * ci[1]
        ),
        _ => "—".into(),
    }
}

/// The columns one mode's row shares between `table.md` and the suite's.
pub(super) const ROW_HEADER: &str = "CR [95 % CI] | CR avoidable · trapped | CR > 5 cm | ACI | fallback ticks mean · longest p50 [s] | speed in V | rotors in F | failed | min clearance [m] | goal reached [95 % CI] | time to goal p50 [s]";

/// Columns of [`ROW_HEADER`].
pub(super) const ROW_COLUMNS: usize = 11;

/// One mode's cells under [`ROW_HEADER`].
pub(super) fn row_cells(m: &ModeStats) -> String {
    let fallback = match (m.fallback_ticks_mean, m.longest_fallback_s_p50) {
        (Some(mean), Some(p50)) => format!("{mean:.1} · {p50:.2}"),
        _ => "—".into(),
    };
    format!(
        "{} | {} · {} | {} | {} | {} | {} | {} | {} | {} | {} | {}",
        pct_ci(m.collision_rate, m.collision_rate_ci95),
        pct(m.collision_rate_avoidable),
        pct(m.collision_rate_trapped),
        pct(m.collision_rate_5cm),
        m.aci.map_or("—".into(), |a| format!("{a:.2}")),
        fallback,
        pct(m.velocity_ok_rate),
        pct(m.thrust_ok_rate),
        m.failed_runs,
        m.min_clearance_m.map_or("—".into(), |c| format!("{c:.2}")),
        pct_ci(m.goal_reached_rate, m.goal_reached_rate_ci95),
        m.time_to_goal_p50_s
            .map_or("—".into(), |x| format!("{x:.1}")),
    )
}

/// Which runs a table holds, for a title: `seeds 0–99`, or a shard's.
pub(super) fn seeds_label(runs: usize, seed: u64, shard: Option<Shard>) -> String {
    let last = seed + runs as u64 - 1;
    match shard {
        None => format!("seeds {seed}–{last}"),
        Some(s) => format!(
            "shard {s}: the seeds S + i of {seed}–{last} with i mod {} = {}",
            s.count, s.index
        ),
    }
}

/// The sample sets for a title: `` `default` (800 uniform + 400 local, 50 headings, bridge 8,
/// escalation 4×) ``.
pub(super) fn samples_label(s: &ResolvedSamplesDto, fixed: Option<u64>) -> String {
    format!(
        "samples `{}` ({} uniform + {} local, {} headings, bridge {}, escalation {}; {})",
        s.preset,
        s.velocity,
        s.local,
        s.heading,
        s.bridge,
        if s.escalate == 0 {
            "off".to_owned()
        } else {
            format!("{}×", s.escalate)
        },
        fixed.map_or("each run's own sample seed".into(), |k| format!(
            "sample seed {k} for every run"
        )),
    )
}

/// `table.md`: the table beside the paper's Table 2.
#[must_use]
pub fn markdown(t: &Table) -> String {
    let mut s = format!(
        "# Monte Carlo: {} runs per mode of `{}`, {}, {}, τ = {} s, backend {}\n\n",
        t.runs,
        t.scenario,
        seeds_label(t.runs, t.seed, t.shard),
        samples_label(&t.samples, t.sample_seed),
        t.horizon_s,
        t.backend,
    );
    s.push_str(&format!("| mode | {ROW_HEADER} | paper CR | paper ACI |\n"));
    s.push_str(&format!("|{}\n", " --- |".repeat(ROW_COLUMNS + 3)));
    for (name, m) in t.modes.iter() {
        let paper = PAPER_TABLE_2.iter().find(|p| p.0 == name);
        s.push_str(&format!(
            "| `{name}` | {} | {} | {} |\n",
            row_cells(m),
            paper.map_or("—".into(), |p| pct(Some(p.1))),
            paper
                .and_then(|p| p.2)
                .map_or("—".into(), |a| format!("{a:.2}")),
        ));
    }
    s.push_str("\nRates are over the runs that did not fail (— when every run failed). CR avoidable · trapped splits CR by the hindsight class of each collided run's first contact (avoidable: a target within the rotor band, from the start of the fallback stretch before the contact, clears the obstacles' true paths; trapped: none does). Fallback ticks are the ticks that certified nothing (`max_time_to_collision`, eq. (77), or the hold), the longest stretch of them per run in s. The paper's Table 2 is of its own scenario (robust and original CCO with constraints 100 %/100 % for robust): the figures to match are the ordering and the constraint rates.\n");
    s
}

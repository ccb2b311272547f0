//! One guidance tick: the bilevel choice (76)–(77) of target velocity and heading by sampling
//! (Algorithm 1), with the selection semantics of SPEC §2 so that the early-exit sequential
//! scan and an exhaustive evaluation of every pair pick the same pair:
//!
//! - velocity samples in ascending ‖v_pref − v‖, headings in ascending angular distance to the
//!   desired heading ψ̌, ties by index;
//! - the answer is the first velocity outside CCO_b^τ that has a feasible heading, with its first
//!   feasible heading (`collision_free`);
//! - else the velocity with the largest t_col that has a feasible heading, ties to the lower
//!   cost (`max_time_to_collision`, (77));
//! - else no pair is feasible (`no_feasible_sample`) and the answer is the **hold** fallback,
//!   which asks the least of the rotors: the previous target if one is known, else the current
//!   reference velocity and heading (a brake to v* = 0 from cruise is itself a thrust-infeasible
//!   step).
//!
//! The chosen heading sample is unwrapped to the representative nearest the current heading
//! command before it is used (in the thrust test too): the filter is linear in ψ.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::cco::{CcoTables, Obstacle};
use super::params::{GuidanceParams, Mode};
use super::prediction::{GridTables, Prediction};
use super::preferred::{preferred_velocity, unwrap_near};
use super::samples::{CostOrder, Escalation, heading_order};
use super::thrust::{
    ColumnScratch, HeadingColumns, HeadingStep, ThrustTables, VelocitySteps, heading_steps,
    pair_feasible_counted, step_feasible_columns,
};
use crate::control::ControlGains;
use crate::error::ParamError;
use crate::math::filter::ReferenceState;
use crate::model::vehicle::Vehicle;

/// How a tick ended. Which [`Solution`] fields are meaningful in each:
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// A sample outside the CCO with a feasible heading was found; `time_to_collision` is None.
    CollisionFree,
    /// Every sample with a feasible heading is inside the CCO; the target maximizes t_col,
    /// given in `time_to_collision`.
    MaxTimeToCollision,
    /// No (velocity, heading) pair passed the thrust test; the target is the hold fallback.
    NoFeasibleSample,
}

impl Outcome {
    /// The JSON name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::CollisionFree => "collision_free",
            Self::MaxTimeToCollision => "max_time_to_collision",
            Self::NoFeasibleSample => "no_feasible_sample",
        }
    }
}

/// A target for the reference filters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// v* [m/s], reference frame.
    pub velocity_r: Vector3<f64>,
    /// ψ* \[rad\] (unwrapped near the heading command).
    pub heading: f64,
}

/// One tick's problem.
#[derive(Clone, Copy, Debug)]
pub struct Problem<'a> {
    /// Filter state at the tick: (r̄ … r̄^(h+1)), (ψ̄ … ψ̄^(h−1)).
    pub reference: &'a ReferenceState,
    /// Desired position ř \[m\].
    pub goal_r: Vector3<f64>,
    /// Desired heading ψ̌ \[rad\].
    pub desired_heading: f64,
    /// Obstacles seen at the tick.
    pub obstacles: &'a [Obstacle],
    /// Velocity samples [m/s] (v_pref is appended by the solver).
    pub velocity_samples: &'a [Vector3<f64>],
    /// Heading samples \[rad\].
    pub heading_samples: &'a [f64],
    /// What the hold fallback holds, when known.
    pub previous_target: Option<Target>,
    /// What the tick adds to its samples when they certify nothing (adaptive escalation).
    pub escalation: Option<Escalation>,
}

/// A tick's problem, owned (a validated request, or a recorded tick to replay on another
/// backend).
#[derive(Clone, Debug, PartialEq)]
pub struct OwnedProblem {
    /// Filter state at the tick.
    pub reference: ReferenceState,
    /// ř \[m\].
    pub goal_r: Vector3<f64>,
    /// ψ̌ \[rad\].
    pub desired_heading: f64,
    /// Obstacles with their acceleration bounds.
    pub obstacles: Vec<Obstacle>,
    /// Velocity samples (without v_pref).
    pub velocity_samples: Vec<Vector3<f64>>,
    /// Heading samples.
    pub heading_samples: Vec<f64>,
    /// The held target.
    pub previous_target: Option<Target>,
    /// The tick's escalation.
    pub escalation: Option<Escalation>,
}

impl From<&Problem<'_>> for OwnedProblem {
    /// A copy of the problem that owns its data (for recording ticks).
    fn from(p: &Problem<'_>) -> Self {
        Self {
            reference: p.reference.clone(),
            goal_r: p.goal_r,
            desired_heading: p.desired_heading,
            obstacles: p.obstacles.to_vec(),
            velocity_samples: p.velocity_samples.to_vec(),
            heading_samples: p.heading_samples.to_vec(),
            previous_target: p.previous_target,
            escalation: p.escalation,
        }
    }
}

impl OwnedProblem {
    /// The problem, borrowed.
    #[must_use]
    pub fn problem(&self) -> Problem<'_> {
        Problem {
            reference: &self.reference,
            goal_r: self.goal_r,
            desired_heading: self.desired_heading,
            obstacles: &self.obstacles,
            velocity_samples: &self.velocity_samples,
            heading_samples: &self.heading_samples,
            previous_target: self.previous_target,
            escalation: self.escalation,
        }
    }
}

/// Per-sample results of an exhaustive evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// The velocity samples, v_pref last [m/s].
    pub velocity_samples: Vec<Vector3<f64>>,
    /// Whether each velocity sample is in CCO_b^τ.
    pub in_cco: Vec<bool>,
    /// t_col per velocity sample \[s\], None when outside.
    pub t_col: Vec<Option<f64>>,
    /// First feasible heading (index into the heading samples) in heading cost order.
    pub first_feasible_heading: Vec<Option<usize>>,
    /// Number of feasible (velocity, heading) pairs.
    pub feasible_pairs: usize,
    /// The evaluation's thrust work.
    pub work: Work,
}

impl Evaluation {
    /// The per-sample results of the tick's samples (`in_cco` follows from `t_col`).
    pub(super) fn new(
        velocity_samples: &[Vector3<f64>],
        t_col: Vec<Option<f64>>,
        first_feasible_heading: Vec<Option<usize>>,
        feasible_pairs: usize,
        work: Work,
    ) -> Self {
        Self {
            velocity_samples: velocity_samples.to_vec(),
            in_cco: t_col.iter().map(Option::is_some).collect(),
            t_col,
            first_feasible_heading,
            feasible_pairs,
            work,
        }
    }
}

/// Sample counts of a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// Velocity samples, v_pref included.
    pub velocity_samples: usize,
    /// Heading samples.
    pub heading_samples: usize,
    /// Velocity samples outside the CCO; None when the early-exit scan did not evaluate all.
    pub outside_cco: Option<usize>,
    /// Feasible (velocity, heading) pairs; None when the early-exit scan did not evaluate all.
    pub feasible_pairs: Option<usize>,
    /// (velocity, heading) pairs whose thrust test began ([`Work::pairs_evaluated`]); reported
    /// with the per-sample results (diagnostics), None otherwise (SPEC §5 *Work counters*).
    pub pairs_evaluated: Option<u64>,
    /// Grid steps of the thrust test run ([`Work::pair_steps`]); with the per-sample results
    /// only, as `pairs_evaluated`.
    pub pair_steps: Option<u64>,
}

/// The work a tick's thrust tests did, counted the same way on every path (SPEC §5 *Work
/// counters*): time is noisy, work is not.
///
/// - `pairs_evaluated`: (velocity, heading) pairs whose thrust test began (its grid step 0 was
///   evaluated);
/// - `pair_steps`: (pair, grid step) evaluations of eq. (72), the failing step included; a step
///   with no attitude command counts as evaluated (and failed).
///
/// A mode without the thrust test, or tightened bounds that no pair can meet, does no thrust
/// work. Vector lanes a kernel computes for pairs already decided are not counted: the counters
/// count pair-steps evaluated, not arithmetic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Work {
    /// Pairs whose thrust test began.
    pub pairs_evaluated: u64,
    /// (pair, grid step) evaluations.
    pub pair_steps: u64,
}

impl std::ops::AddAssign for Work {
    fn add_assign(&mut self, o: Self) {
        self.pairs_evaluated += o.pairs_evaluated;
        self.pair_steps += o.pair_steps;
    }
}

/// The answer of a tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// The target (v*, ψ*).
    pub target: Target,
    /// How the tick ended.
    pub outcome: Outcome,
    /// t_col of the chosen velocity for `max_time_to_collision` \[s\].
    pub time_to_collision: Option<f64>,
    /// v_pref of (76) [m/s].
    pub preferred_velocity: Vector3<f64>,
    /// Index of the chosen velocity sample (v_pref is the last) and heading sample.
    pub chosen: Option<(usize, usize)>,
    /// Sample counts.
    pub counts: Counts,
    /// Per-sample results when the tick was evaluated exhaustively.
    pub evaluation: Option<Evaluation>,
    /// The thrust tests' work (always counted; reported in `counts` with the per-sample
    /// results).
    pub work: Work,
    /// Wall time of the tick \[µs\].
    pub elapsed_us: f64,
    /// Whether the tick's samples certified nothing and it was solved again with its
    /// escalation ([`Problem::escalation`]); the answer is the escalated one.
    pub escalated: bool,
}

/// What a guidance needs that does not change from tick to tick: mode, parameters, the grid
/// and the thrust test's tables for one vehicle. Built once per (vehicle, parameters, grid
/// step) and shared (`Arc`) by every session and request that flies them.
#[derive(Clone, Debug)]
pub struct GuidanceTables {
    pub(super) mode: Mode,
    pub(super) params: GuidanceParams,
    pub(super) gains: ControlGains,
    pub(super) rho_b: f64,
    pub(super) mass: f64,
    pub(super) grid: GridTables,
    pub(super) thrust: ThrustTables,
}

impl GuidanceTables {
    /// The tables for `vehicle` in `mode` with `params`, the gains of the controller that flies
    /// the targets (`gains`: the filters' order h, g and the K1, K2, K̄3 of the thrust test's
    /// tightening) and grid step `time_step` \[s\].
    pub fn new(
        mode: Mode,
        params: GuidanceParams,
        gains: &ControlGains,
        vehicle: &Vehicle,
        time_step: f64,
    ) -> Result<Arc<Self>, ParamError> {
        let grid = GridTables::new(&params, gains, time_step)?;
        let thrust = ThrustTables::new(vehicle, &params, gains);
        Ok(Arc::new(Self {
            mode,
            gains: gains.clone(),
            rho_b: vehicle.radius(),
            mass: vehicle.mass(),
            grid,
            thrust,
            params,
        }))
    }

    /// The mode.
    #[must_use]
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &GuidanceParams {
        &self.params
    }

    /// The controller gains the tables were built for.
    #[must_use]
    pub fn gains(&self) -> &ControlGains {
        &self.gains
    }

    /// The vehicle's radius ρ_b \[m\].
    #[must_use]
    pub fn vehicle_radius(&self) -> f64 {
        self.rho_b
    }

    /// The vehicle's mass m \[kg\].
    #[must_use]
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// The grid step Δ \[s\].
    #[must_use]
    pub fn time_step(&self) -> f64 {
        self.grid.step
    }
}

/// The guidance for one vehicle, mode and parameter set: the shared [`GuidanceTables`] and
/// this guidance's own per-tick scratch space (prediction, CCO tables, samples, heading
/// tables), kept between ticks.
#[derive(Clone, Debug)]
pub struct Guidance {
    pub(super) tables: Arc<GuidanceTables>,
    pub(super) pred: Prediction,
    pub(super) cco: CcoTables,
    pub(super) samples: Vec<Vector3<f64>>,
    headings_unwrapped: Vec<f64>,
    pub(super) heading_tables: Vec<Vec<HeadingStep>>,
    /// What the heading tables were built from: the heading samples, then the reference's
    /// heading rows (the grid is the shared tables', fixed). Equal inputs give equal tables, so
    /// a tick with the same key reuses them (a vehicle holding its heading).
    heading_key: Vec<f64>,
    /// Identifies the content of the heading tables (a fresh value each time they are rebuilt;
    /// clones share it): the GPU path skips re-uploading rows it holds already.
    pub(super) heading_generation: u64,
    steps: VelocitySteps,
    /// The cost order's buffers (SPEC §2), for the CPU's scans and the GPU's upload alike.
    pub(super) cost: CostOrder,
    /// The GPU path's f32 rows of this guidance's tick (kept: no allocation per tick).
    pub(super) gpu: super::backend::GpuScratch,
}

/// A fresh [`Guidance::heading_generation`].
fn next_heading_generation() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

impl Guidance {
    /// A guidance for `vehicle` in `mode` with `params`, the controller's `gains` and grid step
    /// `time_step` \[s\] (see [`GuidanceTables::new`]).
    pub fn new(
        mode: Mode,
        params: GuidanceParams,
        gains: &ControlGains,
        vehicle: &Vehicle,
        time_step: f64,
    ) -> Result<Self, ParamError> {
        Ok(Self::from_tables(GuidanceTables::new(
            mode, params, gains, vehicle, time_step,
        )?))
    }

    /// A guidance over shared tables, with empty scratch space.
    #[must_use]
    pub fn from_tables(tables: Arc<GuidanceTables>) -> Self {
        Self {
            tables,
            pred: Prediction::default(),
            cco: CcoTables::default(),
            samples: Vec::new(),
            headings_unwrapped: Vec::new(),
            heading_tables: Vec::new(),
            heading_key: Vec::new(),
            heading_generation: 0,
            steps: VelocitySteps::default(),
            cost: CostOrder::default(),
            gpu: super::backend::GpuScratch::default(),
        }
    }

    /// The shared tables.
    #[must_use]
    pub fn tables(&self) -> &Arc<GuidanceTables> {
        &self.tables
    }

    /// The mode.
    #[must_use]
    pub fn mode(&self) -> Mode {
        self.tables.mode
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &GuidanceParams {
        &self.tables.params
    }

    /// The grid tables.
    #[must_use]
    pub fn grid(&self) -> &GridTables {
        &self.tables.grid
    }

    /// The thrust test's tables.
    #[must_use]
    pub fn thrust_tables(&self) -> &ThrustTables {
        &self.tables.thrust
    }

    /// The last tick's prediction.
    #[must_use]
    pub fn prediction(&self) -> &Prediction {
        &self.pred
    }

    /// The last tick's CCO tables.
    #[must_use]
    pub fn cco_tables(&self) -> &CcoTables {
        &self.cco
    }

    /// The last tick's heading table of heading sample `j`.
    #[must_use]
    pub fn heading_table(&self, j: usize) -> &[HeadingStep] {
        &self.heading_tables[j]
    }

    /// v_pref of (76) for the reference `reference` and goal `goal_r` \[m\] in this mode.
    #[must_use]
    pub fn preferred_velocity(
        &self,
        reference: &ReferenceState,
        goal_r: &Vector3<f64>,
    ) -> Vector3<f64> {
        preferred_velocity(
            &reference.position[0],
            goal_r,
            self.tables.params.speed_limit(self.tables.mode),
            self.tables.params.k_pref,
        )
    }

    /// Prepares the tick: prediction, CCO tables, v_pref, samples and heading tables.
    pub(super) fn prepare(&mut self, p: &Problem) -> Vector3<f64> {
        let mode = self.tables.mode;
        self.pred.compute(&self.tables.grid, p.reference);
        let eps_r = if mode.tightens() {
            self.tables.params.epsilon_r
        } else {
            0.0
        };

        let v_pref = self.preferred_velocity(p.reference, &p.goal_r);
        self.samples.clear();
        self.samples.extend_from_slice(p.velocity_samples);
        self.samples.push(v_pref);
        let speed_max = self.samples.iter().map(|v| v.norm()).fold(0.0, f64::max);
        self.cco.build(
            &self.tables.grid,
            &self.pred,
            p.obstacles,
            self.tables.rho_b,
            eps_r,
            mode.uses_acceleration_bounds(),
            speed_max,
            self.tables.params.fallback.substeps(),
        );
        let psi_cmd = p.reference.heading[0];
        self.headings_unwrapped.clear();
        self.headings_unwrapped
            .extend(p.heading_samples.iter().map(|&h| unwrap_near(h, psi_cmd)));
        if mode.checks_thrust() {
            let n_h = p.heading_samples.len();
            // Bit for bit (−0 and +0 differ), so that a reused table is the one a rebuild
            // would give.
            let key = p.heading_samples.iter().chain(&p.reference.heading);
            let same = self.heading_generation != 0
                && self.heading_key.len() == n_h + p.reference.heading.len()
                && self
                    .heading_key
                    .iter()
                    .zip(key)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
            if !same {
                self.heading_tables.resize_with(n_h, Vec::new);
                for (table, &psi) in self.heading_tables.iter_mut().zip(&self.headings_unwrapped) {
                    heading_steps(&self.pred, psi, table);
                }
                self.heading_key.clear();
                self.heading_key.extend_from_slice(p.heading_samples);
                self.heading_key.extend_from_slice(&p.reference.heading);
                self.heading_generation = next_heading_generation();
            }
        }
        v_pref
    }

    /// Solves one tick: Algorithm 1 with early exit, or, with `exhaustive`, every pair evaluated
    /// (the same selection; the per-sample results are returned in `evaluation`). A tick whose
    /// samples certify nothing and that carries an escalation is solved again over its samples
    /// and the escalation's ([`escalate`]).
    pub fn solve(&mut self, p: &Problem, exhaustive: bool) -> Solution {
        let first = self.solve_once(p, exhaustive);
        escalate(first, p, |q| self.solve_once(q, exhaustive))
    }

    /// [`Self::solve`] without the escalation.
    fn solve_once(&mut self, p: &Problem, exhaustive: bool) -> Solution {
        let started = Instant::now();
        let v_pref = self.prepare(p);
        let order_h = heading_order(p.heading_samples, p.desired_heading);
        let (choice, evaluation, work) = if exhaustive {
            let eval = self.evaluate_all(&order_h);
            (self.select_from(&v_pref, &eval), Some(eval), None)
        } else {
            let (choice, work) = self.scan(&v_pref, &order_h);
            (choice, None, Some(work))
        };
        self.solution(p, v_pref, choice, evaluation, work, started)
    }

    /// The selection of SPEC §2 over an evaluation of this tick's samples.
    pub(super) fn select_from(
        &self,
        v_pref: &Vector3<f64>,
        eval: &Evaluation,
    ) -> Option<(usize, usize, Option<f64>)> {
        let cost: Vec<f64> = self.samples.iter().map(|v| (v_pref - v).norm()).collect();
        select(&cost, &eval.t_col, &eval.first_feasible_heading)
    }

    /// The solution of a tick from the selection's choice; `work` is the early exit's (an
    /// evaluation carries its own).
    pub(super) fn solution(
        &self,
        p: &Problem,
        v_pref: Vector3<f64>,
        choice: Option<(usize, usize, Option<f64>)>,
        evaluation: Option<Evaluation>,
        work: Option<Work>,
        started: Instant,
    ) -> Solution {
        let counts = Counts {
            velocity_samples: self.samples.len(),
            heading_samples: p.heading_samples.len(),
            outside_cco: evaluation
                .as_ref()
                .map(|e| e.in_cco.iter().filter(|&&c| !c).count()),
            feasible_pairs: evaluation.as_ref().map(|e| e.feasible_pairs),
            pairs_evaluated: evaluation.as_ref().map(|e| e.work.pairs_evaluated),
            pair_steps: evaluation.as_ref().map(|e| e.work.pair_steps),
        };
        let work = work
            .or(evaluation.as_ref().map(|e| e.work))
            .unwrap_or_default();
        let (target, outcome, time_to_collision, chosen) = match choice {
            Some((vi, hj, t_col)) => (
                Target {
                    velocity_r: self.samples[vi],
                    heading: self.headings_unwrapped[hj],
                },
                if t_col.is_some() {
                    Outcome::MaxTimeToCollision
                } else {
                    Outcome::CollisionFree
                },
                t_col,
                Some((vi, hj)),
            ),
            None => (
                p.previous_target.map_or(
                    Target {
                        velocity_r: p.reference.position[1],
                        heading: p.reference.heading[0],
                    },
                    |t| Target {
                        velocity_r: t.velocity_r,
                        heading: unwrap_near(t.heading, p.reference.heading[0]),
                    },
                ),
                Outcome::NoFeasibleSample,
                None,
                None,
            ),
        };
        Solution {
            target,
            outcome,
            time_to_collision,
            preferred_velocity: v_pref,
            chosen,
            counts,
            evaluation,
            work,
            elapsed_us: started.elapsed().as_secs_f64() * 1e6,
            escalated: false,
        }
    }

    /// Algorithm 1: the scan in cost order with early exit. A sample inside the CCO whose t_col
    /// cannot beat the best fallback so far is skipped without its thrust scan (a tie goes to
    /// the lower cost, which was seen first), which leaves the answer unchanged. From
    /// [`PARALLEL_SCAN_PAIRS`] pairs the scan runs over every core ([`Self::scan_parallel`]).
    fn scan(&mut self, v_pref: &Vector3<f64>, order_h: &[usize]) -> (Choice, Work) {
        // The cost order of SPEC §2 (cost, then index), in the kept buffers.
        let mut cost = std::mem::take(&mut self.cost);
        let order_v = cost.sort(&self.samples, v_pref);
        let out = if self.samples.len() * order_h.len().max(1) >= PARALLEL_SCAN_PAIRS {
            self.scan_parallel(order_v, order_h)
        } else {
            self.scan_sequential(order_v, order_h)
        };
        self.cost = cost;
        out
    }

    /// [`Self::scan`] on this thread, over the samples in cost order (`order_v`: (cost bits,
    /// index)).
    fn scan_sequential(&mut self, order_v: &[(u64, u32)], order_h: &[usize]) -> (Choice, Work) {
        let mut best: Option<(usize, usize, f64)> = None;
        let mut work = Work::default();
        for &(_, vi) in order_v {
            let vi = vi as usize;
            let v = self.samples[vi];
            let t_col = self.cco.time_to_collision(&v);
            if let (Some(t), Some((_, _, bt))) = (t_col, best)
                && t <= bt
            {
                continue;
            }
            let Some(hj) = first_feasible_heading(
                &self.tables,
                &self.pred,
                &mut self.steps,
                &self.heading_tables,
                &v,
                order_h,
                &mut work,
            ) else {
                continue;
            };
            match t_col {
                None => return (Some((vi, hj, None)), work),
                Some(t) => best = Some((vi, hj, t)),
            }
        }
        (best.map(|(vi, hj, t)| (vi, hj, Some(t))), work)
    }

    /// [`Self::scan`] over every core: the samples in cost order, in chunks that double from
    /// [`FIRST_CHUNK`]; each chunk's samples are tested in parallel (the CCO test, then the
    /// thrust test as the exhaustive evaluation runs it, [`Self::feasible_headings`], stopping
    /// at the first feasible heading, unless the sample's t_col cannot beat the best fallback
    /// found before the chunk), then taken in order exactly as the sequential scan takes them. The answer is the
    /// same; the early exit comes after the first chunk that holds a collision-free pair, and
    /// when none does (every sample inside the CCO) the work is spread over every core instead
    /// of running on one.
    fn scan_parallel(&self, order_v: &[(u64, u32)], order_h: &[usize]) -> (Choice, Work) {
        use rayon::prelude::*;
        let columns = self.step_0_columns(order_h);
        let mut best: Option<(usize, usize, f64)> = None;
        let mut work = Work::default();
        let (mut start, mut len) = (0, FIRST_CHUNK);
        while start < order_v.len() {
            let chunk = &order_v[start..(start + len).min(order_v.len())];
            let beat = best.map(|b| b.2);
            let tested: Vec<(Option<f64>, Option<usize>, Work)> = chunk
                .par_iter()
                .map_init(
                    || (VelocitySteps::default(), ColumnScratch::default()),
                    |scratch, &(_, vi)| {
                        let v = self.samples[vi as usize];
                        let t_col = self.cco.time_to_collision(&v);
                        if let (Some(t), Some(bt)) = (t_col, beat)
                            && t <= bt
                        {
                            return (t_col, None, Work::default());
                        }
                        let (h, _, w) =
                            self.feasible_headings(&columns, scratch, &v, order_h, false);
                        (t_col, h, w)
                    },
                )
                .collect();
            // Every sample of the chunk was tested: its work counts, answer or not.
            for (_, _, w) in &tested {
                work += *w;
            }
            for (&(_, vi), (t_col, h, _)) in chunk.iter().zip(tested) {
                let vi = vi as usize;
                if let (Some(t), Some((_, _, bt))) = (t_col, best)
                    && t <= bt
                {
                    continue;
                }
                let Some(hj) = h else { continue };
                match t_col {
                    None => return (Some((vi, hj, None)), work),
                    Some(t) => best = Some((vi, hj, t)),
                }
            }
            start += chunk.len();
            len *= 2;
        }
        (best.map(|(vi, hj, t)| (vi, hj, Some(t))), work)
    }

    /// Grid step 0 of every heading (in `order_h`) as columns, for [`step_feasible_columns`]
    /// (empty when the mode has no thrust test or no pair can be feasible).
    fn step_0_columns(&self, order_h: &[usize]) -> HeadingColumns {
        let possible = self.tables.mode.checks_thrust() && !self.tables.thrust.impossible();
        if possible && !self.tables.grid.delta.is_empty() {
            HeadingColumns::at_step(&self.heading_tables, order_h, 0)
        } else {
            HeadingColumns::default()
        }
    }

    /// The thrust test of velocity sample `v` against the headings in `order_h`: grid step 0
    /// of every heading at once ([`step_feasible_columns`], vectorized across headings; most
    /// pairs fail there, where the snap and ψ̈ jump), then the remaining steps of the pairs that
    /// passed, in heading cost order. Returns the first feasible heading, with `all` the
    /// number of feasible pairs (without `all` the scan stops at the first feasible heading and
    /// the count is 0 or 1), and the work.
    fn feasible_headings(
        &self,
        columns: &HeadingColumns,
        (steps, scratch): &mut (VelocitySteps, ColumnScratch),
        v: &Vector3<f64>,
        order_h: &[usize],
        all: bool,
    ) -> (Option<usize>, usize, Work) {
        if !self.tables.mode.checks_thrust() {
            return (order_h.first().copied(), order_h.len(), Work::default());
        }
        if self.tables.thrust.impossible() || order_h.is_empty() {
            return (None, 0, Work::default());
        }
        // Grid step 0 of every heading.
        let n_h = order_h.len() as u64;
        let mut work = Work {
            pairs_evaluated: n_h,
            pair_steps: n_h,
        };
        steps.reset(v);
        let Some(s0) = steps.get(&self.tables.thrust, &self.pred, 0) else {
            return (None, 0, work);
        };
        let at_0 = step_feasible_columns(&self.tables.thrust, &s0, columns, scratch);
        let mut best: Option<usize> = None;
        let mut count = 0;
        for (rank, &j) in order_h.iter().enumerate() {
            if !at_0[rank] {
                continue;
            }
            let (ok, evaluated) = pair_feasible_counted(
                &self.tables.thrust,
                &self.pred,
                steps,
                &self.heading_tables[j],
                1,
            );
            work.pair_steps += evaluated;
            if ok {
                count += 1;
                best.get_or_insert(rank);
                if !all {
                    break;
                }
            }
        }
        (best.map(|r| order_h[r]), count, work)
    }

    /// Every sample's CCO membership and every pair's feasibility: per velocity sample, grid
    /// step 0 of every heading at once ([`step_feasible_columns`], vectorized across headings;
    /// most pairs fail there, where the snap and ψ̈ jump), then the remaining steps of the pairs
    /// that passed.
    fn evaluate_all(&mut self, order_h: &[usize]) -> Evaluation {
        use rayon::prelude::*;
        let mut seq_scratch = (std::mem::take(&mut self.steps), ColumnScratch::default());
        let columns = self.step_0_columns(order_h);
        // One velocity sample: (t_col, first feasible heading, feasible pairs, work).
        let one = |scratch: &mut (VelocitySteps, ColumnScratch),
                   v: &Vector3<f64>|
         -> (Option<f64>, Option<usize>, usize, Work) {
            let t = self.cco.time_to_collision(v);
            let (first, count, work) = self.feasible_headings(&columns, scratch, v, order_h, true);
            (t, first, count, work)
        };
        let results: Vec<(Option<f64>, Option<usize>, usize, Work)> =
            if self.samples.len() * order_h.len().max(1) >= PARALLEL_PAIRS {
                self.samples
                    .par_iter()
                    .map_init(
                        || (VelocitySteps::default(), ColumnScratch::default()),
                        |scratch, v| one(scratch, v),
                    )
                    .collect()
            } else {
                self.samples
                    .iter()
                    .map(|v| one(&mut seq_scratch, v))
                    .collect()
            };
        self.steps = seq_scratch.0;
        Evaluation::new(
            &self.samples,
            results.iter().map(|r| r.0).collect(),
            results.iter().map(|r| r.1).collect(),
            results.iter().map(|r| r.2).sum(),
            results.iter().fold(Work::default(), |mut w, r| {
                w += r.3;
                w
            }),
        )
    }
}

/// Whether `first`, the answer over a tick's own samples, calls for the tick's escalation:
/// nothing certified (the fallback of (77) or hold) and an escalation to draw.
#[must_use]
pub fn needs_escalation(first: &Solution, p: &Problem) -> bool {
    first.outcome != Outcome::CollisionFree
        && p.escalation.is_some_and(|e| e.velocity + e.local > 0)
}

/// Adaptive escalation: when `first` (the answer over `p`'s own samples) certifies nothing,
/// `solve` answers the problem again over `p`'s samples followed by its escalation's
/// ([`Escalation::draw`]), and that answer is the tick's (`escalated`, with both solves' work
/// and time). The escalated set holds the first one, so its fallback t_col is never smaller
/// and a collision-free sample it finds is taken. Else `first` is the answer.
pub fn escalate(
    first: Solution,
    p: &Problem,
    solve: impl FnOnce(&Problem) -> Solution,
) -> Solution {
    if !needs_escalation(&first, p) {
        return first;
    }
    let mut samples = p.velocity_samples.to_vec();
    if let Some(e) = &p.escalation {
        e.draw(&mut samples);
    }
    let wider = Problem {
        velocity_samples: &samples,
        escalation: None,
        ..*p
    };
    let mut s = solve(&wider);
    merge_escalated(&mut s, &first);
    s
}

/// The escalated answer `s` carries the first solve's work and time too.
pub(super) fn merge_escalated(s: &mut Solution, first: &Solution) {
    s.escalated = true;
    s.work += first.work;
    s.elapsed_us += first.elapsed_us;
}

/// A selection: (velocity index, heading index, t_col for `max_time_to_collision`).
pub(super) type Choice = Option<(usize, usize, Option<f64>)>;

/// Pairs from which the exhaustive CPU evaluation spreads the velocity samples over every core
/// (rayon); below it one thread answers (the same results either way: each sample is
/// evaluated alone).
pub const PARALLEL_PAIRS: usize = 50_000;

/// Pairs from which the early-exit scan runs over every core. Lower than this the parallel
/// scan's fixed costs (when this was measured, also a parallel sort: now both scans share
/// [`CostOrder`](super::samples::CostOrder); a first chunk of [`FIRST_CHUNK`] samples tested
/// in full; waking the pool) outweigh what it saves on the ticks that exit early: on
/// `paper-mc` with the `default` preset (1 010 × 59 = 59 590 pairs), the sequential scan's
/// tick p50 was 226–363 µs against 522–812 µs for the parallel one (seeds 3, 4, two runs
/// each).
pub const PARALLEL_SCAN_PAIRS: usize = 200_000;

/// Samples in the first chunk of the parallel early-exit scan (the chunks double after it):
/// small, so that a tick whose answer lies among the cheapest samples exits after little work.
pub const FIRST_CHUNK: usize = 64;

/// First feasible heading (in `order_h`) of velocity sample `v`, the thrust test scanned
/// heading by heading (each pair stops at its first violated step); its work is added to
/// `work`.
fn first_feasible_heading(
    tables: &GuidanceTables,
    pred: &Prediction,
    steps: &mut VelocitySteps,
    heading_tables: &[Vec<HeadingStep>],
    v: &Vector3<f64>,
    order_h: &[usize],
    work: &mut Work,
) -> Option<usize> {
    if !tables.mode.checks_thrust() {
        return order_h.first().copied();
    }
    if tables.thrust.impossible() {
        return None;
    }
    steps.reset(v);
    order_h.iter().copied().find(|&j| {
        let (ok, evaluated) =
            pair_feasible_counted(&tables.thrust, pred, steps, &heading_tables[j], 0);
        work.pairs_evaluated += 1;
        work.pair_steps += evaluated;
        ok
    })
}

/// The selection of SPEC §2 from per-sample results (what the exhaustive and GPU paths do after
/// evaluating everything): `(velocity index, heading index, t_col)`. `cost` is each sample's
/// ‖v_pref − v‖; the cost order of SPEC §2 (ascending cost, ties by index) is the lexicographic
/// order of (cost, index), so the choice is a minimum over the samples and needs no sort: the
/// cheapest sample outside the CCO with a feasible heading, else the largest t_col among those
/// with one (ties: the cheaper) — exactly the first of the ordered scan.
#[must_use]
pub fn select(
    cost: &[f64],
    t_col: &[Option<f64>],
    first_feasible_heading: &[Option<usize>],
) -> Option<(usize, usize, Option<f64>)> {
    // Key order: outside the CCO before inside; inside, larger t_col first; then cost, index.
    let better = |a: (usize, Option<f64>), b: (usize, Option<f64>)| -> bool {
        match (a.1, b.1) {
            (None, Some(_)) => true,
            (Some(_), None) => false,
            (Some(ta), Some(tb)) if ta != tb => ta > tb,
            _ => cost[a.0].total_cmp(&cost[b.0]).then(a.0.cmp(&b.0)).is_lt(),
        }
    };
    let mut best: Option<(usize, usize, Option<f64>)> = None;
    for (vi, (t, h)) in t_col.iter().zip(first_feasible_heading).enumerate() {
        let Some(hj) = *h else { continue };
        if best.is_none_or(|(bv, _, bt)| better((vi, *t), (bv, bt))) {
            best = Some((vi, hj, *t));
        }
    }
    best
}

/// One tick of a batch: the guidance that solves it, its problem, and whether every pair must
/// be evaluated (per-sample results, diagnostics).
#[derive(Debug)]
pub struct EvalJob<'a> {
    /// The guidance (its scratch space is used).
    pub guidance: &'a mut Guidance,
    /// The tick's problem.
    pub problem: Problem<'a>,
    /// Evaluate every pair (else the early-exit scan).
    pub exhaustive: bool,
}

/// The CPU twin of [`solve_gpu_batch`](super::backend::solve_gpu_batch): every tick of the
/// batch solved on the CPU (the ticks spread over every core), early exit or exhaustive as each
/// job asks ([`Guidance::solve`]).
pub fn solve_batch(jobs: &mut [EvalJob<'_>]) -> Vec<Solution> {
    use rayon::prelude::*;
    if let [j] = jobs {
        return vec![j.guidance.solve(&j.problem, j.exhaustive)];
    }
    jobs.par_iter_mut()
        .map(|j| j.guidance.solve(&j.problem, j.exhaustive))
        .collect()
}

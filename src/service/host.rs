//! The one session host: the guidance tables cache and every step of a session's life, written
//! once for the three callers that run sessions — the HTTP handlers ([`super::app`]), the
//! in-process client of `sim` ([`super::client::InProcess`]) and the lockstep Monte Carlo
//! (`sim::montecarlo`). Each caller only adapts its inputs and outputs and chooses how the
//! evaluation runs (the coalescing dispatcher, an evaluator of its own, a batch of many runs):
//!
//! ```text
//! open(request) → HostedSession ─┬→ begin(session, tick request) → (EvalItem, PendingWireTick)
//!                                │        evaluate the item (the caller's way) → EvalResult
//!                                └→ finish(session, pending, result) → TickResponse
//! ```
//!
//! A tick is all or nothing (SPEC §5): `begin` validates the request and computes the tick
//! without touching the session; only `finish` commits. The stateless solve goes through the
//! same host ([`SessionHost::solve_job`]), so its tables come from the same cache.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::convert::tick_response;
use super::dispatch::{EvalItem, EvalResult};
use super::error::RequestError;
use super::validate::{GuidanceSpec, PreparedSession};
use super::wire::{
    CreateSessionRequest, DesiredDto, ReferenceDto, ResolvedSamplesDto, SessionCreated,
    SessionTickRequest, SessionView, SolveRequest, StateDto, TargetDto, TickResponse,
    TrackedObstacleDto,
};
use crate::control::ControlGains;
use crate::guidance::session::{PendingTick, Session, TickOutput};
use crate::guidance::thrust::{EmptyRotorBand, ThrustTables};
use crate::guidance::{Fallback, Guidance, GuidanceParams, GuidanceTables, Mode};
use crate::model::plant::PlantState;
use crate::model::vehicle::Vehicle;
use crate::viz::live::SessionScene;
use crate::viz::scene::{ObstacleView, SampleCloud, TickFrame};

/// What a set of guidance tables depends on: the mode, and every number of the guidance
/// parameters, the controller gains, the vehicle and the grid step. Numbers are kept as their
/// bits (f64 has no `Eq`/`Hash`; equal bits build equal tables).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct TablesKey {
    mode: Mode,
    fallback: Fallback,
    h: usize,
    rotors: usize,
    numbers: Vec<u64>,
}

impl TablesKey {
    /// The key of the tables [`GuidanceTables::new`] builds from these inputs.
    #[must_use]
    pub fn new(
        mode: Mode,
        params: &GuidanceParams,
        gains: &ControlGains,
        vehicle: &Vehicle,
        time_step: f64,
    ) -> Self {
        // Destructured, so that a new field cannot be left out of the key.
        let GuidanceParams {
            tau_p,
            tau_psi,
            horizon,
            epsilon_r,
            epsilon_v,
            v_max,
            f_max,
            delta_w,
            k_pref,
            fallback,
        } = params;
        let ControlGains {
            h,
            gravity,
            k1,
            k2,
            k3,
        } = gains;
        let mut numbers: Vec<f64> = vec![
            *tau_p, *tau_psi, *horizon, *epsilon_r, *epsilon_v, *v_max, *k_pref, *gravity,
        ];
        for v in [f_max, delta_w, k1, k2, k3] {
            numbers.extend_from_slice(v);
        }
        numbers.extend([vehicle.mass(), vehicle.radius(), time_step]);
        numbers.extend(vehicle.inertia_b().iter());
        numbers.extend(vehicle.allocation().iter());
        numbers.extend_from_slice(vehicle.rotor_min());
        numbers.extend_from_slice(vehicle.rotor_max());
        Self {
            mode,
            fallback: *fallback,
            h: *h,
            rotors: vehicle.rotor_count(),
            numbers: numbers.into_iter().map(f64::to_bits).collect(),
        }
    }
}

/// Distinct table sets kept; past it the cache starts over (a request may name any vehicle).
const TABLES_CACHED: usize = 256;

/// One session as the host keeps it: the library's session, the request it came from, the
/// last state reported, and the guidance scratch kept between ticks.
#[derive(Debug)]
pub struct HostedSession {
    session: Session,
    prepared: PreparedSession,
    state: PlantState,
    scratch: Option<Guidance>,
    /// Its live Foxglove channels (`serve --foxglove`), closed with the session.
    scene: Option<SessionScene>,
}

impl HostedSession {
    /// The library's session.
    #[must_use]
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The validated request it was opened with.
    #[must_use]
    pub fn prepared(&self) -> &PreparedSession {
        &self.prepared
    }

    /// Publishes every tick to `scene` from now on (a live Foxglove session; its channels
    /// close when the session is dropped).
    pub fn watch(&mut self, scene: SessionScene) {
        self.scene = Some(scene);
    }

    /// Records every tick's problem from now on (to replay them on another backend).
    pub fn record_problems(&mut self) {
        self.session.record_problems();
    }

    /// The recorded problems (emptied).
    pub fn take_recorded(&mut self) -> Vec<crate::guidance::OwnedProblem> {
        self.session.take_recorded()
    }

    /// The obstacle-differentiator steps a tick at `t` \[s\] with `obstacles` obstacles
    /// integrates (how much work `begin` does before the evaluation).
    #[must_use]
    pub fn tracker_steps(&self, t: f64, obstacles: usize) -> f64 {
        obstacles as f64 * (t - self.session.time()).max(0.0) / self.prepared.control_dt
    }

    /// `GET /v1/sessions/{id}`: what the session holds, `idle` since its last request, expiring
    /// after `ttl`.
    #[must_use]
    pub fn view(&self, id: String, idle: Duration, ttl: Duration) -> SessionView {
        let session = &self.session;
        let g = session.goal();
        SessionView {
            id,
            mode: session.mode(),
            t: session.time(),
            ticks: session.ticks(),
            target: TargetDto::from(&session.target()),
            reference: ReferenceDto::from(session.reference()),
            desired: DesiredDto {
                position: [g.x, g.y, g.z],
                heading: Some(session.desired_heading()),
            },
            obstacles: session
                .tracked()
                .iter()
                .map(TrackedObstacleDto::from)
                .collect(),
            state: StateDto::from(&self.state),
            samples: ResolvedSamplesDto::from(&self.prepared.samples),
            idle_s: idle.as_secs_f64(),
            ttl_s: ttl.as_secs_f64(),
        }
    }
}

/// A begun tick's state, waiting for its evaluation ([`SessionHost::finish`]).
#[derive(Debug)]
pub struct PendingWireTick {
    pending: PendingTick,
    t: f64,
    state: PlantState,
    diagnostics: bool,
    /// The obstacles' ids, in the tick's order.
    ids: Vec<String>,
}

/// A validated solve request as an evaluator job, with what its response needs.
#[derive(Debug)]
pub struct SolveJob {
    /// The evaluator's job.
    pub item: EvalItem,
    /// The heading samples (for the diagnostics), empty without diagnostics.
    pub headings: Vec<f64>,
    /// Whether the response carries the per-sample results.
    pub diagnostics: bool,
    /// The problem's work in pair-steps.
    pub work: u64,
    /// The evaluator the request asked for (`ccoguide solve` honours it; the service answers
    /// with its own).
    pub backend: crate::guidance::backend::BackendKind,
}

/// Why a session could not open.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum OpenError {
    /// Bad input (400 `bad_request`; the field named).
    #[error(transparent)]
    Request(#[from] RequestError),
    /// A mode with the thrust test whose tightened rotor band is empty for some rotor: no
    /// target could ever pass it (422 `empty_rotor_band`).
    #[error(transparent)]
    EmptyRotorBand(#[from] EmptyRotorBand),
}

/// The session host: the tables cache and the session lifecycle.
#[derive(Debug, Default)]
pub struct SessionHost {
    tables: Mutex<HashMap<TablesKey, Arc<GuidanceTables>>>,
}

impl SessionHost {
    /// A host with an empty cache.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The guidance tables of `spec` with grid step `time_step` \[s\], built once and shared.
    pub fn tables(
        &self,
        spec: &GuidanceSpec,
        time_step: f64,
    ) -> Result<Arc<GuidanceTables>, RequestError> {
        let GuidanceSpec {
            mode,
            params,
            gains,
            vehicle,
        } = spec;
        let key = TablesKey::new(*mode, params, gains, vehicle, time_step);
        if let Some(t) = self.tables.lock().expect("tables lock").get(&key) {
            return Ok(Arc::clone(t));
        }
        let tables = GuidanceTables::new(*mode, params.clone(), gains, vehicle, time_step)?;
        let mut map = self.tables.lock().expect("tables lock");
        if map.len() >= TABLES_CACHED {
            map.clear();
        }
        map.insert(key, Arc::clone(&tables));
        Ok(tables)
    }

    /// Opens the session `req` asks for (`POST /v1/sessions`): the session and the answer's
    /// body, whose `id` and `ttl_s` the caller fills in. A session whose mode has the thrust
    /// test (72) and whose tightened rotor band is empty is refused
    /// ([`OpenError::EmptyRotorBand`]): it could only ever hold its target.
    pub fn open(
        &self,
        req: &CreateSessionRequest,
    ) -> Result<(HostedSession, SessionCreated), OpenError> {
        let prepared = req.prepare()?;
        let g = &prepared.guidance;
        if g.mode.checks_thrust()
            && let Some(e) = ThrustTables::new(&g.vehicle, &g.params, &g.gains).empty_band()
        {
            return Err(e.into());
        }
        let tables = self.tables(&prepared.guidance, prepared.samples.time_step)?;
        let session = Session::from_tables(
            tables,
            &prepared.samples,
            prepared.tracking.clone(),
            prepared.control_dt,
            prepared.t0,
            &prepared.state,
            prepared.goal_r,
            prepared.desired_heading,
        )
        .map_err(RequestError::from)?;
        let created = SessionCreated {
            id: String::new(),
            mode: prepared.guidance.mode,
            t: prepared.t0,
            samples: ResolvedSamplesDto::from(&prepared.samples),
            ttl_s: 0.0,
            reference: ReferenceDto::from(session.reference()),
        };
        let state = prepared.state;
        Ok((
            HostedSession {
                session,
                prepared,
                state,
                scratch: None,
                scene: None,
            },
            created,
        ))
    }

    /// Begins tick `req` of `s` (`POST /v1/sessions/{id}/tick`): validates it and computes the
    /// tick's problem without changing the session; the item is the evaluator's job (it holds
    /// the session's guidance scratch until [`Self::finish`] hands it back).
    pub fn begin(
        &self,
        s: &mut HostedSession,
        req: &SessionTickRequest,
    ) -> Result<(EvalItem, PendingWireTick), RequestError> {
        let tick = req.prepare(s.prepared.guidance.params.v_max)?;
        let (problem, pending) = s.session.begin_tick(&tick.input())?;
        let guidance = s.scratch.take().unwrap_or_else(|| s.session.job_guidance());
        // The per-sample results (and a live session's cloud) when the tick asks for them.
        let exhaustive = tick.diagnostics;
        Ok((
            EvalItem {
                guidance,
                problem,
                exhaustive,
            },
            PendingWireTick {
                pending,
                t: tick.t,
                state: tick.state,
                diagnostics: tick.diagnostics,
                ids: tick.obstacles.into_iter().map(|o| o.id).collect(),
            },
        ))
    }

    /// Commits a begun tick with its evaluation and answers it.
    pub fn finish(
        &self,
        s: &mut HostedSession,
        tick: PendingWireTick,
        answer: EvalResult,
    ) -> TickResponse {
        let EvalResult {
            solution,
            used,
            item,
        } = answer;
        let out = s.session.commit(tick.pending, solution, used, None);
        s.state = tick.state;
        let headings: &[f64] = if tick.diagnostics {
            &item.problem.heading_samples
        } else {
            &[]
        };
        let mut resp = tick_response(&out, tick.t, headings);
        if !tick.diagnostics {
            resp.diagnostics = None;
        }
        if let Some(scene) = &mut s.scene {
            publish(scene, &s.session, &s.state, &tick.ids, &item, &out);
        }
        s.scratch = Some(item.guidance);
        if s.session.records_problems() {
            s.session.keep_problem(item.problem);
        }
        resp
    }

    /// A validated solve request (`POST /v1/solve`, `ccoguide solve`) as an evaluator job, its
    /// tables from the cache.
    pub fn solve_job(&self, req: &SolveRequest) -> Result<SolveJob, RequestError> {
        let prepared = req.prepare()?;
        let tables = self.tables(&prepared.guidance, prepared.samples.time_step)?;
        let headings = if prepared.diagnostics {
            prepared.problem.heading_samples.clone()
        } else {
            Vec::new()
        };
        Ok(SolveJob {
            item: EvalItem {
                guidance: Guidance::from_tables(tables),
                problem: prepared.problem,
                exhaustive: prepared.diagnostics,
            },
            headings,
            diagnostics: prepared.diagnostics,
            work: prepared.work,
            backend: prepared.backend,
        })
    }
}

/// Publishes a committed tick to a live session's scene (when a client watches it): the same
/// messages as a run's file, without what only a simulator knows (rotor commands).
fn publish(
    scene: &mut SessionScene,
    session: &Session,
    state: &PlantState,
    ids: &[String],
    item: &EvalItem,
    out: &TickOutput,
) {
    if !scene.watched() {
        return;
    }
    let sol = &out.solution;
    let rho_b = session.vehicle_radius();
    let obstacles: Vec<ObstacleView> = ids
        .iter()
        .zip(&item.problem.obstacles)
        .map(|(id, o)| ObstacleView {
            id: id.clone(),
            position_r: o.position_r,
            radius: o.radius,
        })
        .collect();
    let min_clearance_m = item
        .problem
        .obstacles
        .iter()
        .map(|o| (state.r_r - o.position_r).norm() - rho_b - o.radius)
        .min_by(f64::total_cmp);
    let cloud = sol.evaluation.as_ref().map(|e| {
        SampleCloud::classify(
            e.velocity_samples.clone(),
            &e.in_cco,
            &e.first_feasible_heading,
            sol.chosen.map(|c| c.0),
        )
    });
    scene.tick(&TickFrame {
        t: session.time(),
        position_r: state.r_r,
        velocity_r: state.v_r,
        attitude_rb: state.q_rb,
        vehicle_radius: rho_b,
        goal_r: session.goal(),
        obstacles: &obstacles,
        target_velocity_r: sol.target.velocity_r,
        target_heading: sol.target.heading,
        preferred_velocity_r: sol.preferred_velocity,
        reference_r: out.reference.position[0],
        outcome: sol.outcome,
        time_to_collision: sol.time_to_collision,
        tick_latency_us: sol.elapsed_us,
        backend: out.used.backend,
        rotor_thrust_n: &[],
        rotor_range_n: None,
        min_clearance_m,
        cloud: cloud.as_ref(),
        counts: (
            sol.counts.velocity_samples,
            sol.counts.outside_cco,
            sol.counts.feasible_pairs,
        ),
    });
}

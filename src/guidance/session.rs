//! A guidance session for one vehicle (the state the service keeps between ticks, SPEC §5): the
//! reference filters, the held target, one obstacle tracker per obstacle id, the sample sets
//! and the solver's tables.
//!
//! Each tick: the filters advance exactly from the last tick to `t` with the held target (eq.
//! 53 over the elapsed time); each obstacle's differentiator is integrated at the control step
//! up to `t` with its last observation held, then takes the new one ((56)–(58)); the solver
//! picks the new target, which holds until the next tick.
//!
//! A tick is validate-then-commit (SPEC §5): [`Session::begin_tick`] checks everything that
//! can fail (the time, every obstacle) and computes the tick's new state — filters, trackers,
//! samples — without touching the session; the caller evaluates the problem (alone, or
//! batched with other sessions' ticks) and [`Session::commit`]s the answer. A rejected tick
//! leaves the session exactly as it was, so the next good tick answers as if it had never
//! come. An obstacle id missing from a tick is forgotten (its differentiator dropped); a new
//! id starts one. The service's session host (`service::host::SessionHost`) runs these steps
//! for every caller of the session API.

use std::collections::HashMap;
use std::sync::Arc;

use nalgebra::Vector3;

use super::backend::Used;
use super::cco::Obstacle;
use super::obstacles::ObstacleTracker;
use super::params::{Mode, ObstacleTracking};
use super::plausible;
use super::samples::SampleSpec;
use super::solver::{Guidance, GuidanceTables, OwnedProblem, Solution, Target};
use crate::control::initial_reference;
use crate::error::ParamError;
use crate::math::filter::{ChainFilter, ChainKind, ReferenceState};
use crate::model::plant::PlantState;

/// An obstacle observation at a tick.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservedObstacle {
    /// Identifier that ties observations of one obstacle together.
    pub id: String,
    /// Position \[m\].
    pub position_r: Vector3<f64>,
    /// Velocity [m/s].
    pub velocity_r: Vector3<f64>,
    /// Radius \[m\].
    pub radius: f64,
}

/// An obstacle's tracking state after a tick.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedObstacle {
    /// Identifier.
    pub id: String,
    /// â_max of (57) [m/s²].
    pub accel_bound: f64,
    /// Whether (58) has held for the settle time.
    pub converged: bool,
}

/// Longest time between two ticks of a session \[s\]: the obstacle differentiators integrate
/// the gap at the control step, and a flight stack paused longer should start a new session.
pub const MAX_TICK_GAP: f64 = 60.0;

/// What a tick returns.
#[derive(Clone, Debug)]
pub struct TickOutput {
    /// The solver's answer.
    pub solution: Solution,
    /// The filter state at the tick, from which the new target applies.
    pub reference: ReferenceState,
    /// Tracking state of every obstacle seen at this tick.
    pub obstacles: Vec<TrackedObstacle>,
    /// The backend that answered.
    pub used: Used,
}

/// One tick's input.
#[derive(Clone, Copy, Debug)]
pub struct TickInput<'a> {
    /// Time \[s\]: after the last tick's (the first tick may come at the start time).
    pub t: f64,
    /// A new goal ř \[m\] from this tick on.
    pub goal_r: Option<Vector3<f64>>,
    /// A new desired heading ψ̌ \[rad\] from this tick on.
    pub desired_heading: Option<f64>,
    /// Every obstacle observed now.
    pub obstacles: &'a [ObservedObstacle],
}

/// A validated tick's new session state, to [`Session::commit`] with the tick's solution.
#[derive(Debug)]
pub struct PendingTick {
    t: f64,
    reference: ReferenceState,
    goal_r: Vector3<f64>,
    desired_heading: f64,
    trackers: HashMap<String, ObstacleTracker>,
    tracked: Vec<TrackedObstacle>,
    /// The tick count this tick was prepared against (a commit must follow its begin).
    ticks: u64,
}

/// One vehicle's guidance session.
#[derive(Debug)]
pub struct Session {
    guidance: Guidance,
    tracking: ObstacleTracking,
    control_dt: f64,
    position: ChainFilter,
    heading: ChainFilter,
    reference: ReferenceState,
    t: f64,
    target: Target,
    goal_r: Vector3<f64>,
    desired_heading: f64,
    trackers: HashMap<String, ObstacleTracker>,
    samples: SampleSpec,
    speed_limit: f64,
    ticks: u64,
    recorded: Option<Vec<OwnedProblem>>,
}

impl Session {
    /// Starts a session over shared guidance tables (`GuidanceTables::new`, built once per
    /// mode, parameters, controller gains, vehicle and grid step) at time `t0` \[s\] for a
    /// vehicle in state `x0`, hovering (initial thrust m g; the filters start by (46), (48),
    /// (38) and the corrected (42)), heading for `goal_r` \[m\] with desired heading
    /// `desired_heading` \[rad\]. Obstacle differentiators are integrated every `control_dt`
    /// \[s\] between ticks. Every parameter a tick could trip on is checked here: the control
    /// step, the samples, the tracker parameters, the start state and goal.
    #[allow(
        clippy::too_many_arguments,
        reason = "a session is defined by all of these"
    )]
    pub fn from_tables(
        tables: Arc<GuidanceTables>,
        samples: &SampleSpec,
        tracking: ObstacleTracking,
        control_dt: f64,
        t0: f64,
        x0: &PlantState,
        goal_r: Vector3<f64>,
        desired_heading: f64,
    ) -> Result<Self, ParamError> {
        ParamError::check_positive("control_dt", control_dt)?;
        ParamError::check_range("t0", t0, f64::NEG_INFINITY, f64::INFINITY)?;
        if !x0.is_finite() {
            return Err(ParamError::invalid("initial_state", "must be finite"));
        }
        let v_max = tables.params().v_max;
        plausible::position("initial_state.position", &x0.r_r)?;
        plausible::speed("initial_state.velocity", &x0.v_r, v_max)?;
        plausible::angular_rate("initial_state.angular_velocity", &x0.omega_b)?;
        plausible::position("desired.position", &goal_r)?;
        ParamError::check_range(
            "desired.heading",
            desired_heading,
            f64::NEG_INFINITY,
            f64::INFINITY,
        )?;
        if samples.time_step != tables.time_step() {
            return Err(ParamError::invalid(
                "samples.time_step",
                "differs from the guidance tables' grid step",
            ));
        }
        let params = tables.params().clone();
        let mode = tables.mode();
        let speed_limit = params.speed_limit(mode);
        samples.validate(speed_limit)?;
        // The tracker parameters, checked once here so that no tick can fail on them.
        ObstacleTracker::new(&tracking, t0, Vector3::zeros())
            .map_err(|e| ParamError::invalid("tracking", e.to_string()))?;
        let gains = tables.gains();
        let position = ChainFilter::new(ChainKind::Position, gains.h, params.tau_p)?;
        let heading = ChainFilter::new(ChainKind::Heading, gains.h, params.tau_psi)?;
        let mass = tables.mass();
        let reference = initial_reference(gains.h, x0, mass, gains.gravity, mass * gains.gravity);
        let target = Target {
            velocity_r: reference.position[1],
            heading: reference.heading[0],
        };
        Ok(Self {
            guidance: Guidance::from_tables(tables),
            tracking,
            control_dt,
            position,
            heading,
            reference,
            t: t0,
            target,
            goal_r,
            desired_heading,
            trackers: HashMap::new(),
            samples: samples.clone(),
            speed_limit,
            ticks: 0,
            recorded: None,
        })
    }

    /// Records every tick's problem from now on (see [`Self::take_recorded`]).
    pub fn record_problems(&mut self) {
        self.recorded.get_or_insert_with(Vec::new);
    }

    /// Whether [`Self::record_problems`] is on.
    #[must_use]
    pub fn records_problems(&self) -> bool {
        self.recorded.is_some()
    }

    /// Keeps `problem` as the last committed tick's (with [`Self::record_problems`] on).
    pub fn keep_problem(&mut self, problem: OwnedProblem) {
        if let Some(rec) = &mut self.recorded {
            rec.push(problem);
        }
    }

    /// The vehicle's radius ρ_b \[m\].
    #[must_use]
    pub fn vehicle_radius(&self) -> f64 {
        self.guidance.tables().vehicle_radius()
    }

    /// The recorded problems (emptied).
    pub fn take_recorded(&mut self) -> Vec<OwnedProblem> {
        self.recorded
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// The guidance mode.
    #[must_use]
    pub fn mode(&self) -> Mode {
        self.guidance.mode()
    }

    /// A guidance over this session's tables, with its own scratch space (for evaluating a
    /// tick elsewhere, e.g. batched with other sessions' ticks).
    #[must_use]
    pub fn job_guidance(&self) -> Guidance {
        Guidance::from_tables(std::sync::Arc::clone(self.guidance.tables()))
    }

    /// The filter state at the last tick.
    #[must_use]
    pub fn reference(&self) -> &ReferenceState {
        &self.reference
    }

    /// The held target.
    #[must_use]
    pub fn target(&self) -> Target {
        self.target
    }

    /// Time of the last tick (the start time before the first) \[s\].
    #[must_use]
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Ticks answered.
    #[must_use]
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The goal ř \[m\].
    #[must_use]
    pub fn goal(&self) -> Vector3<f64> {
        self.goal_r
    }

    /// The desired heading ψ̌ \[rad\].
    #[must_use]
    pub fn desired_heading(&self) -> f64 {
        self.desired_heading
    }

    /// The sample sets.
    #[must_use]
    pub fn samples(&self) -> &SampleSpec {
        &self.samples
    }

    /// The obstacles tracked now, by id.
    #[must_use]
    pub fn tracked(&self) -> Vec<TrackedObstacle> {
        let mut out: Vec<TrackedObstacle> = self
            .trackers
            .iter()
            .map(|(id, tr)| TrackedObstacle {
                id: id.clone(),
                accel_bound: tr.accel_bound(),
                converged: tr.converged(),
            })
            .collect();
        out.sort_by(|a, b| a.id.cmp(&b.id));
        out
    }

    /// Validates tick `input` and computes its problem and the session's state after it,
    /// changing nothing. Rejected: a time not after the last tick's (the first tick may come
    /// at the start time), a non-finite goal or heading, an obstacle field that is not
    /// plausible ([`plausible`]: position, speed, a radius outside [0, 1e3] m), an obstacle id
    /// given twice.
    pub fn begin_tick(
        &self,
        input: &TickInput<'_>,
    ) -> Result<(OwnedProblem, PendingTick), ParamError> {
        let t = input.t;
        let after_last = if self.ticks == 0 {
            t >= self.t
        } else {
            t > self.t
        };
        if t.is_finite() && after_last && t - self.t > MAX_TICK_GAP {
            return Err(ParamError::OutOfRange {
                name: "t".into(),
                value: t,
                allowed: format!(
                    "at most {MAX_TICK_GAP} s after the last tick's time {} (start a new session after a longer pause)",
                    self.t
                ),
            });
        }
        if !(t.is_finite() && after_last) {
            return Err(ParamError::OutOfRange {
                name: "t".into(),
                value: t,
                allowed: if self.ticks == 0 {
                    format!(">= the session's start time {}", self.t)
                } else {
                    format!("> the last tick's time {}", self.t)
                },
            });
        }
        let goal_r = input.goal_r.unwrap_or(self.goal_r);
        plausible::position("desired.position", &goal_r)?;
        let desired_heading = input.desired_heading.unwrap_or(self.desired_heading);
        ParamError::check_range(
            "desired.heading",
            desired_heading,
            f64::NEG_INFINITY,
            f64::INFINITY,
        )?;
        let mut seen = std::collections::HashSet::with_capacity(input.obstacles.len());
        let v_max = self.guidance.params().v_max;
        for (i, o) in input.obstacles.iter().enumerate() {
            let f = |name: &str| format!("obstacles[{i}].{name}");
            plausible::position(&f("position"), &o.position_r)?;
            plausible::speed(&f("velocity"), &o.velocity_r, v_max)?;
            ParamError::check_range(&f("radius"), o.radius, 0.0, plausible::MAX_OBSTACLE_RADIUS)?;
            if !seen.insert(o.id.as_str()) {
                return Err(ParamError::invalid(
                    &format!("obstacles[{i}].id"),
                    format!("{:?} appears twice in this tick", o.id),
                ));
            }
        }

        // The filters, advanced exactly over the elapsed time with the held target.
        let mut reference = self.reference.clone();
        let dt = t - self.t;
        if dt > 0.0 {
            let tp = self.position.transition(dt);
            let mut scratch3 = vec![Vector3::zeros(); tp.n];
            tp.apply(
                &mut reference.position,
                self.target.velocity_r,
                &mut scratch3,
            );
            let th = self.heading.transition(dt);
            let mut scratch = vec![0.0; th.n];
            th.apply(&mut reference.heading, self.target.heading, &mut scratch);
        }

        if !reference
            .position
            .iter()
            .all(|v| v.iter().all(|x| x.is_finite()))
            || !reference.heading.iter().all(|x| x.is_finite())
        {
            return Err(ParamError::invalid(
                "t",
                "the reference filters do not stay finite over this gap",
            ));
        }

        // The trackers of the ids seen now (copies, advanced); the others are dropped.
        let mut trackers = HashMap::with_capacity(input.obstacles.len());
        let mut obstacles = Vec::with_capacity(input.obstacles.len());
        let mut tracked = Vec::with_capacity(input.obstacles.len());
        for o in input.obstacles {
            let tracker = match self.trackers.get(&o.id) {
                Some(tr) => {
                    let mut tr = tr.clone();
                    tr.observe(t, o.velocity_r, self.control_dt);
                    tr
                }
                None => ObstacleTracker::new(&self.tracking, t, o.velocity_r)?,
            };
            obstacles.push(Obstacle {
                position_r: o.position_r,
                velocity_r: o.velocity_r,
                radius: o.radius,
                accel_bound: tracker.accel_bound(),
            });
            tracked.push(TrackedObstacle {
                id: o.id.clone(),
                accel_bound: tracker.accel_bound(),
                converged: tracker.converged(),
            });
            trackers.insert(o.id.clone(), tracker);
        }

        let v_pref = self.guidance.preferred_velocity(&reference, &goal_r);
        let (velocity_samples, heading_samples) = self.samples.tick_samples(
            self.ticks,
            self.speed_limit,
            &self.target,
            &v_pref,
            desired_heading,
        );
        let problem = OwnedProblem {
            reference: reference.clone(),
            goal_r,
            desired_heading,
            obstacles,
            velocity_samples,
            heading_samples,
            previous_target: Some(self.target),
            escalation: self
                .samples
                .tick_escalation(self.ticks, self.speed_limit, &self.target),
        };
        let pending = PendingTick {
            t,
            reference,
            goal_r,
            desired_heading,
            trackers,
            tracked,
            ticks: self.ticks,
        };
        Ok((problem, pending))
    }

    /// Commits a tick begun by [`Self::begin_tick`] with its `solution` (answered by `used`);
    /// the target then holds until the next tick. With [`Self::record_problems`] on, the
    /// tick's `problem` is kept.
    ///
    /// # Panics
    /// If another tick was committed since `pending` was begun (a caller's bug: a session's
    /// ticks run one at a time).
    pub fn commit(
        &mut self,
        pending: PendingTick,
        solution: Solution,
        used: Used,
        problem: Option<OwnedProblem>,
    ) -> TickOutput {
        assert_eq!(
            pending.ticks, self.ticks,
            "a tick was committed since this one began"
        );
        if let (Some(rec), Some(p)) = (&mut self.recorded, problem) {
            rec.push(p);
        }
        self.t = pending.t;
        self.reference = pending.reference;
        self.goal_r = pending.goal_r;
        self.desired_heading = pending.desired_heading;
        self.trackers = pending.trackers;
        self.ticks += 1;
        self.target = solution.target;
        TickOutput {
            solution,
            reference: self.reference.clone(),
            obstacles: pending.tracked,
            used,
        }
    }
}

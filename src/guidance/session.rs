//! A guidance session for one vehicle (the state the service keeps between ticks, SPEC §5): the
//! reference filters, the held target, one obstacle tracker per obstacle id, the sample sets
//! and the solver's tables.
//!
//! Each tick: the filters advance exactly from the last tick to `t` with the held target (eq.
//! 53 over the elapsed time); each obstacle's differentiator is integrated at the control step
//! up to `t` with its last observation held, then takes the new one ((56)–(58)); the solver
//! picks the new target, which holds until the next tick.

use std::collections::HashMap;

use nalgebra::Vector3;

use super::backend::{Evaluator, Used};
use super::cco::Obstacle;
use super::obstacles::ObstacleTracker;
use super::params::{GuidanceParams, Mode, ObstacleTracking};
use super::samples::{
    MAX_HEADING_SAMPLES, MAX_VELOCITY_SAMPLES, bridge_headings, bridge_velocities, headings,
    velocity_ball,
};
use super::solver::{Guidance, OwnedProblem, Problem, Solution, Target};
use crate::control::initial_reference;
use crate::error::ParamError;
use crate::math::filter::{ChainFilter, ChainKind, ReferenceState};
use crate::model::plant::PlantState;
use crate::model::vehicle::Vehicle;

/// A sample set given by a count or an explicit list.
#[derive(Clone, Debug, PartialEq)]
pub enum SampleSet<T> {
    /// This many samples (velocity: uniform in the ball, seeded; heading: equally spaced).
    Count(usize),
    /// Exactly these samples.
    List(Vec<T>),
}

impl<T> SampleSet<T> {
    /// Number of samples.
    #[must_use]
    pub fn len(&self) -> usize {
        match self {
            Self::Count(n) => *n,
            Self::List(v) => v.len(),
        }
    }

    /// Whether there are no samples.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The sampling configuration (SPEC §4: 800 velocities, 50 headings, seed, Δ = 0.05 s).
#[derive(Clone, Debug, PartialEq)]
pub struct SampleSpec {
    /// Velocity samples (v_pref is always added).
    pub velocity: SampleSet<Vector3<f64>>,
    /// Heading samples.
    pub heading: SampleSet<f64>,
    /// Seed of the velocity samples.
    pub seed: u64,
    /// Guidance grid step Δ \[s\].
    pub time_step: f64,
    /// Bridge steps (see [`super::samples::bridge_velocities`]): each tick adds the held target
    /// and `bridge` points toward v_pref (and toward ψ̌ for the heading); 0 disables.
    pub bridge: usize,
}

/// Default bridge steps: α down to 2^−8 (a step of v_pref − v_hold over 256).
pub const DEFAULT_BRIDGE: usize = 8;

impl Default for SampleSpec {
    fn default() -> Self {
        Self {
            velocity: SampleSet::Count(800),
            heading: SampleSet::Count(50),
            seed: 7,
            time_step: 0.05,
            bridge: DEFAULT_BRIDGE,
        }
    }
}

/// The seed of tick `tick`'s velocity samples: SplitMix64 of (seed, tick), so that every tick
/// of a session draws a fresh set (Algorithm 1 draws its samples each time it runs) and any tick
/// replays alone. Tick 0 uses `seed` itself, so a one-tick solve and a session's first tick
/// agree.
#[must_use]
pub fn tick_seed(seed: u64, tick: u64) -> u64 {
    if tick == 0 {
        return seed;
    }
    let mut z = seed ^ tick.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl SampleSpec {
    /// The velocity and heading samples of tick `tick` for speed limit `radius` [m/s]
    /// (counted velocity samples are drawn from [`tick_seed`]; lists are used as given).
    pub fn build(
        &self,
        radius: f64,
        tick: u64,
    ) -> Result<(Vec<Vector3<f64>>, Vec<f64>), ParamError> {
        let (n_v, n_h) = (self.velocity.len(), self.heading.len());
        ParamError::check_range(
            "samples.velocity",
            n_v as f64,
            0.0,
            MAX_VELOCITY_SAMPLES as f64,
        )?;
        ParamError::check_range(
            "samples.heading",
            n_h as f64,
            1.0,
            MAX_HEADING_SAMPLES as f64,
        )?;
        let velocity = self.velocity_samples(radius, tick);
        let heading = match &self.heading {
            SampleSet::Count(n) => headings(*n),
            SampleSet::List(h) => h.clone(),
        };
        Ok((velocity, heading))
    }

    /// The velocity samples of tick `tick` (drawn from [`tick_seed`], or the list as given).
    #[must_use]
    pub fn velocity_samples(&self, radius: f64, tick: u64) -> Vec<Vector3<f64>> {
        match &self.velocity {
            SampleSet::Count(n) => velocity_ball(*n, radius, tick_seed(self.seed, tick)),
            SampleSet::List(v) => v.clone(),
        }
    }
}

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
    velocity_samples: Vec<Vector3<f64>>,
    heading_samples: Vec<f64>,
    scratch: Vec<f64>,
    scratch3: Vec<Vector3<f64>>,
    obstacles: Vec<Obstacle>,
    evaluator: Evaluator,
    recorded: Option<Vec<OwnedProblem>>,
}

impl Session {
    /// Starts a session at time `t0` \[s\] for a vehicle in state `x0`, hovering (initial thrust
    /// m g; the filters start by (46), (48), (38) and the corrected (42)), heading for `goal_r`
    /// \[m\] with desired heading `desired_heading` \[rad\]. Obstacle differentiators are integrated
    /// every `control_dt` \[s\] between ticks.
    #[allow(
        clippy::too_many_arguments,
        reason = "a session is defined by all of these"
    )]
    pub fn new(
        mode: Mode,
        params: GuidanceParams,
        vehicle: &Vehicle,
        samples: &SampleSpec,
        tracking: ObstacleTracking,
        control_dt: f64,
        t0: f64,
        x0: &PlantState,
        goal_r: Vector3<f64>,
        desired_heading: f64,
    ) -> Result<Self, ParamError> {
        ParamError::check_positive("control_dt", control_dt)?;
        let (velocity_samples, heading_samples) = samples.build(params.speed_limit(mode), 0)?;
        let position = ChainFilter::new(ChainKind::Position, params.h, params.tau_p)?;
        let heading = ChainFilter::new(ChainKind::Heading, params.h, params.tau_psi)?;
        let mass = vehicle.mass();
        let reference =
            initial_reference(params.h, x0, mass, params.gravity, mass * params.gravity);
        let target = Target {
            velocity_r: reference.position[1],
            heading: reference.heading[0],
        };
        let params_speed = params.speed_limit(mode);
        let guidance = Guidance::new(mode, params, vehicle, samples.time_step)?;
        Ok(Self {
            guidance,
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
            speed_limit: params_speed,
            ticks: 0,
            velocity_samples,
            heading_samples,
            scratch: Vec::new(),
            scratch3: Vec::new(),
            obstacles: Vec::new(),
            evaluator: Evaluator::cpu(),
            recorded: None,
        })
    }

    /// Solves the ticks with `evaluator` (the CPU by default).
    #[must_use]
    pub fn with_evaluator(mut self, evaluator: Evaluator) -> Self {
        self.evaluator = evaluator;
        self
    }

    /// Records every tick's problem from now on (see [`Self::take_recorded`]).
    pub fn record_problems(&mut self) {
        self.recorded.get_or_insert_with(Vec::new);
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

    /// Changes the goal and desired heading from the next tick on.
    pub fn set_desired(&mut self, goal_r: Option<Vector3<f64>>, heading: Option<f64>) {
        if let Some(g) = goal_r {
            self.goal_r = g;
        }
        if let Some(h) = heading {
            self.desired_heading = h;
        }
    }

    /// One tick at time `t` \[s\] ≥ the last tick's, with the obstacles observed now.
    pub fn tick(
        &mut self,
        t: f64,
        obstacles: &[ObservedObstacle],
    ) -> Result<TickOutput, ParamError> {
        if !(t.is_finite() && t >= self.t) {
            return Err(ParamError::OutOfRange {
                name: "t".into(),
                value: t,
                allowed: format!(">= the last tick's time {}", self.t),
            });
        }
        let dt = t - self.t;
        if dt > 0.0 {
            let tp = self.position.transition(dt);
            self.scratch3.resize(tp.n, Vector3::zeros());
            tp.apply(
                &mut self.reference.position,
                self.target.velocity_r,
                &mut self.scratch3,
            );
            let th = self.heading.transition(dt);
            self.scratch.resize(th.n, 0.0);
            th.apply(
                &mut self.reference.heading,
                self.target.heading,
                &mut self.scratch,
            );
        }
        self.t = t;
        if self.ticks > 0 && matches!(self.samples.velocity, SampleSet::Count(_)) {
            self.velocity_samples = self.samples.velocity_samples(self.speed_limit, self.ticks);
        }
        self.ticks += 1;
        // The bridge is appended for this tick only (truncated again after the solve).
        let (n_v, n_h) = (self.velocity_samples.len(), self.heading_samples.len());
        if self.samples.bridge > 0 {
            let v_pref = self
                .guidance
                .preferred_velocity(&self.reference, &self.goal_r);
            self.velocity_samples.extend(bridge_velocities(
                &self.target.velocity_r,
                &v_pref,
                self.samples.bridge,
                self.speed_limit,
            ));
            self.heading_samples.extend(bridge_headings(
                self.target.heading,
                self.desired_heading,
                self.samples.bridge,
            ));
        }

        self.obstacles.clear();
        let mut tracked = Vec::with_capacity(obstacles.len());
        for o in obstacles {
            let tracker = match self.trackers.get_mut(&o.id) {
                Some(tr) => {
                    tr.observe(t, o.velocity_r, self.control_dt);
                    tr
                }
                None => self
                    .trackers
                    .entry(o.id.clone())
                    .or_insert(ObstacleTracker::new(&self.tracking, t, o.velocity_r)?),
            };
            self.obstacles.push(Obstacle {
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
        }
        let problem = Problem {
            reference: &self.reference,
            goal_r: self.goal_r,
            desired_heading: self.desired_heading,
            obstacles: &self.obstacles,
            velocity_samples: &self.velocity_samples,
            heading_samples: &self.heading_samples,
            previous_target: Some(self.target),
        };
        if let Some(rec) = &mut self.recorded {
            rec.push(OwnedProblem::from(&problem));
        }
        let (solution, used) = self.evaluator.solve(&mut self.guidance, &problem, false);
        self.velocity_samples.truncate(n_v);
        self.heading_samples.truncate(n_h);
        self.target = solution.target;
        Ok(TickOutput {
            solution,
            reference: self.reference.clone(),
            obstacles: tracked,
            used,
        })
    }
}

//! The library's types as they travel (library → wire): `From` impls for the plain ones and the
//! two response builders, whose inputs are several library values. The other direction, wire →
//! library, validates as it converts and lives in [`super::validate`].

use nalgebra::Vector3;

use super::wire::{
    CountOrList, CountsDto, Diagnostics, ReferenceDto, ResolvedSamplesDto, SamplesDto,
    SolveResponse, StateDto, TargetDto, TickReferenceDto, TickResponse, TrackedObstacleDto,
};
use crate::control::ControlGains;
use crate::guidance::GuidanceParams;
use crate::guidance::backend::Used;
use crate::guidance::samples::{SampleSet, SampleSpec};
use crate::guidance::session::{TickOutput, TrackedObstacle};
use crate::guidance::solver::{Counts, Solution, Target};
use crate::math::filter::ReferenceState;
use crate::model::plant::PlantState;

fn v3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl From<Counts> for CountsDto {
    fn from(c: Counts) -> Self {
        Self {
            velocity_samples: c.velocity_samples,
            heading_samples: c.heading_samples,
            outside_cco: c.outside_cco,
            feasible_pairs: c.feasible_pairs,
            pairs_evaluated: c.pairs_evaluated,
            pair_steps: c.pair_steps,
        }
    }
}

impl From<&SampleSpec> for ResolvedSamplesDto {
    /// What the service reports of a resolved sample spec.
    fn from(spec: &SampleSpec) -> Self {
        Self {
            preset: spec.preset.name().to_owned(),
            velocity: spec.velocity.len(),
            local: spec.local,
            local_radius: spec.local_radius,
            heading: spec.heading.len(),
            bridge: spec.bridge,
            escalate: spec.escalate,
            seed: spec.seed,
            time_step: spec.time_step,
        }
    }
}

impl From<&SampleSpec> for SamplesDto {
    /// Every field explicit (what `sim` sends when it opens its session):
    /// [`super::validate::sample_spec`] of it gives `spec` back.
    fn from(spec: &SampleSpec) -> Self {
        Self {
            preset: Some(spec.preset),
            velocity: Some(match &spec.velocity {
                SampleSet::Count(n) => CountOrList::Count(*n),
                SampleSet::List(v) => CountOrList::List(v.iter().map(v3).collect()),
            }),
            local: Some(spec.local),
            local_radius: Some(spec.local_radius),
            heading: Some(match &spec.heading {
                SampleSet::Count(n) => CountOrList::Count(*n),
                SampleSet::List(h) => CountOrList::List(h.clone()),
            }),
            seed: Some(spec.seed),
            time_step: Some(spec.time_step),
            bridge: Some(spec.bridge),
            escalate: Some(spec.escalate),
        }
    }
}

impl From<&ReferenceState> for ReferenceDto {
    fn from(r: &ReferenceState) -> Self {
        Self {
            position: r.position.iter().map(v3).collect(),
            heading: r.heading.clone(),
        }
    }
}

impl From<&PlantState> for StateDto {
    /// The state without a time (`t` absent).
    fn from(s: &PlantState) -> Self {
        let q = s.q_rb.quaternion();
        Self {
            t: None,
            position: s.r_r.into(),
            velocity: s.v_r.into(),
            attitude: [q.w, q.i, q.j, q.k],
            angular_velocity: s.omega_b.into(),
        }
    }
}

impl From<&Target> for TargetDto {
    fn from(t: &Target) -> Self {
        Self {
            velocity: v3(&t.velocity_r),
            heading: t.heading,
        }
    }
}

impl From<&TrackedObstacle> for TrackedObstacleDto {
    fn from(o: &TrackedObstacle) -> Self {
        Self {
            id: o.id.clone(),
            accel_bound: o.accel_bound,
            converged: o.converged,
        }
    }
}

/// The request's `params` object that [`super::validate::flight_params`] reads back as
/// (`params`, `gains`): every guidance parameter and controller gain by name.
#[must_use]
pub fn params_value(params: &GuidanceParams, gains: &ControlGains) -> serde_json::Value {
    let mut v = serde_json::to_value(params).expect("params serialize");
    let serde_json::Value::Object(g) = serde_json::to_value(gains).expect("gains serialize") else {
        unreachable!("a struct serializes to an object")
    };
    v.as_object_mut()
        .expect("a struct serializes to an object")
        .extend(g);
    v
}

/// The solve response for a solution answered by `used`; per-sample results only with
/// `diagnostics`.
#[must_use]
pub fn solve_response(
    sol: &Solution,
    heading_samples: &[f64],
    used: &Used,
    diagnostics: bool,
) -> SolveResponse {
    SolveResponse {
        target_velocity: v3(&sol.target.velocity_r),
        target_heading: sol.target.heading,
        outcome: sol.outcome,
        time_to_collision: sol.time_to_collision,
        counts: sol.counts.into(),
        backend: used.backend,
        adapter: used.adapter.clone(),
        elapsed_us: sol.elapsed_us,
        escalated: sol.escalated,
        diagnostics: if diagnostics {
            diagnostics_of(sol, heading_samples)
        } else {
            None
        },
    }
}

/// The per-sample results of an exhaustively evaluated solution (None without them).
#[must_use]
pub fn diagnostics_of(sol: &Solution, heading_samples: &[f64]) -> Option<Diagnostics> {
    sol.evaluation.as_ref().map(|e| Diagnostics {
        velocity_samples: e.velocity_samples.iter().map(v3).collect(),
        in_cco: e.in_cco.clone(),
        t_col: e.t_col.clone(),
        first_feasible_heading: e.first_feasible_heading.clone(),
        heading_samples: heading_samples.to_vec(),
        preferred_velocity: v3(&sol.preferred_velocity),
        chosen: sol.chosen.map(|(v, h)| [v, h]),
    })
}

/// The answer of a session tick at time `t` \[s\], with the per-sample results of its
/// `heading_samples` when it was evaluated exhaustively.
#[must_use]
pub fn tick_response(out: &TickOutput, t: f64, heading_samples: &[f64]) -> TickResponse {
    let sol = &out.solution;
    TickResponse {
        target_velocity: v3(&sol.target.velocity_r),
        target_heading: sol.target.heading,
        outcome: sol.outcome,
        time_to_collision: sol.time_to_collision,
        reference: TickReferenceDto {
            t,
            position: out.reference.position.iter().map(v3).collect(),
            heading: out.reference.heading.clone(),
        },
        obstacles: out.obstacles.iter().map(TrackedObstacleDto::from).collect(),
        preferred_velocity: v3(&sol.preferred_velocity),
        counts: sol.counts.into(),
        backend: out.used.backend,
        adapter: out.used.adapter.clone(),
        elapsed_us: sol.elapsed_us,
        escalated: sol.escalated,
        diagnostics: diagnostics_of(sol, heading_samples),
    }
}

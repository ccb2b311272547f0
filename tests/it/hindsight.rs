//! The hindsight classification of a collision (`sim::hindsight`): hand-made cases that must be
//! `avoidable` and `trapped`, the witness checked against an independent prediction.

use ccoguide::control::{ControlGains, initial_reference};
use ccoguide::guidance::samples::SampleSpec;
use ccoguide::guidance::{GuidanceParams, Mode, Target};
use ccoguide::math::filter::{ReferenceFilters, ReferenceState};
use ccoguide::model::plant::PlantState;
use ccoguide::model::vehicle::Vehicle;
use ccoguide::sim::hindsight::{CollisionClass, Hindsight, HindsightInput, classify};
use ccoguide::sim::scenario::{Motion, MovingObstacle, ScenarioKind, SinusoidalMotion};
use nalgebra::Vector3;

/// An obstacle of radius 0.7 m on a straight line through `p0` at t = 0 with velocity `w`.
fn straight(p0: [f64; 3], w: [f64; 3]) -> MovingObstacle {
    MovingObstacle {
        motion: Motion::Sinusoidal(SinusoidalMotion {
            crossing_r: Vector3::from(p0),
            crossing_time: 0.0,
            crossing_velocity_r: Vector3::from(w),
            accel_amplitude: Vector3::zeros(),
            omega: 0.5,
            phase: Vector3::zeros(),
        }),
        radius: 0.7,
    }
}

/// What `paper-mc` flies: its parameters and gains, quad-x, the `default` samples.
struct Setup {
    params: GuidanceParams,
    gains: ControlGains,
    vehicle: Vehicle,
    samples: SampleSpec,
    reference: ReferenceState,
}

/// quad-x hovering at rest at the origin, heading 0 (the reference as a session starts it).
fn hovering() -> Setup {
    let (params, gains) = ScenarioKind::PaperMc.spec().flight_params(None).unwrap();
    let vehicle = Vehicle::quad_x();
    let x0 = PlantState::at_rest(Vector3::zeros(), 0.0);
    let m = vehicle.mass();
    let reference = initial_reference(gains.h, &x0, m, gains.gravity, m * gains.gravity);
    Setup {
        params,
        gains,
        vehicle,
        samples: SampleSpec::default(),
        reference,
    }
}

fn classify_at(s: &Setup, mode: Mode, obstacles: &[MovingObstacle]) -> Hindsight {
    classify(&HindsightInput {
        mode,
        params: &s.params,
        gains: &s.gains,
        vehicle: &s.vehicle,
        samples: &s.samples,
        tick: 0,
        t0_s: 0.0,
        reference: &s.reference,
        hold: Target {
            velocity_r: Vector3::zeros(),
            heading: 0.0,
        },
        goal_r: Vector3::new(20.0, 20.0, 10.0),
        desired_heading: 0.0,
        obstacles,
    })
    .unwrap()
}

/// The smallest clearance ‖r̄(t) − r_i(t)‖ − ρ_b − ρ_i over (0, τ] of the reference with target
/// `v` held, by the exact filter step at 1 ms (`ReferenceFilters`, not the guidance's
/// prediction tables) \[m\].
fn flown_clearance(s: &Setup, v: Vector3<f64>, obstacles: &[MovingObstacle]) -> f64 {
    let dt = 1e-3;
    let mut filters =
        ReferenceFilters::new(s.gains.h, s.params.tau_p, s.params.tau_psi, dt).unwrap();
    let mut y = s.reference.clone();
    let mut worst = f64::INFINITY;
    let steps = (s.params.horizon / dt).round() as usize;
    for k in 1..=steps {
        filters.step(&mut y, v, 0.0);
        let t = k as f64 * dt;
        for o in obstacles {
            let c = (y.position[0] - o.position(t)).norm() - s.vehicle.radius() - o.radius;
            worst = worst.min(c);
        }
    }
    worst
}

#[test]
fn a_slow_obstacle_that_a_sideways_target_clears_is_avoidable() {
    // Given quad-x hovering at the origin and an obstacle 2.2 m away closing at 0.4 m/s (the
    // hold target meets it within the horizon τ = 2.5 s), in robust mode the thrust test admits
    // only small targets from hover, and one of them clears: `avoidable`, with a witness that
    // an independent 1 ms prediction confirms clear by more than ε^r.
    let s = hovering();
    let obstacles = [straight([2.2, 0.0, 0.0], [-0.4, 0.0, 0.0])];
    let eps_r = s.params.epsilon_r;
    assert!(
        flown_clearance(&s, Vector3::zeros(), &obstacles) <= eps_r,
        "the hold target must not clear: the case would show nothing"
    );
    let h = classify_at(&s, Mode::Robust, &obstacles);
    assert_eq!(h.class, CollisionClass::Avoidable);
    assert!(
        h.reachable > 0 && h.reachable < h.samples,
        "the thrust test must select: {} of {}",
        h.reachable,
        h.samples
    );
    assert!(h.samples >= 16_384 + 2_048);
    let w = h.witness_velocity_r.unwrap();
    // The filter's exact step and the closed-form prediction agree to ~1e-9 m; the margin
    // asked is ε^r (the mode tightens) less 1 mm for the 1 ms sampling of the check itself.
    assert!(
        flown_clearance(&s, w, &obstacles) > eps_r - 1e-3,
        "witness {w:?} does not clear"
    );
    assert!(h.grid_step_s <= 0.005 && h.tolerance_m > 0.0 && h.tolerance_m < 1e-3);
}

#[test]
fn an_obstacle_already_overlapping_or_too_fast_to_leave_is_trapped() {
    // Given an obstacle whose ball already holds the reference position (any target's path
    // starts inside it), every mode classes the contact `trapped`; and given an obstacle
    // closing head-on at 8 m/s from 3 m (contact after 0.23 s: no reference filter moves 1.3 m
    // sideways that fast), `trapped` even in original-cco, where every sample is reachable;
    // ε^r counts in the modes that tighten only.
    let s = hovering();
    let overlapping = [straight([0.9, 0.0, 0.0], [0.0, 0.0, 0.0])];
    for mode in Mode::ALL {
        let h = classify_at(&s, mode, &overlapping);
        assert_eq!(h.class, CollisionClass::Trapped, "{mode:?}");
        assert!(h.witness_velocity_r.is_none());
    }
    let fast = [straight([3.0, 0.0, 0.0], [-8.0, 0.0, 0.0])];
    let h = classify_at(&s, Mode::OriginalCco, &fast);
    assert_eq!(h.class, CollisionClass::Trapped);
    assert_eq!(
        h.reachable, h.samples,
        "no thrust test: every sample reachable"
    );
    // A still obstacle ε^r/2 beyond contact from the reference: inside the tightened ball of
    // the modes that tighten (trapped), outside the plain one of original-cco (avoidable).
    let contact = s.vehicle.radius() + 0.7;
    let near = [straight(
        [contact + 0.5 * s.params.epsilon_r, 0.0, 0.0],
        [0.0, 0.0, 0.0],
    )];
    for (mode, class) in [
        (Mode::Robust, CollisionClass::Trapped),
        (Mode::RobustNoThrust, CollisionClass::Trapped),
        (Mode::OriginalCco, CollisionClass::Avoidable),
    ] {
        assert_eq!(classify_at(&s, mode, &near).class, class, "{mode:?}");
    }
    // The same obstacle a second later is avoidable in that mode: the check is not trapped by
    // construction.
    let later = [straight([11.0, 0.0, 0.0], [-8.0, 0.0, 0.0])];
    assert_eq!(
        classify_at(&s, Mode::OriginalCco, &later).class,
        CollisionClass::Avoidable
    );
}

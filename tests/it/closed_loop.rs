//! Closed-loop acceptance on `track` (SPEC §5) and Given/When/Then runs over a grid of goals,
//! headings and smoothness orders. The bounds are the issue's: attitude error ≤ 1e-3 rad for
//! t > 0 (the paper's exact attitude tracking, Fig. 7b), |s| ≤ 0.02 (Fig. 8), position error
//! ≤ 0.01 m and velocity error ≤ 0.02 m/s (well inside ε^r = 0.06 m, ε^v = 0.1 m/s), final
//! distance ≤ 0.05 m at t = 20 s with no overshoot, speed ≤ 5 m/s.

use std::sync::Arc;

use ccoguide::math::differentiator::DifferentiatorGains;
use ccoguide::model::disturbance::NoDisturbance;
use ccoguide::sim::closed_loop::{SimConfig, SimMode, run};
use ccoguide::sim::record::Summary;
use ccoguide::sim::scenario::ScenarioKind;
use nalgebra::Vector3;

fn track() -> SimConfig {
    let mut c = SimConfig::new(ScenarioKind::Track, 0, SimMode::Direct);
    c.record_every = 0;
    c
}

fn assert_tracks(s: &Summary, what: &str) {
    assert!(
        s.max_attitude_error_rad <= 1e-3,
        "{what}: attitude error {}",
        s.max_attitude_error_rad
    );
    assert!(
        s.max_sliding_norm <= 0.02,
        "{what}: |s| {}",
        s.max_sliding_norm
    );
    assert!(
        s.max_position_error_m <= 0.01,
        "{what}: position error {}",
        s.max_position_error_m
    );
    assert!(
        s.max_velocity_error_mps <= 0.02,
        "{what}: velocity error {}",
        s.max_velocity_error_mps
    );
    assert!(
        s.final_distance_m <= 0.05,
        "{what}: final distance {}",
        s.final_distance_m
    );
    // Overshoot of the goal along the start→goal line: the reference approaches it
    // asymptotically, so any advance past it is tracking error (≤ 1e-3 m, 50× below the final
    // distance bound; the acceptance run measures exactly 0).
    assert!(
        s.goal_overshoot_m <= 1e-3,
        "{what}: overshoot {}",
        s.goal_overshoot_m
    );
    assert!(
        s.max_speed_mps <= 5.0 && s.velocity_constraint_ok,
        "{what}: speed {}",
        s.max_speed_mps
    );
}

#[test]
fn track_acceptance_run() {
    // Given the `track` scenario with the paper's disturbances (SPEC §5), when flown for 20 s,
    // then every tracking bound holds. Measured (1 kHz): attitude 1.22e-4 rad, |s| 1.5e-3,
    // position 2.7e-4 m, velocity 1.2e-3 m/s, final distance 2.6e-4 m.
    let out = run(&track()).unwrap();
    let s = &out.summary;
    eprintln!("{}", serde_json::to_string_pretty(s).unwrap());
    assert_tracks(s, "track");
    assert_eq!(s.guidance_ticks, 1001);
    assert_eq!(s.collisions, 0);
    assert_eq!(s.min_clearance_m, None);
    // The raw target steps of this scenario drive the rotors outside F (reported, not hidden):
    // the speed step at t = 0 and the heading steps at 2, 5, 8 s (the prototype saw −4.5…9.5 N).
    assert!(!s.thrust_constraint_ok);
    assert!(s.thrust_violation_steps > 0);
    let [lo, hi] = s.rotor_thrust_range_n;
    assert!(
        lo < 1.25 && hi > 4.0 && lo > -10.0 && hi < 15.0,
        "rotor range {lo}…{hi}"
    );
}

#[test]
fn tracking_bounds_hold_over_a_grid_of_goals_and_heading_profiles() {
    // Given goals in several directions (including straight up and a descent) and heading
    // profiles with large steps, including one across ±π that must be unwrapped, the same
    // bounds hold.
    let goals = [
        Vector3::new(20.0, 20.0, 10.0),
        Vector3::new(-15.0, 5.0, -4.0),
        Vector3::new(0.0, 0.0, 12.0),
        Vector3::new(10.0, -25.0, 0.0),
    ];
    let profiles: [&[(f64, f64)]; 3] = [
        &[(0.0, 0.0)],
        &[
            (0.0, 0.0),
            (3.0, 170f64.to_radians()),
            (7.0, (-170f64).to_radians()),
        ],
        &[(0.0, 0.5), (1.0, -1.0), (2.5, 2.5), (6.0, 0.0)],
    ];
    for goal in goals {
        for profile in profiles {
            let mut c = track();
            c.scenario.goal_r = goal;
            c.scenario.start_psi = profile[0].1;
            c.scenario.heading_profile = profile.to_vec();
            let s = run(&c).unwrap().summary;
            assert_tracks(&s, &format!("goal {goal:?}, headings {profile:?}"));
        }
    }
}

#[test]
fn heading_step_across_pi_is_flown_the_short_way() {
    // From ψ = 170° to −170°: the unwrapped target is 190°, a 20° turn; a wrapped one would
    // command −340°. With a pure heading change the yaw rate stays small.
    let mut c = track();
    c.record_every = 10;
    c.scenario.goal_r = Vector3::zeros();
    c.scenario.start_psi = 170f64.to_radians();
    c.scenario.heading_profile = vec![(0.0, 170f64.to_radians()), (1.0, (-170f64).to_radians())];
    c.scenario.duration = 4.0;
    let out = run(&c).unwrap();
    let last = out.series.last().unwrap();
    // ψ ends at 190° on the command's branch (−170° wrapped): the path went through 180°.
    assert!(
        (last.euler.z - 190f64.to_radians()).abs() < 1e-3,
        "ψ = {}",
        last.euler.z
    );
    let max_rate = out
        .series
        .iter()
        .map(|r| r.omega_b.z.abs())
        .fold(0.0, f64::max);
    assert!(
        max_rate < 1.0,
        "yaw rate {max_rate} rad/s: a 20° turn, not a 340° one"
    );
}

#[test]
fn hover_at_the_goal_without_disturbance_stays_put() {
    // Given the vehicle hovering at its goal with no disturbance, the controller commands m g
    // and (nearly) zero torque, and nothing moves. Not bit-exact: Γ⁻¹ from the LU
    // factorization carries a 1e-16 relative asymmetry, the resulting 1e-17 N·m torque makes
    // s ≠ 0, and from then on the switching term chatters at its resolution K1·δ = 5e-4.
    // Bounds: position 1e-6 m, |s| 2e-3, rotor commands within 0.25 N of m g/4 (the switching
    // torque J·2·K1 reaches the rotors as ±K1_z J_zz 2/(4c) = ±0.16 N through the yaw row).
    let mut c = track();
    c.disturbance = Arc::new(NoDisturbance);
    c.scenario.goal_r = c.scenario.start_r;
    c.scenario.heading_profile = vec![(0.0, 0.0)];
    c.scenario.duration = 5.0;
    let s = run(&c).unwrap().summary;
    assert!(s.max_position_error_m < 1e-6, "{}", s.max_position_error_m);
    assert!(s.max_sliding_norm < 2e-3, "{}", s.max_sliding_norm);
    assert!(s.final_distance_m < 1e-6, "{}", s.final_distance_m);
    assert!(s.thrust_constraint_ok);
    let [lo, hi] = s.rotor_thrust_range_n;
    assert!(
        (lo - 9.81 / 4.0).abs() < 0.25 && (hi - 9.81 / 4.0).abs() < 0.25,
        "{lo}…{hi}"
    );
}

#[test]
fn general_h_three_tracks_with_a_smoother_reference() {
    // h = 3: a 4th-order position filter and a 3rd-order heading filter, a third-order observer
    // (gains Λ^p = (6, 5, 3, 1.5), γ_p = 1). The reference is smoother, so the rotor commands
    // stay much closer to F (measured 0.74…4.42 N against −4.4…9.4 N for h = 2), and the same
    // tracking bounds hold (measured attitude 1.5e-4 rad).
    let mut c = track();
    // One h for the controller and the guidance's filters (`control.gains`).
    c.control.gains.h = 3;
    c.control.observer = DifferentiatorGains::uniform(&[6.0, 5.0, 3.0, 1.5], 1.0);
    let s = run(&c).unwrap().summary;
    assert_tracks(&s, "h = 3");
    let [lo, hi] = s.rotor_thrust_range_n;
    assert!(lo > 0.5 && hi < 5.0, "rotor range {lo}…{hi}");
}

#[test]
fn errors_shrink_with_the_control_step() {
    // The remaining errors come from the discretization (zero-order hold, discrete switching):
    // halving the step at least roughly halves |s| and the position error (measured at 0.5, 1,
    // 2 kHz: |s| 3.3e-3, 1.5e-3, 7.8e-4; position 5.2e-4, 2.7e-4, 1.4e-4 m).
    let at = |hz: u32| {
        let mut c = track();
        c.control_rate_hz = hz;
        run(&c).unwrap().summary
    };
    let (a, b, c) = (at(500), at(1000), at(2000));
    assert!(
        b.max_sliding_norm < 0.6 * a.max_sliding_norm
            && c.max_sliding_norm < 0.6 * b.max_sliding_norm
    );
    assert!(b.max_position_error_m < 0.6 * a.max_position_error_m);
    assert!(c.max_position_error_m < 0.6 * b.max_position_error_m);
}

#[test]
fn an_unflyable_command_stops_the_run_with_the_reason() {
    // Given a fast filter (τ_p = 0.1 s) and a dive to a goal 20 m below, the force command
    // points down within the first 0.2 s: the run stops there and `failed` says why, instead
    // of flying NaNs.
    let mut c = track();
    c.guidance.tau_p = 0.1;
    c.scenario.goal_r = Vector3::new(0.0, 0.0, -20.0);
    let s = run(&c).unwrap().summary;
    let f = s.failed.expect("the run stops");
    assert_eq!(f.kind, ccoguide::sim::closed_loop::FailureKind::Command);
    assert!(f.message.contains("upright thrust axis"), "{f}");
    assert!(f.t > 0.0 && f.t < 0.2, "{f}");
    assert!(s.guidance_ticks < 20);
}

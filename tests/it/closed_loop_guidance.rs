//! Closed loops through the guidance: `track` in robust mode and `paper-mc` in every mode.

use ccoguide::guidance::Mode;
use ccoguide::sim::closed_loop::{SimConfig, SimMode, run};
use ccoguide::sim::scenario::ScenarioKind;

#[test]
fn track_in_robust_mode_keeps_every_constraint_and_tracks() {
    // Given `track` flown by the robust guidance (rotors saturated in the plant, every command
    // outside F counted), the rotor commands stay in F, the speed under 5 m/s, the tracking
    // bounds of the foundation hold, and the vehicle ends near the goal.
    let mut c = SimConfig::new(ScenarioKind::Track, 0, SimMode::Robust);
    c.record_every = 0;
    let s = run(&c).unwrap().summary;
    eprintln!("{}", serde_json::to_string_pretty(&s).unwrap());
    assert!(
        s.thrust_constraint_ok,
        "rotor commands left F on {} steps",
        s.thrust_violation_steps
    );
    assert!(s.velocity_constraint_ok && s.max_speed_mps <= 5.0);
    assert!(
        s.max_attitude_error_rad <= 1e-3,
        "{}",
        s.max_attitude_error_rad
    );
    assert!(s.max_sliding_norm <= 0.02, "{}", s.max_sliding_norm);
    assert!(s.max_position_error_m <= 0.01, "{}", s.max_position_error_m);
    assert!(
        s.max_velocity_error_mps <= 0.02,
        "{}",
        s.max_velocity_error_mps
    );
    assert!(
        s.final_distance_m <= 0.5,
        "final distance {}",
        s.final_distance_m
    );
}

#[test]
fn paper_mc_seeds_fly_as_the_monte_carlo_says() {
    // Given paper-mc seeds 0–2 in the three modes with the product defaults (the `default`
    // samples, τ = 2.5 s, each run's sample seed derived from its scenario seed), the figures
    // of the README for these seeds (`ccoguide sim --seed S --mode M --in-process`): the
    // robust runs are collision-free (min clearance 1.50, 2.81, 4.13 m) with the speed in V
    // and every rotor command in F, and reach the goal on seeds 0 and 2 (final distance 0.33,
    // 0.63, 0.01 m); robust-no-thrust never collides; the original CCO collides once on seed 1
    // (min clearance 0.16, −0.12, 0.12 m); the modes without the thrust test leave F. (A run
    // the controller cannot fly would stop with its reason in `failed`: none of these seeds.)
    let mut collisions = std::collections::BTreeMap::new();
    for mode in Mode::ALL {
        for seed in 0..3 {
            let mut c = SimConfig::new(ScenarioKind::PaperMc, seed, mode.into());
            c.record_every = 0;
            let s = run(&c).unwrap().summary;
            assert!(
                s.failed.is_none(),
                "{} seed {seed}: {:?}",
                mode.name(),
                s.failed
            );
            eprintln!(
                "{:>16} seed {seed}: collisions {} (>5 cm: {}), min clearance {:.2} m, final {:.2} m, thrust ok {}, speed ok {}, ticks {:?}, p50 {:.0} µs",
                mode.name(),
                s.collisions,
                s.collisions_5cm,
                s.min_clearance_m.unwrap(),
                s.final_distance_m,
                s.thrust_constraint_ok,
                s.velocity_constraint_ok,
                s.outcomes,
                s.guidance_p50_us
            );
            assert_eq!(s.guidance_ticks, 1001);
            collisions.insert((mode.name(), seed), s.collisions);
            match mode {
                Mode::Robust => {
                    assert_eq!(s.collisions, 0, "robust seed {seed}");
                    assert!(
                        s.thrust_constraint_ok,
                        "seed {seed}: {} steps outside F",
                        s.thrust_violation_steps
                    );
                    assert!(
                        s.velocity_constraint_ok,
                        "seed {seed}: speed {}",
                        s.max_speed_mps
                    );
                    if seed != 1 {
                        assert!(
                            s.final_distance_m < 0.5,
                            "robust seed {seed}: {}",
                            s.final_distance_m
                        );
                        assert!(s.time_to_goal_s.is_some());
                    }
                }
                Mode::RobustNoThrust => {
                    assert!(
                        s.velocity_constraint_ok,
                        "seed {seed}: speed {}",
                        s.max_speed_mps
                    );
                    assert!(!s.thrust_constraint_ok);
                }
                Mode::OriginalCco => assert!(!s.thrust_constraint_ok),
            }
        }
    }
    let expected = [
        (("robust", 0), 0),
        (("robust", 1), 0),
        (("robust", 2), 0),
        (("robust-no-thrust", 0), 0),
        (("robust-no-thrust", 1), 0),
        (("robust-no-thrust", 2), 0),
        (("original-cco", 0), 0),
        (("original-cco", 1), 1),
        (("original-cco", 2), 0),
    ];
    assert_eq!(collisions, expected.into_iter().collect(), "{collisions:?}");
}

//! Closed loops through the guidance: `track` in robust mode and `paper-mc` in every mode.

use ccoguide::guidance::Mode;
use ccoguide::sim::closed_loop::{FailureKind, SimConfig, SimMode, run};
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
fn paper_mc_runs_in_every_mode() {
    // Given paper-mc seeds 0–2 in the three modes, the robust runs complete with the rotor
    // commands in F and, with the robust-no-thrust runs, the speed in V (the sample ball is
    // V ⊖ B(0, ε^v)). The modes without the thrust test may ask for a manoeuvre no attitude
    // command can fly (a pitch command at the 1-2-3 singularity): such a run stops with the
    // reason, which is recorded, not hidden. The collision figures are printed for the record.
    for mode in Mode::ALL {
        let mut total_collisions = 0;
        for seed in 0..3 {
            let mut c = SimConfig::new(ScenarioKind::PaperMc, seed, mode.into());
            c.record_every = 0;
            let s = run(&c).unwrap().summary;
            if let Some(f) = &s.failed {
                assert!(!mode.checks_thrust(), "{} seed {seed}: {f}", mode.name());
                assert_eq!(f.kind, FailureKind::Command, "{f}");
                eprintln!("{:>16} seed {seed}: stopped: {f}", mode.name());
                continue;
            }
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
            total_collisions += s.collisions;
            assert_eq!(s.guidance_ticks, 1001);
            if mode == Mode::Robust {
                assert!(
                    s.thrust_constraint_ok,
                    "seed {seed}: {} steps outside F",
                    s.thrust_violation_steps
                );
            }
            if mode != Mode::OriginalCco {
                assert!(
                    s.velocity_constraint_ok,
                    "seed {seed}: speed {}",
                    s.max_speed_mps
                );
            }
        }
        eprintln!(
            "{}: {total_collisions} collisions over 3 seeds",
            mode.name()
        );
    }
}

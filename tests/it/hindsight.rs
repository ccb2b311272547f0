//! The hindsight classification of a collision (`sim::hindsight`): hand-made cases that must be
//! `avoidable` and `trapped`, the witness checked against an independent prediction, and the
//! classes as closed loops and the Monte Carlo write them.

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
    let (mut params, gains) = ScenarioKind::PaperMc.spec().flight_params(None).unwrap();
    // The horizon the hand-made cases were laid out for.
    params.horizon = 2.5;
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

#[test]
fn slow_the_monte_carlo_writes_the_fallback_and_class_columns() {
    // Given paper-mc seeds 0–2 with the paper's samples, τ = 5 s and the grid t_col in robust
    // and original-cco mode (every robust run and original-cco seed 1 collide), runs.csv carries
    // fallback_ticks and longest_fallback_s for every run and, for exactly the collided ones,
    // fallback_before_contact_s, speed_at_contact_mps and collision_class (all `avoidable`
    // here: from the start of their long fallback stretches a clear target existed; the
    // hand-made cases above cover `trapped`); the table's avoidable and trapped rates add up
    // to CR, each with its Wilson
    // interval; `sim` of a run writes the same fields in its summary; the collided run's MCAP
    // file says the class on /log; and two shards merge to the whole run's table.json and
    // runs.csv (timing fields aside), classes included.
    use ccoguide::sim::closed_loop::run;
    use ccoguide::sim::montecarlo::{McapRuns, MonteCarloConfig, montecarlo, wilson95, write};
    use ccoguide::sim::suite::{Merged, Shard, merge};
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("hindsight_mc");
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = MonteCarloConfig {
        runs: 3,
        modes: vec![Mode::Robust, Mode::OriginalCco],
        samples: ccoguide::guidance::samples::SamplePreset::Paper,
        // The grid t_col: the earlier rule, under which these runs collide.
        params: GuidanceParams {
            fallback: ccoguide::guidance::Fallback::Grid,
            ..GuidanceParams::paper()
        },
        mcap: McapRuns::Collided,
        mcap_dir: Some(dir.join("mcap")),
        ..MonteCarloConfig::default()
    };
    let mc = montecarlo(&cfg, &|_, _, _| {}).unwrap();
    write(&dir, &mc).unwrap();
    let mut rd = csv::Reader::from_path(dir.join("runs.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(str::to_owned).collect();
    let at = |n: &str| {
        header
            .iter()
            .position(|h| h == n)
            .unwrap_or_else(|| panic!("runs.csv lacks {n}"))
    };
    let mut classes = Vec::new();
    for rec in rd.records() {
        let rec = rec.unwrap();
        let collided = rec[at("collisions")].parse::<u32>().unwrap() > 0;
        let ticks: u64 = rec[at("fallback_ticks")].parse().unwrap();
        let longest: f64 = rec[at("longest_fallback_s")].parse().unwrap();
        // The longest stretch is at most every fallback tick, at 50 Hz.
        assert!(longest <= ticks as f64 * 0.02 + 1e-9 && (ticks == 0) == (longest == 0.0));
        for col in [
            "fallback_before_contact_s",
            "speed_at_contact_mps",
            "collision_class",
        ] {
            assert_eq!(!rec[at(col)].is_empty(), collided, "{col}: {:?}", &rec);
        }
        if collided {
            let before: f64 = rec[at("fallback_before_contact_s")].parse().unwrap();
            assert!(before <= longest + 1e-9);
            assert!(rec[at("speed_at_contact_mps")].parse::<f64>().unwrap() > 0.0);
            classes.push(rec[at("collision_class")].to_owned());
        }
    }
    assert_eq!(classes.len(), 4, "{classes:?}");
    assert!(classes.iter().all(|c| c == "avoidable"), "{classes:?}");
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap();
    for (mode, m) in t["modes"].as_object().unwrap() {
        let f = |k: &str| m[k].as_f64().unwrap_or_else(|| panic!("{mode}: {k}"));
        let n = m["completed_runs"].as_u64().unwrap() as usize;
        let (a, tr) = (f("collision_rate_avoidable"), f("collision_rate_trapped"));
        assert!((a + tr - f("collision_rate")).abs() < 1e-12, "{mode}");
        let k = (a * n as f64).round() as usize;
        assert_eq!(
            m["collision_rate_avoidable_ci95"],
            serde_json::json!(wilson95(k, n))
        );
        assert!(m["collision_rate_trapped_ci95"].is_array());
        assert!(f("fallback_ticks_mean") >= 0.0 && f("longest_fallback_s_p50") >= 0.0);
    }
    let md = std::fs::read_to_string(dir.join("table.md")).unwrap();
    assert!(md.contains("CR avoidable · trapped"));
    // Each collided run replayed alone gives the same fields; its summary's counts agree.
    for (k, r) in mc.runs.iter().enumerate() {
        let mode = cfg.modes[k / cfg.runs];
        let s = run(&cfg.sim_config(mode, k % cfg.runs).unwrap())
            .unwrap()
            .summary;
        assert_eq!(
            s.fallback_ticks,
            s.outcomes.max_time_to_collision + s.outcomes.no_feasible_sample
        );
        assert_eq!(
            (
                s.fallback_ticks,
                s.longest_fallback_s,
                s.fallback_before_contact_s,
                s.speed_at_contact_mps,
                s.collision_class
            ),
            (
                r.fallback_ticks,
                r.longest_fallback_s,
                r.fallback_before_contact_s,
                r.speed_at_contact_mps,
                r.collision_class
            ),
            "run {k}"
        );
        // The MCAP of a collided run ends with the class on /log.
        if let Some(class) = r.collision_class {
            let file = dir.join(format!("mcap/{}-seed{}.mcap", r.mode, r.seed));
            let topics = crate::viz::read_mcap(&file);
            let want = format!("collision_class {class}");
            let logged = topics["/log"]
                .2
                .iter()
                .any(|(_, data)| String::from_utf8_lossy(data).contains(&want));
            assert!(logged, "{} lacks {want:?} on /log", file.display());
        }
    }
    // Shards 0/2 and 1/2, merged: the whole run's table and runs.
    let dirs: Vec<std::path::PathBuf> = (0..2)
        .map(|index| {
            let shard = Shard { index, count: 2 };
            let c = MonteCarloConfig {
                shard: Some(shard),
                mcap: McapRuns::None,
                ..cfg.clone()
            };
            let d = shard.dir(&dir);
            write(&d, &montecarlo(&c, &|_, _, _| {}).unwrap()).unwrap();
            d
        })
        .collect();
    let Merged::One(merged) = merge(&dirs).unwrap() else {
        panic!("one scenario merges to one table")
    };
    let untimed_table = |t: &ccoguide::sim::montecarlo::Table| {
        let mut v = serde_json::to_value(t).unwrap();
        v.as_object_mut().unwrap().remove("wall_s");
        for m in v["modes"].as_object_mut().unwrap().values_mut() {
            m.as_object_mut().unwrap().remove("guidance_p50_us");
        }
        v
    };
    assert_eq!(untimed_table(&merged.table), untimed_table(&mc.table));
    let untimed_runs = |runs: &[ccoguide::sim::montecarlo::RunRecord]| -> Vec<_> {
        runs.iter()
            .map(|r| {
                (
                    r.seed,
                    r.mode.clone(),
                    r.collisions,
                    r.fallback_ticks,
                    r.longest_fallback_s,
                    r.fallback_before_contact_s,
                    r.speed_at_contact_mps,
                    r.collision_class,
                    r.failure_kind,
                )
            })
            .collect()
    };
    assert_eq!(untimed_runs(&merged.runs), untimed_runs(&mc.runs));
}

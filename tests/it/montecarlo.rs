//! `montecarlo`: deterministic whatever the thread count, the same on the CPU and in GPU
//! lockstep, runs replayable alone with `sim`, failures recorded, the SPEC §5 outputs.

use ccoguide::guidance::Mode;
use ccoguide::guidance::backend::BackendKind;
use ccoguide::guidance::samples::SamplePreset;
use ccoguide::sim::closed_loop::run;
use ccoguide::sim::montecarlo::{
    ModeStats, MonteCarlo, MonteCarloConfig, RunRecord, montecarlo, wilson95, write,
};

/// Six runs per mode of the paper's set-up (its samples, τ = 5 s).
fn config(threads: usize, backend: BackendKind) -> MonteCarloConfig {
    MonteCarloConfig {
        runs: 6,
        samples: SamplePreset::Paper,
        params: ccoguide::guidance::GuidanceParams::paper(),
        seed: 0,
        threads,
        backend,
        ..MonteCarloConfig::default()
    }
}

/// The table without its timing fields.
fn untimed(mc: &MonteCarlo) -> serde_json::Value {
    let mut v = serde_json::to_value(&mc.table).unwrap();
    let o = v.as_object_mut().unwrap();
    o.remove("wall_s");
    o.remove("backend");
    for m in o["modes"].as_object_mut().unwrap().values_mut() {
        m.as_object_mut().unwrap().remove("guidance_p50_us");
    }
    v
}

/// [`untimed_runs`] without the GPU tick count (a CPU and a GPU runner fly the same runs).
fn untimed_uncounted_runs(mc: &MonteCarlo) -> Vec<serde_json::Value> {
    untimed_runs(mc)
        .into_iter()
        .map(|mut v| {
            v.as_object_mut().unwrap().remove("gpu_ticks");
            v
        })
        .collect()
}

fn untimed_runs(mc: &MonteCarlo) -> Vec<serde_json::Value> {
    mc.runs
        .iter()
        .map(|r| {
            let mut v = serde_json::to_value(r).unwrap();
            let o = v.as_object_mut().unwrap();
            o.remove("guidance_p50_us");
            o.remove("guidance_p99_us");
            v
        })
        .collect()
}

#[test]
fn slow_the_table_does_not_depend_on_the_thread_count() {
    // Given the same master seed, 1 and 2 worker threads give the same table and runs (every
    // field but the timings), byte for byte once serialized.
    let calls = std::sync::Mutex::new(Vec::new());
    let one = montecarlo(&config(1, BackendKind::Cpu), &|n, of, c| {
        calls.lock().unwrap().push((n, of, c));
    })
    .unwrap();
    // Progress: one call per run, the count reaching the total, collisions never decreasing.
    let calls = calls.into_inner().unwrap();
    assert_eq!(calls.len(), 18);
    assert!(calls.iter().all(|&(_, of, _)| of == 18));
    assert_eq!(calls.iter().map(|c| c.0).max(), Some(18));
    let collided = one
        .runs
        .iter()
        .filter(|r| r.collisions > 0 && r.failed.is_empty())
        .count();
    assert_eq!(calls.iter().map(|c| c.2).max(), Some(collided));
    assert_eq!(one.table.backend, "cpu");
    let two = montecarlo(&config(2, BackendKind::Cpu), &|_, _, _| {}).unwrap();
    assert_eq!(
        serde_json::to_string(&untimed(&one)).unwrap(),
        serde_json::to_string(&untimed(&two)).unwrap()
    );
    assert_eq!(untimed_runs(&one), untimed_runs(&two));
    // Run i of a mode is `sim --seed S+i --mode M --samples P` alone.
    let c = config(1, BackendKind::Cpu);
    for (k, r) in one.runs.iter().enumerate().step_by(5) {
        let mode = c.modes[k / c.runs];
        let s = run(&c.sim_config(mode, k % c.runs).unwrap())
            .unwrap()
            .summary;
        assert_eq!((s.seed, s.mode.as_str()), (r.seed, r.mode.as_str()));
        assert_eq!(s.collisions, r.collisions);
        assert_eq!(s.min_clearance_m, r.min_clearance_m);
        assert_eq!(s.final_distance_m, r.final_distance_m);
    }
    // The robust mode keeps both constraints in every run.
    let robust = &one.table.modes["robust"];
    assert_eq!(
        (robust.velocity_ok_rate, robust.thrust_ok_rate),
        (Some(1.0), Some(1.0))
    );
}

#[test]
fn slow_gpu_lockstep_gives_the_cpu_table() {
    // Given the same runs advanced in lockstep with every round's ticks in GPU batches, the
    // table and every run equal the CPU runner's (the sampler decides as the CPU does; an f32
    // boundary case would show here as a differing run).
    if !crate::common::gpu_available("the GPU lockstep Monte Carlo") {
        return;
    }
    let gpu = montecarlo(&config(0, BackendKind::Gpu), &|_, _, _| {}).unwrap();
    let cpu = montecarlo(&config(0, BackendKind::Cpu), &|_, _, _| {}).unwrap();
    // Every tick was answered on the GPU.
    assert!(
        gpu.runs
            .iter()
            .all(|r| r.gpu_ticks == r.guidance_ticks && r.gpu_ticks > 0)
    );
    assert_eq!(gpu.table.backend, "gpu");
    assert_eq!(untimed_uncounted_runs(&gpu), untimed_uncounted_runs(&cpu));
    assert_eq!(untimed(&gpu), untimed(&cpu));
}

#[test]
fn the_outputs_hold_the_spec_fields() {
    let cfg = MonteCarloConfig {
        runs: 2,
        modes: vec![Mode::Robust, Mode::OriginalCco],
        samples: SamplePreset::Paper,
        ..MonteCarloConfig::default()
    };
    let mc = montecarlo(&cfg, &|_, _, _| {}).unwrap();
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mc_outputs");
    let _ = std::fs::remove_dir_all(&dir);
    let files = write(&dir, &mc).unwrap();
    for f in [
        "table.json",
        "table.md",
        "runs.csv",
        "collision_rate.png",
        "min_clearance.png",
        "goal_reached.png",
    ] {
        assert!(files.contains(&dir.join(f)), "{f} not written");
    }
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap();
    for k in [
        "runs", "scenario", "seed", "samples", "backend", "wall_s", "modes",
    ] {
        assert!(t.get(k).is_some(), "table.json lacks {k}");
    }
    for k in [
        "collision_rate",
        "collision_rate_ci95",
        "collision_rate_5cm",
        "aci",
        "velocity_ok_rate",
        "thrust_ok_rate",
        "failed_runs",
        "min_clearance_m",
        "goal_reached_rate",
        "time_to_goal_p50_s",
        "guidance_p50_us",
    ] {
        assert!(
            t["modes"]["robust"].get(k).is_some(),
            "modes.robust lacks {k}"
        );
    }
    let csv = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    assert!(csv.starts_with("seed,mode,preset,collisions,collisions_5cm,min_clearance_m,max_speed_mps,velocity_ok,thrust_ok,failed,final_distance_m,time_to_goal_s,guidance_p50_us,guidance_p99_us"));
    assert_eq!(csv.lines().count(), 1 + 4);
    let md = std::fs::read_to_string(dir.join("table.md")).unwrap();
    assert!(md.contains("paper CR") && md.contains("`robust`"));
    // The modes in the order given (robust before original-cco, not alphabetical), in
    // table.json (recorded in mode_order), table.md and runs.csv.
    let text = std::fs::read_to_string(dir.join("table.json")).unwrap();
    assert!(text.find("\"robust\": {").unwrap() < text.find("\"original-cco\": {").unwrap());
    assert_eq!(
        t["mode_order"],
        serde_json::json!(["robust", "original-cco"])
    );
    assert!(md.find("`robust`").unwrap() < md.find("`original-cco`").unwrap());
    assert!(csv.lines().nth(1).unwrap().contains(",robust,"));
}

#[test]
fn a_run_that_cannot_go_on_is_recorded_and_the_rest_go_on() {
    // Given `fast` seeds 4 and 5 in robust-no-thrust mode (no thrust test: seed 5 asks for an
    // acceleration beyond g downward at t = 1.7 s, a force command no attitude can fly), run
    // 5 is recorded as failed with its reason and run 4 completes; the rates are over run 4.
    // Alone, seed 5 is a mode whose runs all failed: its rates are null.
    let cfg = |seed, runs| MonteCarloConfig {
        runs,
        seed,
        modes: vec![Mode::RobustNoThrust],
        ..MonteCarloConfig::for_scenario(ccoguide::sim::scenario::ScenarioKind::Fast.spec())
            .unwrap()
    };
    let mc = montecarlo(&cfg(4, 2), &|_, _, _| {}).unwrap();
    let m = &mc.table.modes["robust-no-thrust"];
    assert_eq!((m.completed_runs, m.failed_runs), (1, 1));
    assert!(mc.runs[0].failed.is_empty());
    assert!(
        mc.runs[1].failed.contains("force command"),
        "{}",
        mc.runs[1].failed
    );
    assert!(m.collision_rate.is_some());
    let alone = montecarlo(&cfg(5, 1), &|_, _, _| {}).unwrap();
    let m = &alone.table.modes["robust-no-thrust"];
    assert_eq!(
        (m.completed_runs, m.collision_rate, m.goal_reached_rate),
        (0, None, None)
    );
}

#[test]
fn a_mode_whose_runs_all_failed_has_null_rates() {
    // Given two runs that both failed, every rate and interval is null (not 0), the failures
    // are counted, and the table says "—".
    let failed = RunRecord {
        seed: 0,
        mode: "robust".into(),
        preset: "default".into(),
        collisions: 0,
        collisions_5cm: 0,
        min_clearance_m: None,
        max_speed_mps: 0.0,
        velocity_ok: true,
        thrust_ok: true,
        failed: "command at t = 0.1 s: a pitch at the singularity".into(),
        final_distance_m: 30.0,
        time_to_goal_s: None,
        guidance_p50_us: 0.0,
        guidance_p99_us: 0.0,
        guidance_ticks: 5,
        gpu_ticks: 0,
        scenario: "paper-mc".into(),
        sample_seed: 1,
        failure_kind: Some(ccoguide::sim::closed_loop::FailureKind::Command),
        fallback_ticks: 0,
        escalated_ticks: 0,
        longest_fallback_s: 0.0,
        fallback_before_contact_s: None,
        speed_at_contact_mps: None,
        collision_class: None,
    };
    let m = ModeStats::of(&[failed.clone(), RunRecord { seed: 1, ..failed }]);
    assert_eq!((m.completed_runs, m.failed_runs), (0, 2));
    let v = serde_json::to_value(&m).unwrap();
    for k in [
        "collision_rate",
        "collision_rate_ci95",
        "collision_rate_5cm",
        "velocity_ok_rate",
        "thrust_ok_rate",
        "goal_reached_rate",
        "goal_reached_rate_ci95",
    ] {
        assert!(v[k].is_null(), "{k} = {}", v[k]);
    }
}

#[test]
fn gpu_lockstep_gives_the_cpu_runs_on_the_hexarotor() {
    // Given `hexa` (the 6-rotor hex-x: the thrust kernels specialized for 6 rotors, the
    // allocation a pseudo-inverse) for 8 s, 4 runs in robust and robust-no-thrust mode, the
    // GPU lockstep runner flies every run as the CPU runner does (every field but timings and
    // the GPU tick count), except a run where f32 decided a tick near a boundary otherwise (a
    // closed loop then flies on differently; checked tick by tick below): CPU ≡ GPU on n_r = 6.
    let mut spec = ccoguide::sim::scenario::ScenarioKind::Hexa.spec();
    spec.duration = 8.0;
    let cfg = |backend| MonteCarloConfig {
        runs: 4,
        modes: vec![Mode::Robust, Mode::RobustNoThrust],
        backend,
        ..MonteCarloConfig::for_scenario(spec.clone()).unwrap()
    };
    let Some(mut sampler) = crate::common::gpu_sampler("the GPU lockstep on the hexarotor") else {
        return;
    };
    let gpu = montecarlo(&cfg(BackendKind::Gpu), &|_, _, _| {}).unwrap();
    let cpu = montecarlo(&cfg(BackendKind::Cpu), &|_, _, _| {}).unwrap();
    assert!(
        gpu.runs
            .iter()
            .all(|r| r.gpu_ticks == r.guidance_ticks && r.gpu_ticks > 0)
    );
    // A run flown differently must be explained by f32: replayed on the CPU with each tick
    // solved again on the GPU, every disagreement lies within the equivalence tests'
    // tolerances (`shadow_run` panics otherwise) and some selection differed near a boundary.
    let (g_runs, c_runs) = (untimed_uncounted_runs(&gpu), untimed_uncounted_runs(&cpu));
    let mut differing = 0;
    for (k, (a, b)) in g_runs.iter().zip(&c_runs).enumerate() {
        if a != b {
            differing += 1;
            let c = cfg(BackendKind::Cpu);
            let (mode, i) = (c.modes[k / c.runs], k % c.runs);
            let what = format!("hexa {mode:?} run {i}");
            let (_, near) = crate::cpu_gpu_equivalence::shadow_run(
                c.sim_config(mode, i).unwrap(),
                &mut sampler,
                &what,
            );
            assert!(
                near > 0,
                "{what}: flown differently on the GPU with no tick near a boundary"
            );
        }
    }
    eprintln!(
        "hexa lockstep: {differing} of {} runs flown differently, each near a boundary",
        g_runs.len()
    );
    if differing == 0 {
        assert_eq!(untimed(&gpu), untimed(&cpu));
    }
    // The robust runs kept the rotors in F: the 6-rotor thrust test was at work.
    assert_eq!(cpu.table.modes["robust"].thrust_ok_rate, Some(1.0));
}

#[test]
fn wilson_intervals_match_their_closed_form() {
    // Reference values of the 95 % Wilson score interval (z = 1.96), to 1e-4.
    let close = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4;
    assert!(
        close(wilson95(0, 100), [0.0, 0.0370]),
        "{:?}",
        wilson95(0, 100)
    );
    assert!(
        close(wilson95(25, 100), [0.1755, 0.3430]),
        "{:?}",
        wilson95(25, 100)
    );
    assert!(
        close(wilson95(100, 100), [0.9630, 1.0]),
        "{:?}",
        wilson95(100, 100)
    );
    assert_eq!(wilson95(0, 0), [0.0, 1.0]);
}

#[test]
fn robust_runs_with_an_empty_rotor_band_fail_as_such_and_the_rest_go_on() {
    // Given `gusty` (quad-x under 3× the paper's bounds: every rotor's tightened band is
    // empty) for 1 s, 2 runs in robust and robust-no-thrust mode, on the CPU runner and in GPU
    // lockstep: each robust run is refused before it flies — failed, kind empty_rotor_band, the
    // reason naming the rotor, no recording — and counted in failed_runs (null rates), while
    // the robust-no-thrust runs fly; runs.csv shows the kind.
    let mut spec = ccoguide::sim::scenario::ScenarioKind::Gusty.spec();
    spec.duration = 1.0;
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mc_empty_band");
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = |backend| MonteCarloConfig {
        runs: 2,
        modes: vec![Mode::Robust, Mode::RobustNoThrust],
        backend,
        mcap: ccoguide::sim::montecarlo::McapRuns::All,
        mcap_dir: Some(dir.join("mcap")),
        ..MonteCarloConfig::for_scenario(spec.clone()).unwrap()
    };
    let mut backends = vec![BackendKind::Cpu];
    if crate::common::gpu_available("the GPU lockstep of refused runs") {
        backends.push(BackendKind::Gpu);
    }
    let mut tables = Vec::new();
    for backend in backends {
        let mc = montecarlo(&cfg(backend), &|_, _, _| {}).unwrap();
        let robust = &mc.table.modes["robust"];
        assert_eq!((robust.completed_runs, robust.failed_runs), (0, 2));
        assert_eq!(robust.collision_rate, None);
        let other = &mc.table.modes["robust-no-thrust"];
        assert_eq!((other.completed_runs, other.failed_runs), (2, 0));
        for r in &mc.runs[..2] {
            assert_eq!(
                r.failure_kind,
                Some(ccoguide::sim::closed_loop::FailureKind::EmptyRotorBand)
            );
            assert!(
                r.failed
                    .starts_with("empty_rotor_band at t = 0.000 s: rotor 1 of 4"),
                "{}",
                r.failed
            );
            assert_eq!(r.guidance_ticks, 0);
            assert!(
                !dir.join(format!("mcap/robust-seed{}.mcap", r.seed))
                    .exists()
            );
        }
        for r in &mc.runs[2..] {
            assert!(r.failed.is_empty() && r.failure_kind.is_none());
            assert!(r.guidance_ticks > 0);
            assert!(
                dir.join(format!("mcap/robust-no-thrust-seed{}.mcap", r.seed))
                    .exists()
            );
        }
        write(&dir, &mc).unwrap();
        let csv = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let kind = header.iter().position(|h| *h == "failure_kind").unwrap();
        let kinds: Vec<String> = csv::Reader::from_reader(csv.as_bytes())
            .records()
            .map(|r| r.unwrap()[kind].to_owned())
            .collect();
        assert_eq!(kinds, ["empty_rotor_band", "empty_rotor_band", "", ""]);
        tables.push(untimed_uncounted_runs(&mc));
    }
    // The two runners record the refused runs alike.
    if let [cpu, gpu] = &tables[..] {
        assert_eq!(cpu[..2], gpu[..2]);
    }
}

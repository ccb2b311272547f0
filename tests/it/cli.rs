//! The `ccoguide` binary: `sim` writes its outputs, `vehicle` round-trips, bad input gives one
//! clear line and a failing exit code.

use crate::common::tmp;

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ccoguide"))
}

/// Runs `cmd` and asserts success, showing stderr otherwise.
fn run_ok(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The one `error:` line of a run that exited 2 (asserting both).
fn refusal(out: &std::process::Output) -> String {
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    lines[0].to_owned()
}

#[test]
fn sim_track_writes_summary_csv_and_figures() {
    let dir = tmp("cli_sim");
    let out = run_ok(
        bin()
            .args([
                "sim",
                "--scenario",
                "track",
                "--duration",
                "3",
                "--record-every",
                "5",
                "--out",
            ])
            .arg(&dir),
    );
    // stdout is the summary as JSON; the same object is in summary.json.
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(printed, summary);
    for field in [
        "scenario",
        "seed",
        "mode",
        "duration_s",
        "collisions",
        "min_clearance_m",
        "max_speed_mps",
        "velocity_constraint_ok",
        "thrust_constraint_ok",
        "max_position_error_m",
        "max_velocity_error_mps",
        "max_attitude_error_rad",
        "max_sliding_norm",
        "final_distance_m",
        "guidance_ticks",
        "guidance_p50_us",
        "guidance_p99_us",
        "wall_s",
    ] {
        assert!(summary.get(field).is_some(), "summary lacks {field}");
    }
    assert_eq!(summary["scenario"], "track");
    assert_eq!(summary["duration_s"], 3.0);
    assert_eq!(summary["guidance_ticks"], 151);
    // CSV: header plus one row every 5 ms over 3 s.
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("t_s,r_x_m,r_y_m,r_z_m,r_cmd_x_m"));
    assert!(
        header.contains("rotor4_n")
            && header.contains("sliding_norm")
            && header.contains("fd_hat_z_n")
    );
    assert_eq!(lines.count(), 601);
    for fig in [
        "fig6b_speed.png",
        "fig6c_rotor_thrusts.png",
        "fig7a_position.png",
        "fig7b_attitude.png",
        "fig7c_force.png",
        "fig7d_torque.png",
        "fig8_sliding.png",
        "tracking_errors.png",
        "disturbance_estimate.png",
    ] {
        let bytes = std::fs::read(dir.join(fig)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{fig} is a PNG");
        assert!(bytes.len() > 10_000, "{fig} has content");
    }
}

#[test]
fn vehicle_preset_reads_back_through_sim() {
    let dir = tmp("cli_vehicle");
    let out = bin().args(["vehicle", "quad-x"]).output().unwrap();
    assert!(out.status.success());
    let file = dir.join("quad-x.json");
    std::fs::write(&file, &out.stdout).unwrap();
    run_ok(
        bin()
            .args(["sim", "--duration", "0.5", "--out"])
            .arg(dir.join("run"))
            .arg("--vehicle")
            .arg(&file),
    );
}

#[test]
fn bad_vehicle_file_is_one_clear_line() {
    let dir = tmp("cli_bad_vehicle");
    let mut json: serde_json::Value =
        serde_json::from_slice(&bin().args(["vehicle"]).output().unwrap().stdout).unwrap();
    json["mass"] = serde_json::json!(-2.0);
    let file = dir.join("bad.json");
    std::fs::write(&file, json.to_string()).unwrap();
    let out = bin()
        .args(["sim", "--duration", "0.5", "--out"])
        .arg(dir.join("run"))
        .arg("--vehicle")
        .arg(&file)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    let line = stderr
        .lines()
        .find(|l| l.starts_with("error:"))
        .expect("an error line");
    assert!(line.contains("mass") && line.contains("allowed"), "{line}");
    let out = bin()
        .args(["sim", "--vehicle", "no-such-preset"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("quad-x"));
}

#[test]
fn every_command_has_help() {
    for args in [
        vec!["--help"],
        vec!["sim", "--help"],
        vec!["solve", "--help"],
        vec!["serve", "--help"],
        vec!["calibrate", "--help"],
        vec!["info", "--help"],
        vec!["vehicle", "--help"],
        vec!["montecarlo", "--help"],
        vec!["montecarlo", "merge", "--help"],
        vec!["scenario", "--help"],
    ] {
        let out = bin().args(&args).output().unwrap();
        assert!(out.status.success(), "{args:?}");
        assert!(!out.stdout.is_empty());
    }
    let out = bin().args(["sim", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(help.contains("track") && help.contains("--out"), "{help}");
    // `sim`, `montecarlo` and `scenario` document every built-in scenario.
    for cmd in ["sim", "montecarlo", "scenario"] {
        let out = bin().args([cmd, "--help"]).output().unwrap();
        let help = String::from_utf8_lossy(&out.stdout);
        for k in ccoguide::sim::scenario::ScenarioKind::ALL {
            assert!(
                help.contains(&format!("  {} ", k.name())),
                "{cmd} --help lacks {}",
                k.name()
            );
        }
    }
}

const REQUEST: &str = r#"{
  "mode": "robust",
  "vehicle": "quad-x",
  "reference": {"position": [[0,0,0],[0,0,0],[0,0,0],[0,0,0]], "heading": [0, 0]},
  "desired": {"position": [20, 20, 10], "heading": 0.0},
  "obstacles": [{"position": [5, 5, 3], "velocity": [0, -1, 0], "radius": 0.7, "accel_bound": 1.2}],
  "samples": {"velocity": 200, "heading": 20, "seed": 7, "time_step": 0.05},
  "backend": "auto",
  "diagnostics": false
}"#;

fn solve(request: &str) -> std::process::Output {
    use std::io::Write;
    let mut child = bin()
        .arg("solve")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(request.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

#[test]
fn solve_answers_the_spec_request() {
    let out = solve(REQUEST);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for f in [
        "target_velocity",
        "target_heading",
        "outcome",
        "time_to_collision",
        "counts",
        "backend",
        "adapter",
        "elapsed_us",
    ] {
        assert!(r.get(f).is_some(), "response lacks {f}: {r}");
    }
    assert_eq!(r["target_velocity"].as_array().unwrap().len(), 3);
    assert_eq!(r["counts"]["heading_samples"], 20 + 9);
    // `auto` answers on a hardware GPU when one exists, naming it, else on the CPU (a CPU
    // driver such as lavapipe is not taken); `cpu` on the CPU.
    match r["backend"].as_str() {
        Some("gpu") => assert!(r["adapter"].is_string()),
        Some("cpu") => assert!(r["adapter"].is_null()),
        other => panic!("backend {other:?}"),
    }
    let out = solve(&REQUEST.replace("\"backend\": \"auto\"", "\"backend\": \"cpu\""));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["backend"], "cpu");
    assert!(r["adapter"].is_null());
    // With diagnostics: the per-sample arrays, one entry per velocity sample.
    let out = solve(&REQUEST.replace("\"diagnostics\": false", "\"diagnostics\": true"));
    assert!(out.status.success());
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let n = r["counts"]["velocity_samples"].as_u64().unwrap() as usize;
    for f in [
        "velocity_samples",
        "in_cco",
        "t_col",
        "first_feasible_heading",
    ] {
        assert_eq!(r[f].as_array().unwrap().len(), n, "{f}");
    }
    assert!(r["counts"]["feasible_pairs"].is_u64());
    assert!(r.get("preferred_velocity").is_some() && r.get("heading_samples").is_some());
}

#[test]
fn bad_requests_exit_2_naming_the_field() {
    let cases: &[(&str, &str, &str)] = &[
        ("\"radius\": 0.7", "\"radius\": -0.7", "obstacles[0].radius"),
        (
            "\"time_step\": 0.05",
            "\"time_step\": -0.05",
            "samples.time_step",
        ),
        ("\"seed\": 7", "\"seed\": 7, \"colour\": 1", "colour"),
        (
            "\"heading\": [0, 0]",
            "\"heading\": [0]",
            "reference.heading",
        ),
        (
            "[[0,0,0],[0,0,0],[0,0,0],[0,0,0]]",
            "[[0,0,0],[0,0,0],[0,0,0]]",
            "reference.position",
        ),
        (
            "\"velocity\": 200",
            "\"velocity\": 100000",
            "samples.velocity",
        ),
        ("\"heading\": 20", "\"heading\": 0", "samples.heading"),
        ("\"mode\": \"robust\"", "\"mode\": \"fast\"", "mode"),
        (
            "\"position\": [20, 20, 10]",
            "\"position\": [20, 20, 1e999]",
            "desired.position",
        ),
        (
            "\"vehicle\": \"quad-x\"",
            "\"vehicle\": \"hexa\"",
            "vehicle",
        ),
        (
            "\"backend\": \"auto\"",
            "\"backend\": \"auto\", \"params\": {\"tau_p\": -1}",
            "params.tau_p",
        ),
        (
            "\"backend\": \"auto\"",
            "\"backend\": \"auto\", \"params\": {\"warp\": 9}",
            "params.warp",
        ),
        (
            "\"vehicle\": \"quad-x\"",
            "\"vehicle\": {\"mass\": 1.0, \"colour\": 2}",
            "vehicle.colour",
        ),
        (
            "\"velocity\": 200",
            "\"velocity\": [[1, 0, 0], [9, 0, 0]]",
            "samples.velocity[1]",
        ),
        (
            "\"backend\": \"auto\"",
            "\"backend\": \"auto\", \"previous_target\": {\"velocity\": [50, 0, 0], \"heading\": 0}",
            "previous_target.velocity",
        ),
        (
            "\"time_step\": 0.05",
            "\"time_step\": 0.07",
            "samples.time_step",
        ),
        (
            "\"backend\": \"auto\"",
            "\"backend\": \"auto\", \"params\": {\"fallback\": \"nearest\"}",
            "params.fallback",
        ),
    ];
    for (from, to, field) in cases {
        let req = REQUEST.replacen(from, to, 1);
        assert_ne!(req, REQUEST, "the case {to} applies");
        let out = solve(&req);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{to}: {}",
            String::from_utf8_lossy(&out.stdout)
        );
        let err = String::from_utf8_lossy(&out.stderr);
        let line = err.lines().find(|l| l.starts_with("error:")).unwrap_or("");
        assert!(line.contains(field), "{to}: {line}");
        assert_eq!(err.lines().filter(|l| l.starts_with("error:")).count(), 1);
    }
}

/// A robust solve request with nothing certifiable: six obstacles closing in on a vehicle at
/// rest from ±x, ±y, ±z, with `params.fallback` = `fallback`.
fn closing_in_request(fallback: &str) -> String {
    let obstacles: Vec<String> = [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ]
    .iter()
    .map(|d| {
        format!(
            r#"{{"position": [{}, {}, {}], "velocity": [{}, {}, {}], "radius": 1.5, "accel_bound": 1.0}}"#,
            4.0 * d[0],
            4.0 * d[1],
            4.0 * d[2],
            -2.0 * d[0],
            -2.0 * d[1],
            -2.0 * d[2]
        )
    })
    .collect();
    format!(
        r#"{{"mode": "robust", "vehicle": "quad-x",
 "reference": {{"position": [[0,0,0],[0,0,0],[0,0,0],[0,0,0]], "heading": [0, 0]}},
 "desired": {{"position": [20, 20, 10], "heading": 0.0}},
 "obstacles": [{}],
 "samples": {{"velocity": 200, "heading": 20, "seed": 7, "time_step": 0.05}},
 "backend": "cpu", "params": {{"fallback": "{fallback}"}}}}"#,
        obstacles.join(", ")
    )
}

#[test]
fn the_fallback_rule_is_chosen_by_params_and_the_grid_one_flies_toward_the_goal() {
    // Given a vehicle at rest with obstacles closing in symmetrically from six sides (every
    // sample inside the CCO): `params.fallback: "continuous"` (the default) answers with a t_col
    // inside a grid interval and the sample that meets the obstacles last (holding still);
    // `"grid"` answers with the interval's start (a multiple of Δ = 0.05 s, tolerance 1e-12 s)
    // and, ties going to the lower cost, a target toward the goal.
    let answer = |fallback: &str| -> serde_json::Value {
        let out = solve(&closing_in_request(fallback));
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let (cont, grid) = (answer("continuous"), answer("grid"));
    for r in [&cont, &grid] {
        assert_eq!(r["outcome"], "max_time_to_collision", "{r}");
    }
    let t = |r: &serde_json::Value| r["time_to_collision"].as_f64().unwrap();
    let speed = |r: &serde_json::Value| {
        let v: Vec<f64> = serde_json::from_value(r["target_velocity"].clone()).unwrap();
        v.iter().map(|x| x * x).sum::<f64>().sqrt()
    };
    let k = t(&grid) / 0.05;
    assert!((k - k.round()).abs() < 1e-12, "grid t_col {}", t(&grid));
    assert!(
        t(&cont) > t(&grid) && t(&cont) < t(&grid) + 0.05,
        "{} vs {}",
        t(&cont),
        t(&grid)
    );
    // The continuous rule holds still in the symmetric trap; the grid rule's tie-break moves
    // toward the goal (20, 20, 10).
    assert!(
        speed(&cont) < speed(&grid),
        "{} vs {}",
        speed(&cont),
        speed(&grid)
    );
    let v: Vec<f64> = serde_json::from_value(grid["target_velocity"].clone()).unwrap();
    assert!(v[0] > 0.0 && v[1] > 0.0 && v[2] > 0.0, "{v:?}");
}

#[test]
fn the_fallback_flag_and_the_scenario_field_are_checked() {
    // `--fallback` takes `continuous` or `grid` and the summary says which flew (with the
    // ticks that escalated); anything else exits 2 naming the flag. A scenario file's
    // `fallback` is checked as the file is read (exit 2, one line naming it).
    for (flag, want) in [(None, "continuous"), (Some("grid"), "grid")] {
        let dir = tmp(&format!("cli_fallback_{want}"));
        let mut cmd = bin();
        cmd.args(["sim", "--duration", "1", "--mcap", "none", "--out"])
            .arg(&dir);
        if let Some(f) = flag {
            cmd.args(["--fallback", f]);
        }
        let summary: serde_json::Value = serde_json::from_slice(&run_ok(&mut cmd).stdout).unwrap();
        assert_eq!(summary["fallback"], want, "{summary}");
        assert!(summary["escalated_ticks"].is_u64(), "{summary}");
    }
    let out = bin()
        .args(["sim", "--fallback", "nearest", "--out"])
        .arg(std::env::temp_dir().join("ccoguide-fallback-flag"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--fallback"));
    let dir = std::env::temp_dir().join(format!("ccoguide-fallback-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.json");
    let text = String::from_utf8(run_ok(bin().args(["scenario", "paper-mc"])).stdout).unwrap();
    let bad = text.replace("\"fallback\": \"continuous\"", "\"fallback\": \"nearest\"");
    assert_ne!(bad, text, "the printed scenario holds its fallback");
    std::fs::write(&file, bad).unwrap();
    let out = bin()
        .args(["sim", "--scenario"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let line = refusal(&out);
    assert!(line.contains("fallback"), "{line}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn local_and_escalate_override_the_preset_and_are_checked() {
    // `montecarlo --local N --escalate E` flies the preset with those counts (table.json says
    // so, and the title names the escalation); a factor past the library's 64 exits 2 naming
    // samples.escalate before anything flies.
    let dir = tmp("cli_local_escalate");
    run_ok(
        bin()
            .args([
                "montecarlo",
                "--runs",
                "1",
                "--modes",
                "robust",
                "--local",
                "300",
                "--escalate",
                "2",
                "--mcap",
                "none",
                "--out",
            ])
            .arg(&dir),
    );
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap();
    assert_eq!(t["samples"]["local"], 300, "{}", t["samples"]);
    assert_eq!(t["samples"]["escalate"], 2, "{}", t["samples"]);
    let md = std::fs::read_to_string(dir.join("table.md")).unwrap();
    assert!(
        md.contains("300 local") && md.contains("escalation 2×"),
        "{md}"
    );
    let out = bin()
        .args(["montecarlo", "--runs", "1", "--escalate", "100", "--out"])
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.lines()
            .any(|l| l.starts_with("error:") && l.contains("samples.escalate")),
        "{err}"
    );
}

/// `summary.json` of `ccoguide sim --seed 3 --mode robust` with `extra` flags, timings removed.
fn sim_summary(name: &str, extra: &[&str]) -> serde_json::Value {
    let dir = tmp(name);
    run_ok(
        bin()
            .args([
                "sim",
                "--seed",
                "3",
                "--mode",
                "robust",
                "--record-every",
                "100",
            ])
            .args(extra)
            .arg("--out")
            .arg(&dir),
    );
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for k in ["guidance_p50_us", "guidance_p99_us", "wall_s"] {
        v.as_object_mut()
            .unwrap()
            .remove(k)
            .expect("a timing field");
    }
    v
}

#[test]
fn sim_answers_alike_over_http_in_process_and_a_running_service() {
    // Given `sim --seed 3 --mode robust` over its own loopback service (the default), with
    // --in-process, and with --service URL against a separate `ccoguide serve`, the three
    // summaries are identical but for the timings.
    use std::io::BufRead;
    let mut serve = bin()
        .args(["serve", "--addr", "127.0.0.1:0", "--backend", "cpu"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(serve.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    let url = format!("http://{}", v["listening"].as_str().unwrap());
    let http = sim_summary("sim_http", &[]);
    let direct = sim_summary("sim_in_process", &["--in-process"]);
    let remote = sim_summary("sim_service", &["--service", &url]);
    let _ = serve.kill();
    let _ = serve.wait();
    assert_eq!(http, direct);
    assert_eq!(http, remote);
    assert_eq!(http["guidance_ticks"], 1001);
}

#[test]
fn a_montecarlo_run_replays_alone_with_sim() {
    // Given `montecarlo --runs 2 --modes robust --samples paper` with the paper's horizon, run
    // 1 (seed S + 1) is `sim --seed S+1 --mode robust --samples paper --params …` alone: the
    // same collisions, clearance and final distance.
    let dir = tmp("cli_mc");
    let params = r#"{"horizon": 5}"#;
    run_ok(
        bin()
            .args([
                "montecarlo",
                "--runs",
                "2",
                "--modes",
                "robust",
                "--samples",
                "paper",
                "--seed",
                "3",
                "--params",
                params,
                "--out",
            ])
            .arg(&dir),
    );
    let csv = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    let row: Vec<String> = csv
        .lines()
        .nth(2)
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    assert_eq!((row[0].as_str(), row[1].as_str()), ("4", "robust"));
    let out = run_ok(
        bin()
            .args([
                "sim",
                "--seed",
                "4",
                "--mode",
                "robust",
                "--samples",
                "paper",
                "--params",
                params,
                "--in-process",
                "--record-every",
                "1000",
                "--out",
            ])
            .arg(tmp("cli_mc_sim")),
    );
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["collisions"].as_u64().unwrap().to_string(), row[3]);
    assert_eq!(
        s["min_clearance_m"].as_f64().unwrap(),
        row[5].parse::<f64>().unwrap()
    );
    assert_eq!(
        s["final_distance_m"].as_f64().unwrap(),
        row[10].parse::<f64>().unwrap()
    );
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap();
    assert_eq!(table["horizon_s"], 5.0);
    assert_eq!(table["modes"]["robust"]["completed_runs"], 2);
}

/// The file of built-in `name` with its duration set to `duration` s, written into `dir`.
fn short_scenario(dir: &std::path::Path, name: &str, duration: f64) -> PathBuf {
    let out = run_ok(bin().args(["scenario", name]));
    let mut v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v["duration"] = serde_json::json!(duration);
    let file = dir.join(format!("{name}.json"));
    std::fs::write(&file, v.to_string()).unwrap();
    file
}

#[test]
fn scenario_prints_the_builtin_that_sim_reads_back() {
    // Given `ccoguide scenario hexa`, the output is the shipped file, and `sim --scenario FILE`
    // flies it (6 rotors in the time series); an unknown name or a bad file exits 2 with one
    // line naming the problem.
    let dir = tmp("cli_scenario");
    let out = run_ok(bin().args(["scenario", "hexa"]));
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        ccoguide::sim::scenario::ScenarioKind::Hexa.file()
    );
    let file = short_scenario(&dir, "hexa", 0.5);
    let out = run_ok(
        bin()
            .args(["sim", "--in-process", "--out"])
            .arg(dir.join("run"))
            .arg("--scenario")
            .arg(&file),
    );
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["scenario"], "hexa");
    let csv = std::fs::read_to_string(dir.join("run/timeseries.csv")).unwrap();
    assert!(csv.lines().next().unwrap().contains("rotor6_n"));
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    v["obstacles"]["generator"]["omega"] = serde_json::json!([0.6, 0.3]);
    std::fs::write(&file, v.to_string()).unwrap();
    for args in [
        vec!["scenario", "no-such-scenario"],
        vec!["sim", "--scenario", file.to_str().unwrap()],
        vec![
            "montecarlo",
            "--runs",
            "1",
            "--scenario",
            file.to_str().unwrap(),
        ],
    ] {
        let line = refusal(&bin().args(&args).output().unwrap());
        let lines = [line.as_str()];
        let want = if args[0] == "scenario" {
            "no-such-scenario"
        } else {
            "obstacles.generator.omega"
        };
        assert!(lines[0].contains(want), "{}", lines[0]);
    }
}

/// A Monte Carlo output directory's files with the timing fields taken out: table.json as
/// JSON, table.md, runs.csv as rows of (column, value), and the PNG bytes by name.
fn untimed_outputs(
    dir: &std::path::Path,
) -> (
    serde_json::Value,
    String,
    Vec<Vec<(String, String)>>,
    Vec<(String, Vec<u8>)>,
) {
    let mut t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap();
    fn strip(t: &mut serde_json::Value) {
        let o = t.as_object_mut().unwrap();
        o.remove("wall_s").expect("wall_s");
        for m in o["modes"].as_object_mut().unwrap().values_mut() {
            m.as_object_mut().unwrap().remove("guidance_p50_us");
        }
    }
    if t.get("scenarios").is_some() {
        t.as_object_mut().unwrap().remove("wall_s").expect("wall_s");
        for s in t["scenarios"].as_object_mut().unwrap().values_mut() {
            strip(s);
        }
    } else {
        strip(&mut t);
    }
    let md = std::fs::read_to_string(dir.join("table.md")).unwrap();
    let mut rd = csv::Reader::from_path(dir.join("runs.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(str::to_owned).collect();
    let rows = rd
        .records()
        .map(|r| {
            header
                .iter()
                .zip(r.unwrap().iter())
                .filter(|(h, _)| !h.starts_with("guidance_p"))
                .map(|(h, v)| (h.clone(), v.to_owned()))
                .collect()
        })
        .collect();
    let mut pngs: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    pngs.sort();
    (t, md, rows, pngs)
}

#[test]
fn three_shards_of_a_suite_merge_to_the_unsharded_run() {
    // Given a suite of two scenarios (paper-mc and hexa, 3 s each), 3 runs × 2 modes, flown
    // whole and as shards 0/3, 1/3, 2/3, `montecarlo merge` of the shards writes what the whole
    // run wrote: table.json, table.md, runs.csv and the figures, timing fields aside (the PNG
    // files byte for byte). The suite's table holds scenarios.<name>.modes.<mode> in the
    // order given, and table.md a row per scenario and mode.
    let dir = tmp("cli_shards");
    let files = format!(
        "{},{}",
        short_scenario(&dir, "paper-mc", 3.0).display(),
        short_scenario(&dir, "hexa", 3.0).display()
    );
    let mc = |extra: &[&str], out: &std::path::Path| {
        run_ok(
            bin()
                .args([
                    "montecarlo",
                    "--runs",
                    "3",
                    "--modes",
                    "robust,original-cco",
                    "--seed",
                    "5",
                ])
                .args(["--scenarios", &files])
                .args(extra)
                .arg("--out")
                .arg(out),
        );
    };
    mc(&[], &dir.join("whole"));
    for k in 0..3 {
        mc(&["--shard", &format!("{k}/3")], &dir.join("sharded"));
    }
    let shard_dirs: Vec<PathBuf> = (0..3)
        .map(|k| dir.join(format!("sharded/shard-{k}-of-3")))
        .collect();
    run_ok(
        bin()
            .args(["montecarlo", "merge"])
            .args(&shard_dirs)
            .arg("--out")
            .arg(dir.join("merged")),
    );
    let whole = untimed_outputs(&dir.join("whole"));
    let merged = untimed_outputs(&dir.join("merged"));
    assert_eq!(whole.0, merged.0);
    assert_eq!(whole.1, merged.1);
    assert_eq!(whole.2, merged.2);
    assert_eq!(whole.3.len(), 2);
    assert!(whole.3 == merged.3, "the figures differ");
    // The shape: a level per scenario, modes in the order given.
    let t = &whole.0;
    assert_eq!(t["scenario_order"], serde_json::json!(["paper-mc", "hexa"]));
    assert_eq!(
        t["mode_order"],
        serde_json::json!(["robust", "original-cco"])
    );
    let robust = &t["scenarios"]["hexa"]["modes"]["robust"];
    assert_eq!(robust["completed_runs"], 3);
    assert!(robust["collision_rate_ci95"].is_array());
    let text = std::fs::read_to_string(dir.join("whole/table.json")).unwrap();
    assert!(text.find("\"robust\"").unwrap() < text.find("\"original-cco\"").unwrap());
    assert_eq!(whole.1.lines().filter(|l| l.starts_with("| `")).count(), 4);
    assert_eq!(whole.2.len(), 12);
    // A shard's table says which runs it holds.
    let s1: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(shard_dirs[1].join("table.json")).unwrap())
            .unwrap();
    assert_eq!(s1["shard"], serde_json::json!({"index": 1, "count": 3}));
    assert_eq!(
        s1["scenarios"]["paper-mc"]["modes"]["robust"]["completed_runs"],
        1
    );
}

#[test]
fn shards_from_the_environment_merge_and_mismatches_are_refused() {
    // Given `montecarlo --shards 2` with the index from JOB_COMPLETION_INDEX (Kubernetes) and
    // from SLURM_ARRAY_TASK_ID (Slurm, through docs/cluster/montecarlo.sbatch), the two shards
    // land in OUT/shard-K-of-2 and merge (directly, and through docs/cluster/merge.sbatch) to
    // the unsharded run; merging a shard of another seed, one shard alone, or the same shard
    // twice is refused (exit 2) with a line naming what differs.
    let dir = tmp("cli_env_shards");
    let file = short_scenario(&dir, "paper-mc", 2.0);
    let mc = |seed: &str, out: &str, env: Option<(&str, &str)>| {
        let mut cmd = bin();
        cmd.args([
            "montecarlo",
            "--runs",
            "3",
            "--modes",
            "robust",
            "--seed",
            seed,
        ])
        .arg("--scenario")
        .arg(&file)
        .arg("--out")
        .arg(dir.join(out))
        .env_remove("JOB_COMPLETION_INDEX")
        .env_remove("SLURM_ARRAY_TASK_ID");
        if let Some((k, v)) = env {
            cmd.args(["--shards", "2"]).env(k, v);
        }
        run_ok(&mut cmd);
    };
    mc("0", "whole", None);
    mc("0", "sharded", Some(("JOB_COMPLETION_INDEX", "0")));
    mc("1", "other", Some(("SLURM_ARRAY_TASK_ID", "1")));
    let s = |p: &str| dir.join(p);
    // Shard 1 through the documented Slurm script, as an array task would run it.
    let sbatch = |script: &str| {
        let mut cmd = Command::new("bash");
        cmd.arg(format!(
            "{}/docs/cluster/{script}",
            env!("CARGO_MANIFEST_DIR")
        ))
        .env("CCOGUIDE", env!("CARGO_BIN_EXE_ccoguide"))
        .env("SHARDS", "2")
        .env("OUT", s("sharded"))
        .env("RUNS", "3")
        .env("SCENARIOS", format!("--scenario {}", file.display()))
        .env("EXTRA", "--modes robust --seed 0")
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_CPUS_PER_TASK", "2")
        .env_remove("JOB_COMPLETION_INDEX");
        run_ok(&mut cmd);
    };
    sbatch("montecarlo.sbatch");
    let merge = |dirs: &[PathBuf]| {
        bin()
            .args(["montecarlo", "merge"])
            .args(dirs)
            .arg("--out")
            .arg(s("merged"))
            .output()
            .unwrap()
    };
    let (s0, s1) = (s("sharded/shard-0-of-2"), s("sharded/shard-1-of-2"));
    let out = merge(&[s1.clone(), s0.clone()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (w, m) = (untimed_outputs(&s("whole")), untimed_outputs(&s("merged")));
    sbatch("merge.sbatch");
    assert_eq!(untimed_outputs(&s("sharded/merged")).0, w.0);
    assert_eq!(w.0, m.0);
    assert_eq!((w.1, w.2), (m.1, m.2));
    assert!(w.3 == m.3, "the figures differ");
    for (dirs, want) in [
        (vec![s0.clone(), s("other/shard-1-of-2")], "seed"),
        (vec![s0.clone()], "shard 1/2 is missing"),
        (vec![s0.clone(), s0.clone()], "both shard 0/2"),
    ] {
        let out = merge(&dirs);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        let line = err.lines().find(|l| l.starts_with("error:")).unwrap();
        assert!(line.contains(want), "{line}");
    }
    // An index outside the count is refused, naming the variable.
    let out = bin()
        .args(["montecarlo", "--runs", "2", "--shards", "2"])
        .env("SLURM_ARRAY_TASK_ID", "2")
        .env_remove("JOB_COMPLETION_INDEX")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("SLURM_ARRAY_TASK_ID"));
}

#[test]
fn an_empty_rotor_band_is_refused_by_sim_and_answered_by_solve() {
    // Given `gusty` (every rotor's tightened band empty on quad-x), `sim --mode robust` exits 2
    // with one line naming the rotor and its band, before anything is written; `solve` with
    // the same parameters answers `no_feasible_sample` (hold), as it always has.
    let dir = tmp("cli_empty_band");
    let out = bin()
        .args(["sim", "--scenario", "gusty", "--mode", "robust", "--out"])
        .arg(&dir)
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    let line = refusal(&out);
    let lines = [line.as_str()];
    assert!(
        lines[0].starts_with("error: empty rotor band: rotor 1 of 4")
            && lines[0].contains("tightened band")
            && lines[0].contains("delta_w"),
        "{}",
        lines[0]
    );
    assert!(out.stdout.is_empty());
    assert!(!dir.join("summary.json").exists() && !dir.join("run.mcap").exists());
    // Without the thrust test the same set-up flies.
    let out = run_ok(
        bin()
            .args([
                "sim",
                "--scenario",
                "gusty",
                "--mode",
                "robust-no-thrust",
                "--duration",
                "0.2",
                "--in-process",
                "--mcap",
                "none",
                "--out",
            ])
            .arg(&dir),
    );
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["failed"], false);
    // solve: the session's parameters, stateless.
    use ccoguide::sim::closed_loop::{ClosedLoop, SimConfig, SimMode};
    let cl = ClosedLoop::new(&SimConfig::new(
        ccoguide::sim::scenario::ScenarioKind::Gusty,
        0,
        SimMode::Robust,
    ))
    .unwrap();
    let session = serde_json::to_value(cl.session_request().unwrap()).unwrap();
    let request = serde_json::json!({
        "mode": "robust",
        "vehicle": session["vehicle"],
        "params": session["params"],
        "reference": {"position": [[0,0,0],[0,0,0],[0,0,0],[0,0,0]], "heading": [0, 0]},
        "desired": {"position": [20, 20, 10], "heading": 0.0},
        "obstacles": [],
        "backend": "cpu",
    });
    let out = solve(&request.to_string());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["outcome"], "no_feasible_sample");
}

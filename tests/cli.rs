//! The `ccoguide` binary: `sim` writes its outputs, `vehicle` round-trips, bad input gives one
//! clear line and a failing exit code.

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

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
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
        vec!["vehicle", "--help"],
    ] {
        let out = bin().args(&args).output().unwrap();
        assert!(out.status.success(), "{args:?}");
        assert!(!out.stdout.is_empty());
    }
    let out = bin().args(["sim", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(help.contains("track") && help.contains("--out"), "{help}");
}

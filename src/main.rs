//! The `ccoguide` command-line tool. JSON goes to stdout, logs to stderr; errors are one line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tracing::info;

use ccoguide::guidance::backend::{BackendKind, Evaluator};
use ccoguide::model::vehicle::{PRESETS, Vehicle};
use ccoguide::service::dto::parse_request;
use ccoguide::sim::calibrate::{CalibrateConfig, calibrate};
use ccoguide::sim::closed_loop::{SimConfig, SimMode, run};
use ccoguide::sim::output::write_run;
use ccoguide::sim::scenario::ScenarioKind;

#[derive(Parser, Debug)]
#[command(
    name = "ccoguide",
    version,
    about = "Robust CCO guidance and integral sliding-mode control for multirotors",
    long_about = "Robust Continuous Control Obstacles guidance over an integral sliding-mode \
                  controller (Ricardo Jr & Santos, Drones 2023). JSON goes to stdout, logs to \
                  stderr (RUST_LOG sets the level)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one closed-loop simulation and write summary.json, timeseries.csv and PNG figures.
    ///
    /// Scenarios (SPEC §4-§5):
    ///   track     start hovering at the origin, goal (20, 20, 10) m, desired heading 0°, 50°,
    ///             10°, −30° switching at t = 2, 5, 8 s, the paper's disturbances, 20 s, no
    ///             obstacles.
    ///   paper-mc  the same with 5 accelerating obstacles crossing the start-goal segment, drawn
    ///             from --seed.
    ///
    /// Modes: robust (the paper's method; the plant saturates the rotors and every command
    /// outside F is counted), robust-no-thrust and original-cco (the comparisons; rotors not
    /// saturated), direct (no guidance: v_pref and the desired heading straight into the
    /// filters; the controller's test bed).
    ///
    /// Each guidance tick calls the library's session directly (the code path the HTTP service
    /// will serve); --in-process states it explicitly.
    #[command(verbatim_doc_comment)]
    Sim {
        /// Scenario to run.
        #[arg(long, value_enum, default_value = "paper-mc")]
        scenario: ScenarioKind,
        /// Seed of the scenario (paper-mc draws its obstacles from it).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Guidance mode.
        #[arg(long, value_enum, default_value = "robust")]
        mode: SimMode,
        /// Call the guidance in-process (the only transport until the service lands).
        #[arg(long)]
        in_process: bool,
        /// Sampler backend of the guidance ticks (gpu: every pair on the GPU each tick).
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendKind,
        /// Output directory.
        #[arg(long, default_value = "out/sim")]
        out: PathBuf,
        /// Vehicle: a preset name or a JSON file with a full parameter object
        /// (see `ccoguide vehicle`).
        #[arg(long, default_value = "quad-x")]
        vehicle: String,
        /// Override the scenario's duration \[s\].
        #[arg(long)]
        duration: Option<f64>,
        /// Write one CSV row (and plot point) every N control steps (1 = every 1 ms).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
        record_every: u32,
    },
    /// Solve one guidance tick: reads a solve request (JSON) on stdin, writes the response.
    ///
    /// Exit status 0 on success, 2 on a bad request (one line on stderr that names the field).
    /// Limits: 65 536 velocity samples, 1 024 heading samples, 1 024 obstacles, 10 000 grid steps.
    /// Without "diagnostics" the early-exit Algorithm 1 runs and counts.outside_cco and
    /// counts.feasible_pairs are null; with it every pair is evaluated.
    Solve {
        /// Evaluator (overrides the request's "backend").
        #[arg(long, value_enum)]
        backend: Option<BackendKind>,
    },
    /// Estimate ε^r, ε^v and the ΔW̄ half-widths by simulating the closed loop (robust guidance
    /// to random goals and headings, with and without obstacles, under random disturbances
    /// inside the bounds of Assumptions 3–4); prints JSON with the estimates and the margin.
    Calibrate {
        /// Number of runs.
        #[arg(long, default_value_t = 64)]
        runs: usize,
        /// Master seed (run i uses SplitMix64(seed, i + 1)).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Simulated time per run \[s\].
        #[arg(long, default_value_t = 20.0)]
        duration: f64,
        /// Factor applied to the measured maxima for the recommendation.
        #[arg(long, default_value_t = 1.5)]
        margin: f64,
        /// Worker threads (0: all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Fixed-point iterations (the first flies with ΔW̄ = 0).
        #[arg(long, default_value_t = 4)]
        iterations: usize,
    },
    /// Print the GPU adapters found (name, backend, device type, driver), the chosen one's
    /// limits, and which backend `auto` would use, as JSON.
    Info,
    /// Print a vehicle preset as the JSON parameter object that `--vehicle FILE` reads back.
    Vehicle {
        /// Preset name.
        #[arg(default_value = "quad-x", value_parser = clap::builder::PossibleValuesParser::new(PRESETS))]
        preset: String,
    },
}

fn load_vehicle(spec: &str) -> Result<Vehicle, String> {
    if PRESETS.contains(&spec) {
        return Vehicle::preset(spec).map_err(|e| e.to_string());
    }
    let text = std::fs::read_to_string(spec).map_err(|e| {
        format!(
            "--vehicle {spec}: not a preset ({}) and not readable: {e}",
            PRESETS.join(", ")
        )
    })?;
    serde_json::from_str(&text).map_err(|e| format!("--vehicle {spec}: {e}"))
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    let cli = Cli::parse();
    if let Command::Solve { backend } = cli.command {
        return solve(backend);
    }
    match execute(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::from(1)
        }
    }
}

/// `ccoguide solve`: exit 2 with one line naming the field on a bad request; exit 1 when the
/// requested backend is unavailable.
fn solve(backend: Option<BackendKind>) -> ExitCode {
    let mut text = String::new();
    if let Err(e) = std::io::Read::read_to_string(&mut std::io::stdin(), &mut text) {
        eprintln!("error: cannot read stdin: {e}");
        return ExitCode::from(1);
    }
    let prepared = parse_request(&text).and_then(|mut req| {
        if let Some(b) = backend {
            req.backend = b;
        }
        req.prepare()
    });
    let prepared = match prepared {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: bad request: {e}");
            return ExitCode::from(2);
        }
    };
    let mut evaluator = match Evaluator::new(prepared.backend) {
        Ok(ev) => ev,
        Err(e) => {
            eprintln!("error: backend {:?}: {e}", prepared.backend);
            return ExitCode::from(1);
        }
    };
    match prepared.solve(&mut evaluator) {
        Ok(resp) => {
            println!(
                "{}",
                serde_json::to_string(&resp).expect("a response serializes")
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: bad request: {e}");
            ExitCode::from(2)
        }
    }
}

fn execute(command: Command) -> Result<(), String> {
    match command {
        Command::Sim {
            scenario,
            seed,
            mode,
            in_process: _,
            backend,
            out,
            vehicle,
            duration,
            record_every,
        } => {
            let mut config = SimConfig::new(scenario, seed, mode);
            config.backend = backend;
            config.vehicle = load_vehicle(&vehicle)?;
            config.record_every = record_every as usize;
            if let Some(d) = duration {
                config.scenario.duration = d;
            }
            info!(
                scenario = scenario.name(),
                seed,
                duration_s = config.scenario.duration,
                "simulating"
            );
            let result = run(&config).map_err(|e| e.to_string())?;
            let files = write_run(&out, &result).map_err(|e| e.to_string())?;
            for f in &files {
                info!(file = %f.display(), "wrote");
            }
            println!(
                "{}",
                serde_json::to_string_pretty(&result.summary).expect("a summary serializes")
            );
            Ok(())
        }
        Command::Solve { .. } => unreachable!("handled in main"),
        Command::Info => {
            println!(
                "{}",
                serde_json::to_string_pretty(&ccoguide::compute::info()).expect("info serializes")
            );
            Ok(())
        }
        Command::Calibrate {
            runs,
            seed,
            duration,
            margin,
            threads,
            iterations,
        } => {
            let cfg = CalibrateConfig {
                runs,
                seed,
                duration,
                margin,
                threads,
                iterations,
            };
            info!(runs, seed, duration_s = duration, "calibrating");
            let c = calibrate(&cfg).map_err(|e| e.to_string())?;
            println!(
                "{}",
                serde_json::to_string_pretty(&c).expect("a calibration serializes")
            );
            Ok(())
        }
        Command::Vehicle { preset } => {
            let v = Vehicle::preset(&preset).map_err(|e| e.to_string())?;
            println!(
                "{}",
                serde_json::to_string_pretty(&v).expect("a vehicle serializes")
            );
            Ok(())
        }
    }
}

//! The `ccoguide` command-line tool. JSON goes to stdout, logs to stderr; errors are one line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tracing::info;

use ccoguide::guidance::Fallback;
use ccoguide::guidance::backend::{BackendKind, Evaluator};
use ccoguide::guidance::samples::SamplePreset;
use ccoguide::model::vehicle::{PRESETS, Vehicle};
use ccoguide::service::ServiceConfig;
use ccoguide::service::auth::{BearerToken, TOKEN_FILE_ENV};
use ccoguide::service::convert::solve_response;
use ccoguide::service::dispatch::{DispatchConfig, evaluate};
use ccoguide::service::host::SessionHost;
use ccoguide::service::limits::Limits;
use ccoguide::service::validate::parse_request;
use ccoguide::sim::calibrate::{CalibrateConfig, calibrate};
use ccoguide::sim::closed_loop::{SimConfig, SimMode, Transport, run, run_samples};
use ccoguide::sim::montecarlo::{MonteCarloConfig, montecarlo, write as write_mc};
use ccoguide::sim::output::write_run;
use ccoguide::sim::scenario::ScenarioKind;
use ccoguide::sim::scenario_file::ScenarioSpec;
use ccoguide::sim::suite::{Shard, merge, suite, write_suite};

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
    /// --scenario takes a built-in name (listed below; `ccoguide scenario NAME` prints one as a
    /// file) or a scenario file (JSON; docs/scenario.schema.json). --seed draws the scenario's
    /// obstacles and sensing noise, and the guidance's sample seed is derived from it (unless
    /// --sample-seed fixes it), so `sim --seed S+i` replays run i of `montecarlo --seed S`.
    ///
    /// Modes: robust (the paper's method; the plant saturates the rotors and every command
    /// outside F is counted), robust-no-thrust and original-cco (the comparisons; rotors not
    /// saturated), direct (no guidance: v_pref and the desired heading straight into the
    /// filters; the controller's test bed).
    ///
    /// Each guidance tick is a call to the service's session API: by default over HTTP to a
    /// service started inside this process on a loopback port; --service URL uses a running
    /// `ccoguide serve`; --in-process calls the same session code directly (no HTTP). The three
    /// give the same summary.json (timings aside).
    #[command(verbatim_doc_comment, after_help = scenarios_help())]
    Sim {
        /// Scenario: a built-in name or a scenario file.
        #[arg(long, default_value = "paper-mc")]
        scenario: String,
        /// Seed of the scenario (its obstacles, its sensing noise, the sample seed).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Fix the guidance's sample seed instead of deriving it from --seed.
        #[arg(long)]
        sample_seed: Option<u64>,
        /// Guidance mode.
        #[arg(long, value_enum, default_value = "robust")]
        mode: SimMode,
        /// Call the session code directly instead of over HTTP.
        #[arg(long, conflicts_with = "service")]
        in_process: bool,
        /// Use the running service at this URL (e.g. http://127.0.0.1:8080).
        #[arg(long)]
        service: Option<String>,
        /// Sample sets: paper, default, dense.
        #[arg(long, value_enum, default_value = "default")]
        samples: SamplePreset,
        /// Local velocity samples per tick around the held target, over the preset's.
        #[arg(long)]
        local: Option<usize>,
        /// Adaptive escalation over the preset's: a tick whose samples certify nothing draws
        /// N times its uniform and local counts more and is solved again before it falls back
        /// (0: off).
        #[arg(long)]
        escalate: Option<usize>,
        /// Sampler backend of the guidance ticks (gpu: every pair on the GPU each tick; a
        /// running --service answers with its own).
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendKind,
        /// Output directory.
        #[arg(long, default_value = "out/sim")]
        out: PathBuf,
        /// Vehicle instead of the scenario's: a preset name or a JSON file with a full
        /// parameter object (see `ccoguide vehicle`).
        #[arg(long)]
        vehicle: Option<String>,
        /// Override the scenario's duration \[s\].
        #[arg(long)]
        duration: Option<f64>,
        /// Write one CSV row (and plot point) every N control steps (1 = every 1 ms).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
        record_every: u32,
        /// Guidance parameter overrides: a JSON object (the solve request's `params`, e.g.
        /// '{"horizon": 3.5}') or a file holding one, over the scenario's bounds. `h`,
        /// `gravity`, `k1`–`k3` set the simulated controller's, which the guidance assumes too
        /// (one value for both).
        #[arg(long)]
        params: Option<String>,
        /// How the fallback of (77) ranks candidates when every one is inside the CCO:
        /// `continuous` (the default: t_col resolved inside its grid interval) or `grid` (the
        /// grid value, ties to the lower cost: the earlier tables' rule). Over --params and the
        /// scenario file's `fallback`.
        #[arg(long, value_enum)]
        fallback: Option<Fallback>,
        /// The run as an MCAP file for Foxglove (default: run.mcap in --out; `none`: none).
        #[arg(long)]
        mcap: Option<String>,
        /// Which ticks carry the velocity sample cloud in the recording: every, none, or every
        /// N-th (default 5: 10 Hz; those ticks evaluate every pair, the same choice as the
        /// early exit).
        #[arg(long, default_value = "5")]
        mcap_cloud: ccoguide::sim::closed_loop::CloudEvery,
    },
    /// The paper's Table 2: N runs per guidance mode of a scenario (or of a suite of them), in
    /// parallel (or in lockstep GPU batches with --backend gpu); writes table.json, table.md,
    /// runs.csv and the plots.
    ///
    /// Run i of every mode flies scenario seed S + i with its own sample seed derived from it:
    /// `ccoguide sim --scenario X --seed S+i --mode M --samples P --in-process` replays it
    /// alone. Rates are over the runs that did not fail (null when every run failed).
    ///
    /// --suite flies every built-in with obstacles (paper-mc, crowd, fast, head-on, noisy,
    /// gusty, hexa); --scenarios a,b the ones named (built-ins or files). table.json then has a
    /// level scenarios.<name> holding what a one-scenario table holds.
    ///
    /// Batch schedulers: --shard K/N flies the runs i with i mod N = K (every scenario and
    /// mode) into OUT/shard-K-of-N; with --shards N instead, K comes from JOB_COMPLETION_INDEX
    /// (Kubernetes Indexed Job) or SLURM_ARRAY_TASK_ID (Slurm array; number the tasks from 0).
    /// `ccoguide montecarlo merge OUT/shard-* --out DIR` writes what the unsharded run writes
    /// (docs/cluster/ has a Kubernetes manifest and an sbatch script).
    ///
    /// Which setting for which scenario (100 runs each, docs/fallback.md): the defaults
    /// (τ = 2 s, `default` samples with escalation 4×, the continuous fallback) kept every
    /// robust run of paper-mc, crowd, fast, head-on, noisy and hexa clear (CR 0 %) and reached
    /// the goal in 97–100 % of them; --fallback grid (with --escalate 0 --local 200 --params
    /// '{"horizon": 2.5}': the earlier tables) only to reproduce earlier figures, not to fly;
    /// --samples dense where the machine (or a GPU) has the time; disturbances that leave
    /// `ccoguide scenario FILE`'s rotor band without hover (gusty): a vehicle with a wider
    /// thrust range (robust runs with an empty band fail as empty_rotor_band).
    #[command(verbatim_doc_comment, after_help = scenarios_help(), args_conflicts_with_subcommands = true)]
    Montecarlo {
        #[command(subcommand)]
        merge: Option<MonteCarloCommand>,
        /// Scenario: a built-in name or a scenario file.
        #[arg(long, default_value = "paper-mc", conflicts_with_all = ["suite", "scenarios"])]
        scenario: String,
        /// Every built-in scenario with obstacles.
        #[arg(long, conflicts_with = "scenarios")]
        suite: bool,
        /// These scenarios (names or files), comma-separated.
        #[arg(long, value_delimiter = ',')]
        scenarios: Option<Vec<String>>,
        /// Fly only shard K of N: the runs i with i mod N = K (outputs in OUT/shard-K-of-N).
        #[arg(long, conflicts_with = "shards")]
        shard: Option<Shard>,
        /// Shard count N, the index K from JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID.
        #[arg(long)]
        shards: Option<usize>,
        /// Fix every run's sample seed instead of deriving it from the run's scenario seed.
        #[arg(long)]
        sample_seed: Option<u64>,
        /// Runs per mode.
        #[arg(long, default_value_t = 100)]
        runs: usize,
        /// Modes, comma-separated.
        #[arg(
            long,
            value_enum,
            value_delimiter = ',',
            default_value = "robust,robust-no-thrust,original-cco"
        )]
        modes: Vec<ccoguide::guidance::Mode>,
        /// Sample sets: paper, default, dense.
        #[arg(long, value_enum, default_value = "default")]
        samples: SamplePreset,
        /// Local velocity samples per tick around the held target, over the preset's.
        #[arg(long)]
        local: Option<usize>,
        /// Adaptive escalation over the preset's: a tick whose samples certify nothing draws
        /// N times its uniform and local counts more and is solved again before it falls back
        /// (0: off).
        #[arg(long)]
        escalate: Option<usize>,
        /// cpu: the runs in parallel over every core; gpu: every live run's tick in one GPU
        /// submission per 64 runs (lockstep).
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendKind,
        /// Master seed S.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Worker threads of the CPU runner (0: every core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Guidance parameter overrides (a JSON object or a file), as for `sim`; over each
        /// scenario's bounds.
        #[arg(long)]
        params: Option<String>,
        /// The fallback's t_col, as for `sim`: `continuous` (default) or `grid` (the earlier
        /// tables' rule, for reproducing them).
        #[arg(long, value_enum)]
        fallback: Option<Fallback>,
        /// Which runs are written as MCAP files for Foxglove (mcap/<mode>-seed<S>.mcap in
        /// --out): the runs that collided or failed, all, or none.
        #[arg(long, value_enum, default_value = "collided")]
        mcap: ccoguide::sim::montecarlo::McapRuns,
        /// Output directory.
        #[arg(long, default_value = "out/montecarlo")]
        out: PathBuf,
    },
    /// Print a built-in scenario as the file that `--scenario FILE` reads back (or a scenario
    /// file with every default written out).
    #[command(after_help = scenarios_help())]
    Scenario {
        /// Built-in name or file.
        name: String,
    },
    /// Solve one guidance tick: reads a solve request (JSON) on stdin, writes the response.
    ///
    /// Exit status 0 on success, 2 on a bad request (one line on stderr that names the field).
    /// Limits: 65 536 velocity samples, 1 024 heading samples, 1 024 obstacles, 10 000 grid steps.
    /// Without "diagnostics" the early-exit Algorithm 1 runs (on the CPU or the GPU) and
    /// counts.outside_cco, counts.feasible_pairs, counts.pairs_evaluated and counts.pair_steps
    /// are null; with it every pair is evaluated and counted.
    Solve {
        /// Evaluator (overrides the request's "backend").
        #[arg(long, value_enum)]
        backend: Option<BackendKind>,
    },
    /// Serve the guidance over HTTP (SPEC §5) until SIGINT or SIGTERM.
    ///
    /// Routes: POST /v1/solve, POST /v1/solve/batch, POST /v1/sessions,
    /// POST /v1/sessions/{id}/tick, GET and DELETE /v1/sessions/{id}, GET /healthz,
    /// GET /v1/info, GET /metrics, GET /openapi.json. Prints {"listening": "ADDR"} on stdout
    /// once bound. Concurrent solves and ticks are coalesced into one backend call.
    ///
    /// Limits (README, Deploying): a declared body over 8 MiB is refused (413) before it is
    /// read; a body slower than --min-body-rate is cut off (408); a request head not complete
    /// within --header-timeout-ms closes the connection, as does a kept-alive connection idle
    /// that long; past --max-connections new connections are closed at once.
    ///
    /// Authentication: with --token-file (or CCOGUIDE_TOKEN_FILE) every /v1/* route needs
    /// `Authorization: Bearer <token>` (the file's content, trimmed); /healthz stays open, and
    /// /metrics unless --protect-metrics. The service speaks plain HTTP: put it behind a TLS
    /// reverse proxy on any network you do not trust.
    #[command(verbatim_doc_comment)]
    Serve {
        /// Address to bind (port 0: any free port).
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: std::net::SocketAddr,
        /// Evaluator: auto (the GPU when an adapter exists), cpu or gpu.
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendKind,
        /// Jobs the evaluator's queue holds before answering 503.
        #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..))]
        queue: u32,
        /// Most problems coalesced into one backend call.
        #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..))]
        max_batch: u32,
        /// Time the evaluator waits for more jobs after the first [µs] (0: none).
        #[arg(long, default_value_t = 0)]
        batch_window_us: u64,
        /// Idle time after which a session expires [s].
        #[arg(long, default_value_t = 300)]
        session_ttl: u64,
        /// Most live sessions.
        #[arg(long, default_value_t = 1024)]
        max_sessions: usize,
        /// Longest a request may take [ms].
        #[arg(long, default_value_t = 30_000)]
        timeout_ms: u64,
        /// Longest wait for a complete request head, and longest idle time of a kept-alive
        /// connection [ms].
        #[arg(long, default_value_t = 5_000, value_parser = clap::value_parser!(u64).range(1..))]
        header_timeout_ms: u64,
        /// Most connections open at once; more are closed as soon as they are accepted.
        #[arg(long, default_value_t = 4_096, value_parser = clap::value_parser!(u64).range(1..))]
        max_connections: u64,
        /// Slowest average rate a request body may arrive at, after a grace of the header
        /// timeout [bytes/s].
        #[arg(long, default_value_t = 65_536, value_parser = clap::value_parser!(u64).range(1..))]
        min_body_rate: u64,
        /// File holding the bearer token every /v1/* route then needs (default: the file
        /// CCOGUIDE_TOKEN_FILE names, if set).
        #[arg(long)]
        token_file: Option<PathBuf>,
        /// Make /metrics need the token too.
        #[arg(long, requires = "token_file")]
        protect_metrics: bool,
        /// Stream every session to Foxglove over the SDK's WebSocket server on this address
        /// (default when given without one: 127.0.0.1:8765; port 0: any free port). Each
        /// session's ticks appear under /sessions/{id}/… Off by default.
        #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        foxglove: Option<std::net::SocketAddr>,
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
        /// The scenario whose vehicle and bounds (f_max, τ_max, K1) are calibrated (a built-in
        /// name or a file; its goal, headings, obstacles and disturbance are replaced by the
        /// random ones).
        #[arg(long, default_value = "track")]
        scenario: String,
    },
    /// Print the GPU adapters found (name, backend, device type, driver), the chosen one's
    /// limits and kernel shape, which backend `auto` would use, and, where `auto` takes a
    /// hardware GPU, its GPU/CPU crossover (measured now on synthetic ticks: a second or two),
    /// as JSON.
    Info,
    /// Print a vehicle preset as the JSON parameter object that `--vehicle FILE` reads back.
    Vehicle {
        /// Preset name.
        #[arg(default_value = "quad-x", value_parser = clap::builder::PossibleValuesParser::new(PRESETS))]
        preset: String,
    },
}

#[derive(Subcommand, Debug)]
enum MonteCarloCommand {
    /// Merge the outputs of shards 0 … N − 1 (`montecarlo --shard K/N`) into what the
    /// unsharded run writes: table.json, table.md, runs.csv and the figures. Refuses shards of
    /// different scenarios, seeds, runs, modes, sample sets, parameters or code versions,
    /// naming the field.
    Merge {
        /// The shards' output directories (any order).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
}

/// The built-in scenarios with what each tests (the `description` of its file), for --help.
fn scenarios_help() -> String {
    let mut s = String::from("Built-in scenarios (`ccoguide scenario NAME` prints one):\n");
    for k in ScenarioKind::ALL {
        // The description alone (no checks, no warnings: this runs for every command line).
        let file: serde_json::Value = serde_json::from_str(k.file()).expect("a built-in is JSON");
        let description = file["description"].as_str().unwrap_or_default();
        s.push_str(&format!("  {:<9} {description}\n", k.name()));
    }
    s
}

/// A command's failure: bad input (exit 2, as `solve` does) or a run that could not be done
/// (exit 1).
enum Failure {
    Input(String),
    Run(String),
}

impl From<String> for Failure {
    fn from(s: String) -> Self {
        Self::Run(s)
    }
}

fn input<E: std::fmt::Display>(e: E) -> Failure {
    Failure::Input(e.to_string())
}

/// A scenario by name or file; its warnings logged.
fn load_scenario(spec: &str) -> Result<ScenarioSpec, Failure> {
    let s =
        ScenarioSpec::load(spec).map_err(|e| Failure::Input(format!("scenario {spec}: {e}")))?;
    for w in s.warnings() {
        tracing::warn!(scenario = %s.name, "{w}");
    }
    Ok(s)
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

/// `--params`: a JSON object of guidance parameter and controller gain overrides (the solve
/// request's `params`), inline or in a file, over the scenario's bounds and the defaults
/// (validated, the field named on error). `h`, `gravity` and `k1`–`k3` set the simulated
/// controller's, which the guidance assumes too. `--fallback`, when given, sets `fallback`
/// over both.
fn load_params(
    spec: Option<&str>,
    fallback: Option<Fallback>,
    scenario: &ScenarioSpec,
) -> Result<
    (
        ccoguide::guidance::GuidanceParams,
        ccoguide::control::ControlGains,
    ),
    String,
> {
    let (mut params, gains) = match spec {
        None => scenario
            .flight_params(None)
            .map_err(|e| format!("scenario {}: {e}", scenario.name))?,
        Some(spec) => {
            let text = if spec.trim_start().starts_with('{') {
                spec.to_owned()
            } else {
                std::fs::read_to_string(spec).map_err(|e| {
                    format!("--params {spec}: not a JSON object and not readable: {e}")
                })?
            };
            let value: serde_json::Value =
                serde_json::from_str(&text).map_err(|e| format!("--params: {e}"))?;
            scenario
                .flight_params(Some(&value))
                .map_err(|e| format!("--params: {e}"))?
        }
    };
    if let Some(f) = fallback {
        params.fallback = f;
    }
    Ok((params, gains))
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
        Err(Failure::Input(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Run(msg)) => {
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
    let host = SessionHost::new();
    let job = parse_request(&text).and_then(|mut req| {
        if let Some(b) = backend {
            req.backend = b;
        }
        host.solve_job(&req)
    });
    let job = match job {
        Ok(j) => j,
        Err(e) => {
            eprintln!("error: bad request: {e}");
            return ExitCode::from(2);
        }
    };
    let mut evaluator = match Evaluator::new(job.backend) {
        Ok(ev) => ev,
        Err(e) => {
            eprintln!("error: backend {:?}: {e}", job.backend);
            return ExitCode::from(1);
        }
    };
    let headings = job.item.problem.heading_samples.clone();
    let r = evaluate(&mut evaluator, vec![job.item])
        .pop()
        .expect("one answer per item");
    let resp = solve_response(&r.solution, &headings, &r.used, job.diagnostics);
    println!(
        "{}",
        serde_json::to_string(&resp).expect("a response serializes")
    );
    ExitCode::SUCCESS
}

/// The progress bar of a Monte Carlo over `total` runs, and its callback.
fn progress_bar(total: usize) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} runs, {msg}, ETA {eta}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar
}

fn execute(command: Command) -> Result<(), Failure> {
    match command {
        Command::Sim {
            scenario,
            seed,
            sample_seed,
            mode,
            in_process,
            service,
            samples,
            local,
            escalate,
            backend,
            out,
            vehicle,
            duration,
            record_every,
            params,
            fallback,
            mcap,
            mcap_cloud,
        } => {
            let spec = load_scenario(&scenario)?;
            let mut config = SimConfig::from_scenario(&spec, seed, mode)
                .map_err(|e| Failure::Input(format!("scenario {scenario}: {e}")))?;
            (config.guidance, config.control.gains) =
                load_params(params.as_deref(), fallback, &spec).map_err(input)?;
            config.backend = backend;
            config.samples = run_samples(samples, seed, sample_seed);
            if let Some(n) = local {
                config.samples.local = n;
            }
            if let Some(e) = escalate {
                config.samples.escalate = e;
            }
            config.transport = match (in_process, service) {
                (true, _) => Transport::InProcess,
                (false, Some(url)) => Transport::Service(url),
                (false, None) => Transport::Loopback,
            };
            if let Some(v) = &vehicle {
                config.vehicle = load_vehicle(v).map_err(input)?;
            }
            config.record_every = record_every as usize;
            if let Some(d) = duration {
                config.scenario.duration = d;
            }
            config.mcap = match mcap.as_deref() {
                Some("none") => None,
                Some(path) => Some(PathBuf::from(path)),
                None => Some(out.join("run.mcap")),
            };
            config.mcap_cloud = mcap_cloud;
            if let Some(path) = &config.mcap {
                // A recording that cannot be written is refused before the run starts.
                if path.parent() == Some(out.as_path()) {
                    std::fs::create_dir_all(&out)
                        .map_err(|e| format!("cannot create {}: {e}", out.display()))?;
                }
                ccoguide::viz::RunRecording::check_writable(path).map_err(|e| e.to_string())?;
            }
            info!(
                scenario = spec.name,
                seed,
                duration_s = config.scenario.duration,
                "simulating"
            );
            let result = run(&config).map_err(|e| match e {
                ccoguide::error::SimError::Param(p) => Failure::Input(p.to_string()),
                e @ ccoguide::error::SimError::EmptyRotorBand(_) => Failure::Input(e.to_string()),
                other => Failure::Run(other.to_string()),
            })?;
            if let Some(Ok(r)) = &result.recorded {
                info!(file = %r.path.display(), bytes = r.bytes, write_s = r.write_s, "recorded the run for Foxglove (open it with docs/foxglove/layout.json)");
            }
            let files = write_run(&out, &result).map_err(|e| e.to_string())?;
            for f in &files {
                info!(file = %f.display(), "wrote");
            }
            if let Some(f) = &result.summary.failed {
                tracing::warn!("the run stopped early: {f}");
            }
            println!(
                "{}",
                serde_json::to_string_pretty(&result.summary).expect("a summary serializes")
            );
            Ok(())
        }
        Command::Montecarlo {
            merge: Some(MonteCarloCommand::Merge { dirs, out }),
            ..
        } => {
            let merged = merge(&dirs).map_err(input)?;
            let files = merged.write(&out).map_err(|e| e.to_string())?;
            for f in &files {
                info!(file = %f.display(), "wrote");
            }
            Ok(())
        }
        Command::Montecarlo {
            merge: None,
            scenario,
            suite: all,
            scenarios,
            shard,
            shards,
            sample_seed,
            runs,
            modes,
            samples,
            local,
            escalate,
            backend,
            seed,
            threads,
            params,
            fallback,
            mcap,
            out,
        } => {
            let is_suite = all || scenarios.is_some();
            let names: Vec<String> = match (all, scenarios) {
                (true, _) => ScenarioKind::ALL
                    .into_iter()
                    .filter(|k| k.spec().has_obstacles())
                    .map(|k| k.name().to_owned())
                    .collect(),
                (false, Some(list)) => list,
                (false, None) => vec![scenario],
            };
            let shard = match (shard, shards) {
                (Some(s), _) => Some(s),
                (None, Some(n)) => {
                    Some(Shard::from_env(n, |k| std::env::var(k).ok()).map_err(input)?)
                }
                (None, None) => None,
            };
            let out = shard.map_or(out.clone(), |s| s.dir(&out));
            let mut cfgs = Vec::with_capacity(names.len());
            for name in &names {
                let spec = load_scenario(name)?;
                let (params, gains) =
                    load_params(params.as_deref(), fallback, &spec).map_err(input)?;
                // A suite keeps each scenario's recordings apart: mcap/<scenario>/.
                let mcap_dir = if is_suite {
                    out.join("mcap").join(&spec.name)
                } else {
                    out.join("mcap")
                };
                cfgs.push(MonteCarloConfig {
                    runs,
                    modes: modes.clone(),
                    samples,
                    local,
                    escalate,
                    sample_seed,
                    backend,
                    seed,
                    threads,
                    params,
                    gains,
                    scenario: spec,
                    shard,
                    mcap,
                    mcap_dir: Some(mcap_dir),
                });
            }
            for c in &cfgs {
                c.validate().map_err(input)?;
            }
            let total: usize = cfgs
                .iter()
                .map(|c| c.run_indices().len() * c.modes.len())
                .sum();
            info!(scenarios = ?names, runs, modes = modes.len(), samples = samples.name(), backend = ?backend, shard = ?shard.map(|s| s.to_string()), "Monte Carlo");
            let bar = progress_bar(total);
            let progress = |done: usize, of: usize, collided: usize| {
                bar.set_position(done as u64);
                bar.set_message(format!("{collided} with a collision"));
                // Without a terminal the bar is hidden: the log shows the progress instead.
                if bar.is_hidden() && (done.is_multiple_of(25) || done == of) {
                    info!(done, of, collided, "runs");
                }
            };
            let (files, json) = if is_suite {
                let s = suite(&cfgs, &progress).map_err(|e| e.to_string())?;
                bar.finish_and_clear();
                let json = serde_json::to_string_pretty(&s.table).expect("a table serializes");
                (write_suite(&out, &s).map_err(|e| e.to_string())?, json)
            } else {
                let mc = montecarlo(&cfgs[0], &progress).map_err(|e| e.to_string())?;
                bar.finish_and_clear();
                let json = serde_json::to_string_pretty(&mc.table).expect("a table serializes");
                (write_mc(&out, &mc).map_err(|e| e.to_string())?, json)
            };
            for f in &files {
                info!(file = %f.display(), "wrote");
            }
            println!("{json}");
            Ok(())
        }
        Command::Scenario { name } => {
            let spec = load_scenario(&name)?;
            if let Ok(b) = spec.tightened_band() {
                info!(
                    "robust thrust test: rotor band {}, hover {}",
                    b.describe_limits(),
                    b.describe_hover()
                );
            }
            print!("{}", spec.to_file());
            Ok(())
        }
        Command::Solve { .. } => unreachable!("handled in main"),
        Command::Serve {
            addr,
            backend,
            queue,
            max_batch,
            batch_window_us,
            session_ttl,
            max_sessions,
            timeout_ms,
            header_timeout_ms,
            max_connections,
            min_body_rate,
            token_file,
            protect_metrics,
            foxglove,
        } => {
            let token = match &token_file {
                Some(path) => Some(BearerToken::from_file(path).map_err(|e| e.to_string())?),
                None => BearerToken::from_env().map_err(|e| format!("{TOKEN_FILE_ENV}: {e}"))?,
            };
            let config = ServiceConfig {
                backend,
                dispatch: DispatchConfig {
                    queue_capacity: queue as usize,
                    max_batch: max_batch as usize,
                    batch_window: std::time::Duration::from_micros(batch_window_us),
                },
                session_ttl: std::time::Duration::from_secs(session_ttl),
                max_sessions,
                request_timeout: std::time::Duration::from_millis(timeout_ms),
                limits: Limits {
                    header_timeout: std::time::Duration::from_millis(header_timeout_ms),
                    max_connections: max_connections as usize,
                    min_body_rate,
                },
                token,
                protect_metrics,
                foxglove,
                ..ServiceConfig::default()
            };
            ccoguide::service::server::serve(addr, config, |bound, live| {
                let mut line = serde_json::json!({ "listening": bound.to_string() });
                if let Some(live) = live {
                    line["foxglove"] = serde_json::json!(format!("ws://{live}"));
                }
                println!("{line}");
            })
            .map_err(|e| Failure::Run(e.to_string()))
        }
        Command::Info => {
            let mut info = ccoguide::compute::info();
            info.auto_crossover = ccoguide::guidance::backend::auto_crossover();
            println!(
                "{}",
                serde_json::to_string_pretty(&info).expect("info serializes")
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
            scenario,
        } => {
            let cfg = CalibrateConfig {
                runs,
                seed,
                duration,
                margin,
                threads,
                iterations,
                scenario: load_scenario(&scenario)?,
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

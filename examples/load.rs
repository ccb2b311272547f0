//! Load generator for the guidance service (`cargo run --release --example load -- --help`).
//!
//! Starts a service in this process on a loopback port (or targets `--url`), then runs
//! `--clients` concurrent keep-alive clients (one thread and one HTTP connection each), every
//! client sending `--requests` requests one after the other, or requests for `--duration`
//! seconds. Scenarios:
//!
//! - `solve`: `POST /v1/solve` of a paper-size tick (preset `paper`: 800 uniform samples + the
//!   bridge, 50 headings + the bridge, 5 obstacles) from a seeded set of 64 requests;
//! - `sessions`: each client opens a session and ticks it at 50 Hz simulated time (t += 0.02 s)
//!   with 5 moving obstacles: the fleet case, every tick of every vehicle through the one
//!   evaluator.
//!
//! Prints one JSON object: throughput, latency percentiles of the 200s and of the 503s, status
//! counts, the evaluator's batch sizes (from `/metrics`), and with `--rss-every S` the resident
//! memory sampled every S seconds: of this process (server and clients together, the clients'
//! latency records included), or with `--url` and `--rss-pid` of the separate server alone.
//!
//! With `CCOGUIDE_TOKEN_FILE` set, every request carries its bearer token (and the in-process
//! service requires it), as `sim --service` does.
//!
//! Traffic goes to loopback only; every loop is bounded by its count or its duration.

use std::sync::Arc;
use std::time::{Duration, Instant};

use ccoguide::guidance::backend::BackendKind;
use ccoguide::guidance::samples::SamplePreset;
use ccoguide::service::ServiceConfig;
use ccoguide::service::dispatch::DispatchConfig;
use ccoguide::service::server::Loopback;
use clap::Parser;
use serde_json::{Value, json};

#[derive(Parser, Debug)]
#[command(about = "Load generator for `ccoguide serve` (loopback only)")]
struct Args {
    /// A running service (http://127.0.0.1:PORT); default: start one in this process.
    #[arg(long)]
    url: Option<String>,
    /// Evaluator of the in-process service.
    #[arg(long, value_enum, default_value = "cpu")]
    backend: BackendKind,
    /// Queue capacity of the in-process service.
    #[arg(long, default_value_t = 256)]
    queue: usize,
    /// Most problems per backend call of the in-process service (1: no coalescing).
    #[arg(long, default_value_t = 64)]
    max_batch: usize,
    /// `solve` or `sessions`.
    #[arg(long, default_value = "solve")]
    scenario: String,
    /// Sample preset of the requests.
    #[arg(long, value_enum, default_value = "paper")]
    samples: SamplePreset,
    /// Concurrent clients.
    #[arg(long, default_value_t = 16)]
    clients: usize,
    /// Requests per client (ignored with --duration).
    #[arg(long, default_value_t = 200)]
    requests: usize,
    /// Run for this long instead [s].
    #[arg(long)]
    duration: Option<f64>,
    /// Untimed warm-up requests per client before the measurement.
    #[arg(long, default_value_t = 5)]
    warmup: usize,
    /// Sample the server's resident memory every S seconds (this process's, or --rss-pid's).
    #[arg(long)]
    rss_every: Option<f64>,
    /// The server's process id (with --url: a separate `ccoguide serve`).
    #[arg(long)]
    rss_pid: Option<u32>,
}

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into()
}

/// The `Authorization` header of `CCOGUIDE_TOKEN_FILE`'s token, when set.
fn authorization() -> Option<&'static str> {
    static AUTH: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();
    AUTH.get_or_init(|| {
        ccoguide::service::auth::client_authorization().unwrap_or_else(|e| panic!("{e}"))
    })
    .as_deref()
}

fn post(a: &ureq::Agent, url: &str, body: &str) -> (u16, String) {
    let mut req = a.post(url).header("content-type", "application/json");
    if let Some(auth) = authorization() {
        req = req.header("authorization", auth);
    }
    match req.send(body) {
        Ok(mut r) => {
            let s = r.status().as_u16();
            let text = r.body_mut().read_to_string().unwrap_or_default();
            (s, text)
        }
        Err(e) => (0, e.to_string()),
    }
}

/// Five obstacles crossing the start–goal segment at time `t`.
fn obstacles(t: f64, with_bounds: bool, seed: u64) -> Vec<Value> {
    (0..5)
        .map(|i| {
            let f = i as f64;
            let phase = seed as f64 * 0.37 + f;
            let p = [
                4.0 + 3.0 * f + 2.0 * (0.5 * t + phase).sin(),
                6.0 + 2.0 * f - 1.5 * t,
                2.0 + f,
            ];
            let v = [(0.5 * t + phase).cos(), -1.5, 0.0];
            let mut o = json!({"position": p, "velocity": v, "radius": 0.7});
            if with_bounds {
                o["accel_bound"] = json!(1.0);
            } else {
                o["id"] = json!(format!("o{i}"));
            }
            o
        })
        .collect()
}

fn solve_request(k: u64, preset: SamplePreset) -> String {
    let t = 0.5 + 0.03 * k as f64;
    let v = [3.0 * (k as f64 * 0.1).cos(), 3.0, 1.0];
    json!({
        "reference": {"position": [[1.0, 1.0, 0.5], v, [0.2, 0.0, 0.0], [0.0, 0.1, 0.0]], "heading": [0.1, 0.0]},
        "desired": {"position": [20, 20, 10], "heading": 0.3},
        "obstacles": obstacles(t, true, k),
        "samples": {"preset": preset.name(), "seed": k},
        "previous_target": {"velocity": v, "heading": 0.1},
    })
    .to_string()
}

fn percentile(v: &mut [f64], p: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

fn rss_kib(pid: Option<u32>) -> Option<u64> {
    let path = pid.map_or_else(
        || "/proc/self/status".to_owned(),
        |p| format!("/proc/{p}/status"),
    );
    let s = std::fs::read_to_string(path).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// What one client saw: (status, latency [s]) per request.
fn client(args: &Args, base: &str, c: usize, deadline: Option<Instant>) -> Vec<(u16, f64)> {
    let a = agent();
    let mut out = Vec::with_capacity(args.requests);
    let more = |i: usize| match deadline {
        Some(d) => Instant::now() < d,
        None => i < args.requests + args.warmup,
    };
    match args.scenario.as_str() {
        "solve" => {
            let url = format!("{base}/v1/solve");
            let bodies: Vec<String> = (0..64).map(|k| solve_request(k, args.samples)).collect();
            let mut i = 0;
            while more(i) {
                let body = &bodies[(c * 7 + i) % bodies.len()];
                let t = Instant::now();
                let (s, _) = post(&a, &url, body);
                if i >= args.warmup {
                    out.push((s, t.elapsed().as_secs_f64()));
                }
                i += 1;
            }
        }
        "sessions" => {
            let create = json!({
                "samples": {"preset": args.samples.name(), "seed": c},
                "initial_state": {"t": 0.0, "position": [0,0,0], "velocity": [0,0,0], "attitude": [1,0,0,0], "angular_velocity": [0,0,0]},
                "desired": {"position": [20, 20, 10], "heading": 0.0}
            })
            .to_string();
            let (s, body) = post(&a, &format!("{base}/v1/sessions"), &create);
            assert_eq!(s, 201, "session: {body}");
            let id = serde_json::from_str::<Value>(&body).unwrap()["id"]
                .as_str()
                .unwrap()
                .to_owned();
            let url = format!("{base}/v1/sessions/{id}/tick");
            let mut i = 0;
            while more(i) {
                let t_sim = 0.02 * i as f64;
                let tick = json!({
                    "t": t_sim,
                    "state": {"position": [0.1 * t_sim, 0.1 * t_sim, 0.0], "velocity": [0.1, 0.1, 0.0], "attitude": [1,0,0,0], "angular_velocity": [0,0,0]},
                    "obstacles": obstacles(t_sim, false, c as u64),
                })
                .to_string();
                let t = Instant::now();
                let (s, _) = post(&a, &url, &tick);
                if i >= args.warmup {
                    out.push((s, t.elapsed().as_secs_f64()));
                }
                i += 1;
            }
        }
        other => panic!("unknown scenario {other:?} (solve, sessions)"),
    }
    out
}

fn main() {
    let args = Arc::new(Args::parse());
    let server = match &args.url {
        Some(_) => None,
        None => Some(
            Loopback::start(ServiceConfig {
                backend: args.backend,
                dispatch: DispatchConfig {
                    queue_capacity: args.queue,
                    max_batch: args.max_batch,
                    batch_window: Duration::ZERO,
                },
                max_sessions: 4096,
                log_requests: false,
                token: ccoguide::service::auth::BearerToken::from_env()
                    .unwrap_or_else(|e| panic!("{e}")),
                ..ServiceConfig::default()
            })
            .expect("the service starts"),
        ),
    };
    let base = args
        .url
        .clone()
        .unwrap_or_else(|| server.as_ref().unwrap().url());
    let rss_pid = args.rss_pid;
    let rss_before = rss_kib(rss_pid);
    let deadline = args
        .duration
        .map(|d| Instant::now() + Duration::from_secs_f64(d));
    let started = Instant::now();
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let sampler = args.rss_every.map(|every| {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            let mut samples = Vec::new();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                samples.push((
                    started.elapsed().as_secs_f64(),
                    rss_kib(rss_pid).unwrap_or(0),
                ));
                let until = Instant::now() + Duration::from_secs_f64(every);
                while Instant::now() < until && !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
            samples
        })
    });
    let results: Vec<Vec<(u16, f64)>> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..args.clients)
            .map(|c| {
                let args = Arc::clone(&args);
                let base = base.clone();
                s.spawn(move || client(&args, &base, c, deadline))
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let wall = started.elapsed().as_secs_f64();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let rss: Vec<(f64, u64)> = sampler.map(|h| h.join().unwrap()).unwrap_or_default();
    let all: Vec<(u16, f64)> = results.into_iter().flatten().collect();
    let mut ok: Vec<f64> = all
        .iter()
        .filter(|r| r.0 == 200)
        .map(|r| r.1 * 1e3)
        .collect();
    let mut refused: Vec<f64> = all
        .iter()
        .filter(|r| r.0 == 503)
        .map(|r| r.1 * 1e3)
        .collect();
    let mut statuses = std::collections::BTreeMap::new();
    for r in &all {
        *statuses.entry(r.0.to_string()).or_insert(0u64) += 1;
    }
    let mut metrics_req = ureq::get(format!("{base}/metrics"));
    if let Some(auth) = authorization() {
        metrics_req = metrics_req.header("authorization", auth);
    }
    let metrics = metrics_req
        .call()
        .ok()
        .and_then(|mut r| r.body_mut().read_to_string().ok())
        .unwrap_or_default();
    let metric = |name: &str| {
        metrics
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().last())
            .and_then(|x| x.parse::<f64>().ok())
    };
    let (calls, problems) = (
        metric("ccoguide_batch_size_count"),
        metric("ccoguide_batch_size_sum"),
    );
    let report = json!({
        "scenario": args.scenario,
        "samples": args.samples.name(),
        "backend": args.url.as_ref().map_or(format!("{:?}", args.backend).to_lowercase(), |_| "remote".into()),
        "max_batch": args.max_batch,
        "clients": args.clients,
        "requests": all.len(),
        "wall_s": wall,
        "throughput_per_s": ok.len() as f64 / wall,
        "statuses": statuses,
        "ok_p50_ms": percentile(&mut ok, 0.5),
        "ok_p99_ms": percentile(&mut ok, 0.99),
        "refused_p50_ms": percentile(&mut refused, 0.5),
        "refused_p99_ms": percentile(&mut refused, 0.99),
        "mean_batch": calls.zip(problems).map(|(c, p)| if c > 0.0 { p / c } else { 0.0 }),
        "backend_calls": calls,
        "gpu_fallbacks": metric("ccoguide_gpu_fallbacks_total"),
        "rss_kib_before": rss_before,
        "rss_kib": rss,
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}

//! The HTTP service over a real loopback socket (and `tower::ServiceExt::oneshot` for the
//! fuzzing, where a socket adds nothing): solve parity with the CLI, batches, every error
//! status with its JSON body, the session lifecycle and its all-or-nothing ticks, obstacle
//! forgetting, expiry, the cap, GPU fallback, metrics, the OpenAPI document, and 5 000
//! malformed bodies that never produce a 5xx.

use crate::common;

use std::time::Duration;

use ccoguide::compute::GpuError;
use ccoguide::guidance::backend::{BackendKind, Evaluator, GpuDevice};
use ccoguide::guidance::{EvalJob, Solution};
use ccoguide::service::app::{layered, routes};
use ccoguide::service::server::Loopback;
use ccoguide::service::wire::{SolveResponse, TickResponse};
use ccoguide::service::{AppState, ServiceConfig, app};
use common::{rng, uniform};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

fn cpu_config() -> ServiceConfig {
    ServiceConfig {
        backend: BackendKind::Cpu,
        log_requests: false,
        ..ServiceConfig::default()
    }
}

fn server(config: ServiceConfig) -> Loopback {
    Loopback::start(config).expect("the service starts")
}

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into()
}

/// An answer: status, `Retry-After`, content type and body.
#[derive(Debug)]
struct Answer {
    status: u16,
    retry_after: Option<String>,
    body: String,
}

impl Answer {
    fn json(&self) -> Value {
        serde_json::from_str(&self.body).unwrap_or_else(|e| panic!("{e}: {}", self.body))
    }

    /// The error code of a JSON error body (and its message names something).
    fn error_code(&self) -> String {
        let v = self.json();
        let e = &v["error"];
        assert!(e["message"].as_str().is_some_and(|m| !m.is_empty()), "{v}");
        e["code"]
            .as_str()
            .unwrap_or_else(|| panic!("no error code: {v}"))
            .to_owned()
    }
}

fn answer(mut resp: ureq::http::Response<ureq::Body>) -> Answer {
    let status = resp.status().as_u16();
    let retry_after = resp
        .headers()
        .get("retry-after")
        .map(|v| v.to_str().unwrap().to_owned());
    let body = resp
        .body_mut()
        .with_config()
        .limit(256 << 20)
        .read_to_string()
        .unwrap();
    Answer {
        status,
        retry_after,
        body,
    }
}

fn post(a: &ureq::Agent, url: &str, body: &str) -> Answer {
    answer(
        a.post(url)
            .header("content-type", "application/json")
            .send(body)
            .unwrap(),
    )
}

fn get(a: &ureq::Agent, url: &str) -> Answer {
    answer(a.get(url).call().unwrap())
}

/// Waits for `event` (polled every 10 ms) up to a minute, a bound no loaded machine reaches;
/// the instant it was seen. Tests wait on events, not on sleeps that a busy machine outlasts.
fn wait_for(what: &str, mut event: impl FnMut() -> bool) -> std::time::Instant {
    let start = std::time::Instant::now();
    loop {
        if event() {
            return std::time::Instant::now();
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "waited a minute for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Whether the service at `base` has a job in its evaluator's queue (a batching window holds
/// it there).
fn a_job_is_queued(base: &str) -> bool {
    get(&agent(), &format!("{base}/metrics"))
        .body
        .lines()
        .any(|l| l == "ccoguide_queue_depth 1")
}

/// A seeded random solve request (modes, presets, obstacles, diagnostics, held targets).
fn random_request(r: &mut ChaCha8Rng) -> Value {
    let mode = ["robust", "robust-no-thrust", "original-cco"][r.random_range(0..3)];
    let pos = common::vector(r, 10.0);
    let vel = common::vector(r, 2.0);
    let acc = common::vector(r, 0.5);
    let jerk = common::vector(r, 1.0);
    let row = |v: nalgebra::Vector3<f64>| json!([v.x, v.y, v.z]);
    let obstacles: Vec<Value> = (0..r.random_range(0..6))
        .map(|_| {
            json!({
                "position": row(pos + common::vector(r, 10.0)),
                "velocity": row(common::vector(r, 3.0)),
                "radius": uniform(r, 0.3, 1.0),
                "accel_bound": uniform(r, 0.0, 2.0),
            })
        })
        .collect();
    let preset = ["paper", "default"][r.random_range(0..2)];
    let mut samples = json!({
        "preset": preset,
        "seed": r.random_range(0..1000u64),
    });
    if r.random_bool(0.5) {
        samples["velocity"] = json!(r.random_range(50..600));
        samples["heading"] = json!(r.random_range(4..60));
    }
    let mut req = json!({
        "mode": mode,
        "reference": {"position": [row(pos), row(vel), row(acc), row(jerk)],
                      "heading": [uniform(r, -3.0, 3.0), uniform(r, -0.5, 0.5)]},
        "desired": {"position": row(pos + common::vector(r, 20.0)), "heading": uniform(r, -3.0, 3.0)},
        "obstacles": obstacles,
        "samples": samples,
        "diagnostics": r.random_bool(0.3),
    });
    if r.random_bool(0.3) {
        let v = common::vector(r, 2.5);
        req["previous_target"] = json!({"velocity": row(v), "heading": uniform(r, -3.0, 3.0)});
    }
    req
}

/// The answer without its timing.
fn untimed(mut v: Value) -> Value {
    v.as_object_mut().unwrap().remove("elapsed_us");
    v
}

#[test]
fn solve_answers_as_the_cli_does_on_random_requests() {
    // Given 16 seeded random requests, POST /v1/solve on a CPU service answers each exactly
    // as `ccoguide solve --backend cpu` does, every field but elapsed_us.
    let s = server(cpu_config());
    let a = agent();
    let mut r = rng(81);
    for i in 0..16 {
        let req = random_request(&mut r).to_string();
        let http = post(&a, &format!("{}/v1/solve", s.url()), &req);
        assert_eq!(http.status, 200, "request {i}: {}", http.body);
        let mut cli = std::process::Command::new(env!("CARGO_BIN_EXE_ccoguide"))
            .args(["solve", "--backend", "cpu"])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::io::Write::write_all(cli.stdin.as_mut().unwrap(), req.as_bytes()).unwrap();
        let out = cli.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let cli: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(untimed(http.json()), untimed(cli), "request {i}: {req}");
        // The answer is typed and finite.
        let typed: SolveResponse = serde_json::from_str(&http.body).unwrap();
        assert!(typed.target_velocity.iter().all(|x| x.is_finite()));
    }
}

const GOOD: &str = r#"{"reference": {"position": [[0,0,0],[0,0,0],[0,0,0],[0,0,0]], "heading": [0, 0]},
  "desired": {"position": [20, 20, 10], "heading": 0.0},
  "obstacles": [{"position": [5, 5, 3], "velocity": [0, -1, 0], "radius": 0.7, "accel_bound": 1.2}]}"#;

#[test]
fn a_batch_answers_in_order_with_per_element_errors() {
    // Given a batch of two good requests around a bad element and a non-object, the answer is
    // an array in the same order: the good ones answered as alone, each bad one with its own
    // error naming the element and field.
    let s = server(cpu_config());
    let a = agent();
    let mut r = rng(5);
    let good1 = random_request(&mut r);
    let good2 = random_request(&mut r);
    let mut bad: Value = serde_json::from_str(GOOD).unwrap();
    bad["obstacles"][0]["radius"] = json!(-1.0);
    let batch = json!([good1, bad, good2, 42]);
    let ans = post(
        &a,
        &format!("{}/v1/solve/batch", s.url()),
        &batch.to_string(),
    );
    assert_eq!(ans.status, 200, "{}", ans.body);
    let out = ans.json();
    let items = out.as_array().unwrap();
    assert_eq!(items.len(), 4);
    for (i, good) in [(0, &good1), (2, &good2)] {
        let alone = post(&a, &format!("{}/v1/solve", s.url()), &good.to_string());
        assert_eq!(
            untimed(items[i].clone()),
            untimed(alone.json()),
            "element {i}"
        );
    }
    assert_eq!(items[1]["error"]["code"], "bad_request");
    let msg = items[1]["error"]["message"].as_str().unwrap();
    assert!(msg.contains("[1].obstacles[0].radius"), "{msg}");
    assert_eq!(items[3]["error"]["code"], "bad_request");
    assert!(
        items[3]["error"]["message"]
            .as_str()
            .unwrap()
            .contains("[3]")
    );
    // An empty batch is an empty answer.
    let empty = post(&a, &format!("{}/v1/solve/batch", s.url()), "[]");
    assert_eq!((empty.status, empty.body.as_str()), (200, "[]"));
}

async fn panicking() -> &'static str {
    panic!("a handler that panics")
}

#[test]
fn every_error_status_has_its_json_body() {
    // A route that panics, added before the service's layers (as an embedding program adds
    // its own): the production router has no test hooks.
    let state = AppState::new(ServiceConfig {
        body_limit: 64 * 1024,
        max_sessions: 1,
        ..cpu_config()
    })
    .unwrap();
    let s = Loopback::start_with(state, |st| {
        layered(
            routes(&st).route("/v1/debug/panic", axum::routing::get(panicking)),
            st,
        )
    })
    .unwrap();
    let a = agent();
    let u = |p: &str| format!("{}{p}", s.url());
    // 400: not JSON, a field out of range (named), an unknown field.
    let e = post(&a, &u("/v1/solve"), "{\"reference\": ");
    assert_eq!((e.status, e.error_code().as_str()), (400, "bad_request"));
    let e = post(&a, &u("/v1/solve"), &GOOD.replace("0.7", "-0.7"));
    assert_eq!(e.status, 400);
    assert!(
        e.json()["error"]["message"]
            .as_str()
            .unwrap()
            .starts_with("obstacles[0].radius")
    );
    let e = post(
        &a,
        &u("/v1/solve"),
        &GOOD.replace("\"desired\"", "\"wish\": 1, \"desired\""),
    );
    assert_eq!(e.status, 400);
    // 404: an unknown route, an unknown session.
    let e = get(&a, &u("/v2/nothing"));
    assert_eq!((e.status, e.error_code().as_str()), (404, "not_found"));
    let e = get(&a, &u("/v1/sessions/0123"));
    assert_eq!((e.status, e.error_code().as_str()), (404, "not_found"));
    // 405: a known route, the wrong method.
    let e = get(&a, &u("/v1/solve"));
    assert_eq!(
        (e.status, e.error_code().as_str()),
        (405, "method_not_allowed")
    );
    // 413: a body over the limit.
    let big = format!("{{\"pad\": \"{}\"}}", "x".repeat(70 * 1024));
    let e = post(&a, &u("/v1/solve"), &big);
    assert_eq!(
        (e.status, e.error_code().as_str()),
        (413, "payload_too_large")
    );
    // 415: not JSON.
    let e = answer(
        a.post(&u("/v1/solve"))
            .header("content-type", "text/plain")
            .send(GOOD)
            .unwrap(),
    );
    assert_eq!(
        (e.status, e.error_code().as_str()),
        (415, "unsupported_media_type")
    );
    // 422: a robust session whose tightened rotor band is empty (it takes no slot of the cap).
    let e = post(&a, &u("/v1/sessions"), &empty_band_session("robust"));
    assert_eq!(
        (e.status, e.error_code().as_str()),
        (422, "empty_rotor_band")
    );
    // 503 with Retry-After: past the session cap.
    let create = session_request(0);
    assert_eq!(post(&a, &u("/v1/sessions"), &create).status, 201);
    let e = post(&a, &u("/v1/sessions"), &create);
    assert_eq!((e.status, e.error_code().as_str()), (503, "overloaded"));
    assert!(e.retry_after.is_some());
    // 500: a panic in a handler is logged and answered; the server goes on.
    let e = get(&a, &u("/v1/debug/panic"));
    assert_eq!((e.status, e.error_code().as_str()), (500, "internal"));
    assert_eq!(get(&a, &u("/healthz")).status, 200);
    assert_eq!(post(&a, &u("/v1/solve"), GOOD).status, 200);
}

#[test]
fn a_full_queue_answers_503_at_once() {
    // Given a queue of one job and a batching window of 3 s (the worker waits that long after
    // a first job for more), a solve sent first waits the window out in the queue; seven sent
    // while it waits are refused with 503 + Retry-After, every one before that solve is
    // answered: a refusal waits for nothing. Ordered by events (the queued job seen in the
    // metrics, the answers' arrival), not by timings a loaded machine could stretch: a refusal
    // evaluates nothing, and the window gives it 3 s.
    let s = server(ServiceConfig {
        dispatch: ccoguide::service::dispatch::DispatchConfig {
            queue_capacity: 1,
            max_batch: 64,
            batch_window: Duration::from_secs(3),
        },
        ..cpu_config()
    });
    let base = s.url();
    let url = format!("{base}/v1/solve");
    let post_at = || {
        let a = post(&agent(), &url, GOOD);
        (a, std::time::Instant::now())
    };
    let ((held, held_at), refused) = std::thread::scope(|sc| {
        let held = sc.spawn(post_at);
        wait_for("the first solve to be queued", || a_job_is_queued(&base));
        let others: Vec<_> = (0..7).map(|_| sc.spawn(post_at)).collect();
        let refused: Vec<_> = others.into_iter().map(|h| h.join().unwrap()).collect();
        (held.join().unwrap(), refused)
    });
    assert_eq!(held.status, 200, "{}", held.body);
    for (a, at) in &refused {
        assert_eq!((a.status, a.error_code().as_str()), (503, "overloaded"));
        assert!(a.retry_after.is_some());
        assert!(
            *at < held_at,
            "a refusal came after the queued solve's answer: it waited ({:?} later)",
            at.duration_since(held_at)
        );
    }
    let metrics = get(&agent(), &format!("{base}/metrics")).body;
    assert!(
        metrics.contains("ccoguide_rejections_total{reason=\"queue_full\"} 7"),
        "{metrics}"
    );
}

/// A session request for quad-x at rest at the origin, paper-size samples.
fn session_request(seed: u64) -> String {
    json!({
        "mode": "robust",
        "samples": {"preset": "default", "seed": seed},
        "initial_state": {"t": 0.0, "position": [0,0,0], "velocity": [0,0,0],
                          "attitude": [1,0,0,0], "angular_velocity": [0,0,0]},
        "desired": {"position": [20, 20, 10], "heading": 0.0}
    })
    .to_string()
}

/// Tick `k` (t = 0.02 k) with obstacles `ids` on fixed straight paths.
fn tick_request(k: u32, ids: &[&str]) -> Value {
    let t = 0.02 * f64::from(k);
    let obstacles: Vec<Value> = ids
        .iter()
        .enumerate()
        .map(|(i, id)| {
            let i = i as f64;
            json!({"id": id, "position": [5.0 + i, 5.0 - 1.0 * t, 3.0], "velocity": [0.0, -1.0, 0.0], "radius": 0.7})
        })
        .collect();
    json!({
        "t": t,
        "state": {"position": [0.1 * t, 0.1 * t, 0.05 * t], "velocity": [0.1, 0.1, 0.05],
                  "attitude": [1,0,0,0], "angular_velocity": [0,0,0]},
        "desired": {"heading": 0.1},
        "obstacles": obstacles,
    })
}

/// The session `gusty`'s robust run asks for (quad-x under 3× the paper's bounds: every
/// rotor's tightened band is empty), in `mode`.
fn empty_band_session(mode: &str) -> String {
    use ccoguide::sim::closed_loop::{ClosedLoop, SimConfig, SimMode};
    use ccoguide::sim::scenario::ScenarioKind;
    let cl = ClosedLoop::new(&SimConfig::new(ScenarioKind::Gusty, 0, SimMode::Robust)).unwrap();
    let mut v = serde_json::to_value(cl.session_request().unwrap()).unwrap();
    v["mode"] = json!(mode);
    v.to_string()
}

#[test]
fn a_robust_session_with_an_empty_rotor_band_is_refused_up_front() {
    // Given the bounds of `gusty` on quad-x (margins wider than half of F), creating a robust
    // session answers 422 `empty_rotor_band` with one line naming the rotor, its band and the
    // margins of ΔF and 2K1 + ΔW̄; the same session without the thrust test opens; and a
    // stateless solve with those parameters still answers `no_feasible_sample` (hold).
    let s = server(cpu_config());
    let a = agent();
    let base = s.url();
    let e = post(
        &a,
        &format!("{base}/v1/sessions"),
        &empty_band_session("robust"),
    );
    assert_eq!(
        (e.status, e.error_code().as_str()),
        (422, "empty_rotor_band"),
        "{}",
        e.body
    );
    let msg = e.json()["error"]["message"].as_str().unwrap().to_owned();
    assert_eq!(msg.lines().count(), 1, "{msg}");
    for want in [
        "rotor 1 of 4",
        "tightened band",
        "ΔF",
        "delta_w",
        "epsilon_r",
        "f_max",
    ] {
        assert!(msg.contains(want), "{want:?} not in {msg}");
    }
    // The band quoted is empty: its lower end above its upper end.
    let band: Vec<f64> = msg
        .split_once("= [")
        .unwrap()
        .1
        .split(']')
        .next()
        .unwrap()
        .split(", ")
        .map(|x| x.parse().unwrap())
        .collect();
    assert!(band[0] > band[1], "{band:?}");
    let c = post(
        &a,
        &format!("{base}/v1/sessions"),
        &empty_band_session("robust-no-thrust"),
    );
    assert_eq!(c.status, 201, "{}", c.body);
    let session: Value = serde_json::from_str(&empty_band_session("robust")).unwrap();
    let mut solve: Value = serde_json::from_str(GOOD).unwrap();
    solve["params"] = session["params"].clone();
    solve["vehicle"] = session["vehicle"].clone();
    solve["mode"] = json!("robust");
    let r = post(&a, &format!("{base}/v1/solve"), &solve.to_string());
    assert_eq!(r.status, 200, "{}", r.body);
    assert_eq!(r.json()["outcome"], "no_feasible_sample");
    let m = get(&a, &format!("{base}/metrics")).body;
    assert!(
        m.lines()
            .any(|l| l.starts_with("ccoguide_rejections_total{reason=\"empty_rotor_band\"} 1")),
        "{m}"
    );
}

fn create(a: &ureq::Agent, base: &str, seed: u64) -> String {
    let c = post(a, &format!("{base}/v1/sessions"), &session_request(seed));
    assert_eq!(c.status, 201, "{}", c.body);
    c.json()["id"].as_str().unwrap().to_owned()
}

#[test]
fn a_session_lives_ticks_and_ends() {
    let s = server(cpu_config());
    let a = agent();
    let base = s.url();
    let c = post(&a, &format!("{base}/v1/sessions"), &session_request(3));
    assert_eq!(c.status, 201, "{}", c.body);
    let created = c.json();
    let id = created["id"].as_str().unwrap().to_owned();
    assert_eq!(created["samples"]["preset"], "default");
    assert_eq!(created["samples"]["local"], 400);
    assert_eq!(
        created["reference"]["position"].as_array().unwrap().len(),
        4
    );
    let tick_url = format!("{base}/v1/sessions/{id}/tick");
    for k in 0..3 {
        let r = post(&a, &tick_url, &tick_request(k, &["a"]).to_string());
        assert_eq!(r.status, 200, "{}", r.body);
        let t: TickResponse = serde_json::from_str(&r.body).unwrap();
        assert!((t.reference.t - 0.02 * f64::from(k)).abs() < 1e-12);
        assert_eq!(t.obstacles.len(), 1);
    }
    let view = get(&a, &format!("{base}/v1/sessions/{id}")).json();
    assert_eq!(view["ticks"], 3);
    assert!((view["t"].as_f64().unwrap() - 0.04).abs() < 1e-12);
    assert_eq!(view["obstacles"][0]["id"], "a");
    assert!((view["state"]["velocity"][0].as_f64().unwrap() - 0.1).abs() < 1e-12);
    let del = answer(
        a.delete(&format!("{base}/v1/sessions/{id}"))
            .call()
            .unwrap(),
    );
    assert_eq!(del.status, 204);
    assert_eq!(get(&a, &format!("{base}/v1/sessions/{id}")).status, 404);
    assert_eq!(
        post(&a, &tick_url, &tick_request(3, &[]).to_string()).status,
        404
    );
    let del = answer(
        a.delete(&format!("{base}/v1/sessions/{id}"))
            .call()
            .unwrap(),
    );
    assert_eq!(del.status, 404);
}

#[test]
fn a_rejected_tick_leaves_the_session_as_it_was() {
    // Given two sessions from one request: A gets good, bad, good ticks (each kind of bad
    // input in turn), B only the good ones; every answer of A to a good tick equals B's, and
    // so do their views.
    let s = server(cpu_config());
    let a = agent();
    let base = s.url();
    let (sa, sb) = (create(&a, &base, 11), create(&a, &base, 11));
    let bad_ticks: Vec<Value> = {
        let mut v = Vec::new();
        // The last tick's time again.
        v.push(tick_request(0, &["a"]));
        // A negative radius.
        let mut t = tick_request(1, &["a", "b"]);
        t["obstacles"][1]["radius"] = json!(-0.1);
        v.push(t);
        // Not a unit quaternion.
        let mut t = tick_request(1, &["a"]);
        t["state"]["attitude"] = json!([1, 1, 0, 0]);
        v.push(t);
        // An id twice.
        v.push(tick_request(1, &["a", "a"]));
        // A time before the last.
        v.push(tick_request(0, &["a"]).tap(|t| t["t"] = json!(-1.0)));
        // A time past the longest gap between ticks, and one far past it.
        v.push(tick_request(0, &["a"]).tap(|t| t["t"] = json!(61.0)));
        v.push(tick_request(0, &["a"]).tap(|t| t["t"] = json!(1e300)));
        // A negative radius of a new id.
        v.push(tick_request(1, &["a", "z"]).tap(|t| t["obstacles"][1]["radius"] = json!(-2.0)));
        v
    };
    let tick = |id: &str, body: &Value| {
        post(
            &a,
            &format!("{base}/v1/sessions/{id}/tick"),
            &body.to_string(),
        )
    };
    let first = tick(&sa, &tick_request(0, &["a"]));
    assert_eq!(
        untimed(first.json()),
        untimed(tick(&sb, &tick_request(0, &["a"])).json())
    );
    for (k, bad) in bad_ticks.iter().enumerate() {
        let r = tick(&sa, bad);
        assert_eq!(r.status, 400, "bad tick {k}: {}", r.body);
        let good = tick_request(1 + k as u32, &["a"]);
        let (ra, rb) = (tick(&sa, &good), tick(&sb, &good));
        assert_eq!(ra.status, 200, "{}", ra.body);
        assert_eq!(untimed(ra.json()), untimed(rb.json()), "after bad tick {k}");
    }
    let view = |id: &str| {
        let mut v = get(&a, &format!("{base}/v1/sessions/{id}")).json();
        for k in ["id", "idle_s"] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    assert_eq!(view(&sa), view(&sb));
}

trait Tap: Sized {
    fn tap(mut self, f: impl FnOnce(&mut Self)) -> Self {
        f(&mut self);
        self
    }
}
impl Tap for Value {}

#[test]
fn implausible_states_and_obstacles_are_refused_naming_the_field() {
    // Given a live session, a tick whose state or obstacle is finite but no measurement of a
    // multirotor (1e300 m/s, 2e6 m, 2e3 rad/s, a quaternion off by 1e-2) is answered 400
    // naming the field, and the session answers the next good tick; an f32-rounded quaternion
    // (norm off by ~1e-7) is accepted. The solve request's reference rows and obstacles alike.
    let s = server(cpu_config());
    let a = agent();
    let base = s.url();
    let id = create(&a, &base, 11);
    let url = format!("{base}/v1/sessions/{id}/tick");
    let bad: [(&str, Value, &str); 6] = [
        (
            "/state/velocity",
            json!([1e300, 0.0, 0.0]),
            "state.velocity",
        ),
        ("/state/position", json!([2e6, 0.0, 0.0]), "state.position"),
        (
            "/state/angular_velocity",
            json!([0.0, 0.0, 2e3]),
            "state.angular_velocity",
        ),
        (
            "/state/attitude",
            json!([1.01, 0.0, 0.0, 0.0]),
            "state.attitude",
        ),
        (
            "/obstacles/0/velocity",
            json!([0.0, 1e300, 0.0]),
            "obstacles[0].velocity",
        ),
        (
            "/obstacles/0/position",
            json!([0.0, 0.0, -5e6]),
            "obstacles[0].position",
        ),
    ];
    let mut k = 0;
    for (pointer, value, field) in bad {
        let mut t = tick_request(k, &["a"]);
        *t.pointer_mut(pointer).unwrap() = value;
        let r = post(&a, &url, &t.to_string());
        assert_eq!(r.status, 400, "{pointer}: {}", r.body);
        let msg = r.json()["error"]["message"].as_str().unwrap().to_owned();
        assert!(msg.starts_with(field), "{pointer}: {msg}");
        let mut good = tick_request(k, &["a"]);
        if k % 2 == 1 {
            // A float32 unit quaternion: norm 1 ± 1e-7.
            *good.pointer_mut("/state/attitude").unwrap() =
                json!([0.999_999_9f32 as f64, 0.0, 0.0, 0.0]);
        }
        assert_eq!(post(&a, &url, &good.to_string()).status, 200);
        k += 1;
    }
    let mut solve: Value = serde_json::from_str(GOOD).unwrap();
    solve["reference"]["position"][1] = json!([1e300, 0.0, 0.0]);
    let r = post(&a, &format!("{base}/v1/solve"), &solve.to_string());
    assert_eq!(r.status, 400, "{}", r.body);
    assert!(r.body.contains("reference.position[1]"), "{}", r.body);
    let mut solve: Value = serde_json::from_str(GOOD).unwrap();
    solve["obstacles"][0]["accel_bound"] = json!(1e9);
    let r = post(&a, &format!("{base}/v1/solve"), &solve.to_string());
    assert_eq!(r.status, 400, "{}", r.body);
    assert!(r.body.contains("obstacles[0].accel_bound"), "{}", r.body);
}

#[test]
fn an_obstacle_missing_from_a_tick_is_forgotten() {
    // Given obstacles a and b for 30 ticks, then a alone, then both again: after the tick
    // without b the session tracks only a, and b comes back with a new differentiator (its
    // bound equal to that of a session that first sees b at that tick).
    let s = server(cpu_config());
    let a = agent();
    let base = s.url();
    let (s1, s2) = (create(&a, &base, 2), create(&a, &base, 2));
    let tick = |id: &str, body: Value| {
        let r = post(
            &a,
            &format!("{base}/v1/sessions/{id}/tick"),
            &body.to_string(),
        );
        assert_eq!(r.status, 200, "{}", r.body);
        r.json()
    };
    for k in 0..30 {
        tick(&s1, tick_request(k, &["a", "b"]));
        tick(&s2, tick_request(k, &["a", "c"]));
    }
    let r = tick(&s1, tick_request(30, &["a"]));
    assert_eq!(r["obstacles"].as_array().unwrap().len(), 1);
    let view = get(&a, &format!("{base}/v1/sessions/{s1}")).json();
    let ids: Vec<&str> = view["obstacles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["a"]);
    tick(&s2, tick_request(30, &["a"]));
    // b returns in session 1; session 2 sees b for the first time: same fresh tracker.
    let r1 = tick(&s1, tick_request(31, &["a", "b"]));
    let r2 = tick(&s2, tick_request(31, &["a", "b"]));
    assert_eq!(r1["obstacles"][1], r2["obstacles"][1]);
    assert_eq!(r1["obstacles"][1]["converged"], false);
}

#[test]
fn idle_sessions_expire() {
    // Given a TTL of 1 s, a session is live when looked up at once, is dropped by the sweeper
    // once idle for longer (never earlier: checked against the client's clock, which can only
    // overstate the idle time), then answers 404 and counts as expired. Waits on the event
    // (`/v1/info`'s live count, which does not touch the session), not on a sleep.
    let ttl = Duration::from_secs(1);
    let s = server(ServiceConfig {
        session_ttl: ttl,
        ..cpu_config()
    });
    let a = agent();
    let base = s.url();
    let created = std::time::Instant::now();
    let id = create(&a, &base, 1);
    let session = format!("{base}/v1/sessions/{id}");
    let looked = std::time::Instant::now();
    let first = get(&a, &session);
    // Only a machine that stalled this thread for a whole TTL sees it gone already.
    if first.status == 404 {
        assert!(
            created.elapsed() > ttl,
            "expired before its TTL: {}",
            first.body
        );
    } else {
        assert_eq!(first.status, 200, "{}", first.body);
    }
    let last_use = if first.status == 200 { looked } else { created };
    let gone = wait_for("the sweeper to drop the session", || {
        get(&a, &format!("{base}/v1/info")).json()["sessions"]["live"] == 0
    });
    assert!(
        gone.duration_since(last_use) > ttl,
        "dropped {:?} after its last use, within the TTL",
        gone.duration_since(last_use)
    );
    assert_eq!(get(&a, &session).status, 404);
    let metrics = get(&a, &format!("{base}/metrics")).body;
    assert!(
        metrics.contains("ccoguide_sessions_expired_total 1"),
        "{metrics}"
    );
}

#[test]
fn info_and_metrics_report_the_service() {
    let s = server(cpu_config());
    let a = agent();
    let base = s.url();
    assert_eq!(post(&a, &format!("{base}/v1/solve"), GOOD).status, 200);
    assert_eq!(get(&a, &format!("{base}/healthz")).json()["status"], "ok");
    let info = get(&a, &format!("{base}/v1/info")).json();
    assert_eq!(info["backend"], "cpu");
    assert_eq!(info["limits"]["velocity_samples"], 65536);
    assert_eq!(info["queue"]["capacity"], 256);
    assert_eq!(info["version"], env!("CARGO_PKG_VERSION"));
    let m = get(&a, &format!("{base}/metrics")).body;
    for name in [
        "ccoguide_requests_total{route=\"/v1/solve\",status=\"200\"} 1",
        "ccoguide_request_duration_seconds_bucket",
        "ccoguide_batch_size_count",
        "ccoguide_backend_calls_total{backend=\"cpu\"}",
        "ccoguide_queue_depth",
        "ccoguide_sessions_live",
        "ccoguide_gpu_fallbacks_total 0",
    ] {
        assert!(m.contains(name), "{name} missing in\n{m}");
    }
}

#[test]
fn the_openapi_document_is_in_sync() {
    // The served document equals docs/openapi.json (regenerate with
    // UPDATE_OPENAPI=1 cargo test --release --test it the_openapi), and every route of
    // the router is in it.
    let doc = ccoguide::service::openapi::document();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/openapi.json");
    if std::env::var_os("UPDATE_OPENAPI").is_some() {
        std::fs::write(path, format!("{doc}\n")).unwrap();
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert_eq!(committed.trim_end(), doc, "docs/openapi.json is stale");
    let s = server(cpu_config());
    let served = get(&agent(), &format!("{}/openapi.json", s.url()));
    assert_eq!(served.body, doc);
    let v: Value = serde_json::from_str(&doc).unwrap();
    let paths = v["paths"].as_object().unwrap();
    for (route, methods) in [
        ("/v1/solve", &["post"][..]),
        ("/v1/solve/batch", &["post"]),
        ("/v1/sessions", &["post"]),
        ("/v1/sessions/{id}", &["get", "delete"]),
        ("/v1/sessions/{id}/tick", &["post"]),
        ("/healthz", &["get"]),
        ("/v1/info", &["get"]),
        ("/metrics", &["get"]),
        ("/openapi.json", &["get"]),
    ] {
        for m in methods {
            assert!(paths[route].get(*m).is_some(), "{m} {route} missing");
        }
    }
    assert_eq!(paths.len(), 9, "routes in the document: {:?}", paths.keys());
}

/// A GPU lost for good: each call fails as a lost wgpu device does, and so does reopening it.
#[derive(Debug)]
struct LostGpu;

impl GpuDevice for LostGpu {
    fn adapter_name(&self) -> &str {
        "lost"
    }

    fn solve_batch(&mut self, _: &mut [EvalJob<'_>]) -> Result<Vec<Solution>, GpuError> {
        Err(GpuError::Dispatch("the device was lost".into()))
    }

    fn reopen(&mut self) -> Result<(), GpuError> {
        Err(GpuError::Dispatch("the device was lost".into()))
    }
}

#[test]
fn with_the_gpu_failing_every_request_is_answered_on_the_cpu() {
    let config = ServiceConfig {
        backend: BackendKind::Gpu,
        ..cpu_config()
    };
    // A device lost for good: every call and every reopening fails (no adapter needed).
    let evaluator = Evaluator::with_gpu(Box::new(LostGpu));
    let s = Loopback::start_with(
        AppState::with_evaluator(config, evaluator).expect("the state opens"),
        app,
    )
    .expect("the service starts");
    let a = agent();
    let base = s.url();
    for _ in 0..3 {
        let r = post(&a, &format!("{base}/v1/solve"), GOOD);
        assert_eq!(r.status, 200, "{}", r.body);
        assert_eq!(r.json()["backend"], "cpu");
    }
    let info = get(&a, &format!("{base}/v1/info")).json();
    assert_eq!(info["backend"], "gpu");
    let m = get(&a, &format!("{base}/metrics")).body;
    assert!(m.contains("ccoguide_gpu_fallbacks_total 3"), "{m}");
}

/// One malformed or random request for the fuzzer: (method, path, content type, body).
fn junk(
    r: &mut ChaCha8Rng,
    good: &str,
    session: &str,
) -> (String, String, Option<String>, Vec<u8>) {
    let json_ct = Some("application/json".to_owned());
    let post_solve = |b: Vec<u8>| {
        (
            "POST".to_owned(),
            "/v1/solve".to_owned(),
            Some("application/json".to_owned()),
            b,
        )
    };
    match r.random_range(0..13) {
        // Truncated JSON.
        0 => {
            let cut = r.random_range(0..good.len());
            post_solve(good.as_bytes()[..cut].to_vec())
        }
        // Random bytes replaced.
        1 => {
            let mut b = good.as_bytes().to_vec();
            for _ in 0..r.random_range(1..8) {
                let i = r.random_range(0..b.len());
                b[i] = r.random_range(0..=255u8);
            }
            post_solve(b)
        }
        // A number replaced by a value of another type or a non-finite literal.
        2 => {
            let subs = [
                "\"x\"",
                "true",
                "null",
                "{}",
                "[]",
                "NaN",
                "Infinity",
                "-Infinity",
                "1e999",
                "-1e400",
                "18446744073709551616",
                "-3",
            ];
            let sub = subs[r.random_range(0..subs.len())];
            let digits: Vec<usize> = good
                .char_indices()
                .filter(|(_, c)| c.is_ascii_digit())
                .map(|(i, _)| i)
                .collect();
            let i = digits[r.random_range(0..digits.len())];
            let mut s = good.to_owned();
            s.replace_range(i..=i, sub);
            post_solve(s.into_bytes())
        }
        // Deep nesting.
        3 => {
            let n = r.random_range(100..10_001);
            let body = format!("{}{}", "[".repeat(n), "]".repeat(n));
            let body = if r.random_bool(0.5) {
                good.replacen("\"obstacles\": [", &format!("\"obstacles\": [{body},"), 1)
            } else {
                body
            };
            post_solve(body.into_bytes())
        }
        // Huge arrays (rare: they are big).
        4 if r.random_bool(0.1) => {
            let n = r.random_range(1_025..70_000);
            let what = if r.random_bool(0.5) {
                format!(
                    "\"samples\": {{\"velocity\": [{}]}}, \"obstacles\"",
                    vec!["[0,0,0]"; n].join(",")
                )
            } else {
                format!(
                    "\"obstacles\": [{}], \"x\"",
                    vec!["{\"position\":[1,1,1],\"velocity\":[0,0,0],\"radius\":1}"; n].join(",")
                )
            };
            post_solve(good.replacen("\"obstacles\"", &what, 1).into_bytes())
        }
        // Wrong content types.
        5 => {
            let cts = [
                None,
                Some("text/plain"),
                Some("application/xml"),
                Some("application/json-patch"),
                Some("multipart/form-data"),
            ];
            let ct = cts[r.random_range(0..cts.len())].map(str::to_owned);
            (
                "POST".into(),
                "/v1/solve".into(),
                ct,
                good.as_bytes().to_vec(),
            )
        }
        // Unicode junk in session ids (percent-encoded into the path), and bytes that are
        // not UTF-8 at all.
        6 => {
            let bytes: Vec<u8> = if r.random_bool(0.3) {
                (0..r.random_range(1..40))
                    .map(|_| r.random_range(0x80..=0xFFu8))
                    .collect()
            } else {
                let id: String = (0..r.random_range(1..40))
                    .map(|_| char::from_u32(r.random_range(0x20..0x2FFF)).unwrap_or('?'))
                    .collect();
                id.into_bytes()
            };
            let enc: String = bytes.iter().map(|b| format!("%{b:02X}")).collect();
            let (m, p) = [
                ("GET", format!("/v1/sessions/{enc}")),
                ("DELETE", format!("/v1/sessions/{enc}")),
                ("POST", format!("/v1/sessions/{enc}/tick")),
            ][r.random_range(0..3)]
            .clone();
            (
                m.to_owned(),
                p,
                json_ct,
                tick_request(1, &["a"]).to_string().into_bytes(),
            )
        }
        // Random routes and methods.
        7 => {
            let ms = ["GET", "PUT", "PATCH", "DELETE", "POST", "OPTIONS"];
            let ps = [
                "/",
                "/v1",
                "/v1/solve",
                "/v1/solve/batch",
                "/v1/sessions",
                "/metrics",
                "/healthz",
                "/v1/info",
                "/openapi.json",
                "/v1/sessions/x/tick/more",
            ];
            (
                ms[r.random_range(0..ms.len())].into(),
                ps[r.random_range(0..ps.len())].into(),
                json_ct,
                good.as_bytes().to_vec(),
            )
        }
        // Random JSON trees to every POST route.
        8 => {
            let v = random_value(r, 0);
            let ps = [
                "/v1/solve",
                "/v1/solve/batch",
                "/v1/sessions",
                &format!("/v1/sessions/{session}/tick"),
            ];
            (
                "POST".into(),
                ps[r.random_range(0..ps.len())].to_owned(),
                json_ct,
                v.to_string().into_bytes(),
            )
        }
        // Mutated session ticks on a live session.
        9 => {
            let mut t = tick_request(r.random_range(0..5), &["a", "b"]);
            let keys = ["t", "state", "desired", "obstacles"];
            t[keys[r.random_range(0..keys.len())]] = random_value(r, 2);
            (
                "POST".into(),
                format!("/v1/sessions/{session}/tick"),
                json_ct,
                t.to_string().into_bytes(),
            )
        }
        // Mutated session creation.
        10 => {
            let mut c: Value = serde_json::from_str(&session_request(1)).unwrap();
            let keys = [
                "mode",
                "samples",
                "initial_state",
                "desired",
                "params",
                "tracking",
                "control_dt",
                "vehicle",
            ];
            c[keys[r.random_range(0..keys.len())]] = random_value(r, 2);
            (
                "POST".into(),
                "/v1/sessions".into(),
                json_ct,
                c.to_string().into_bytes(),
            )
        }
        // Finite but implausible magnitudes (guidance::plausible) in a tick's state and
        // obstacles, or in a solve's reference rows, obstacles and goal.
        11 => {
            let huge = [1e300, -1e300, 2e6, -1e7, 5e3, f64::MAX];
            let x = json!(huge[r.random_range(0..huge.len())]);
            if r.random_bool(0.5) {
                let mut t = tick_request(r.random_range(0..5), &["a", "b"]);
                let at = [
                    "/state/position/0",
                    "/state/velocity/1",
                    "/state/angular_velocity/2",
                    "/state/attitude/0",
                    "/obstacles/0/position/2",
                    "/obstacles/1/velocity/0",
                    "/obstacles/0/radius",
                ];
                *t.pointer_mut(at[r.random_range(0..at.len())]).unwrap() = x;
                (
                    "POST".into(),
                    format!("/v1/sessions/{session}/tick"),
                    json_ct,
                    t.to_string().into_bytes(),
                )
            } else {
                let mut v: Value = serde_json::from_str(good).unwrap();
                let at = [
                    "/reference/position/0/0",
                    "/reference/position/1/1",
                    "/reference/position/3/2",
                    "/reference/heading/1",
                    "/obstacles/0/velocity/0",
                    "/obstacles/0/accel_bound",
                    "/desired/position/0",
                ];
                *v.pointer_mut(at[r.random_range(0..at.len())]).unwrap() = x;
                post_solve(v.to_string().into_bytes())
            }
        }
        // A solve with a field replaced by a random value.
        _ => {
            let mut v: Value = serde_json::from_str(good).unwrap();
            let keys = [
                "mode",
                "vehicle",
                "reference",
                "desired",
                "obstacles",
                "samples",
                "backend",
                "diagnostics",
                "previous_target",
                "params",
            ];
            v[keys[r.random_range(0..keys.len())]] = random_value(r, 1);
            post_solve(v.to_string().into_bytes())
        }
    }
}

fn random_value(r: &mut ChaCha8Rng, depth: u32) -> Value {
    match r.random_range(0..if depth > 3 { 5 } else { 8 }) {
        0 => Value::Null,
        1 => json!(r.random_bool(0.5)),
        2 => json!(uniform(r, -1e6, 1e6)),
        3 => json!(r.random_range(-5i64..100_000)),
        4 => {
            let words = ["robust", "paper", "\u{1F680}", "", "quad-x", "auto", "gpu"];
            json!(words[r.random_range(0..words.len())])
        }
        5 => Value::Array(
            (0..r.random_range(0..5))
                .map(|_| random_value(r, depth + 1))
                .collect(),
        ),
        _ => {
            let keys = [
                "position", "velocity", "heading", "radius", "t", "preset", "local", "seed", "h",
                "mass", "id", "\u{0}",
            ];
            Value::Object(
                (0..r.random_range(0..5))
                    .map(|_| {
                        (
                            keys[r.random_range(0..keys.len())].to_owned(),
                            random_value(r, depth + 1),
                        )
                    })
                    .collect(),
            )
        }
    }
}

#[test]
fn five_thousand_malformed_bodies_never_give_a_5xx() {
    // Given 5 000 seeded malformed or random requests (truncated JSON, wrong types, non-finite
    // literals, implausible magnitudes, 10 000-deep nesting, huge arrays, wrong content types,
    // unicode junk in ids, random routes), none is answered 5xx, every error is the JSON error shape, every 200 of
    // a solve is a finite answer, and a good request afterwards answers as before.
    use tower::ServiceExt;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let state = ccoguide::service::AppState::new(ServiceConfig {
            body_limit: 1 << 20,
            ..cpu_config()
        })
        .unwrap();
        let router = app(state);
        let call = |m: &str, p: &str, ct: Option<&str>, body: Vec<u8>| {
            let mut req = axum::http::Request::builder().method(m).uri(p);
            if let Some(ct) = ct {
                req = req.header("content-type", ct);
            }
            let req = req.body(axum::body::Body::from(body)).unwrap();
            let router = router.clone();
            async move {
                let resp = router.oneshot(req).await.unwrap();
                let status = resp.status().as_u16();
                let bytes = axum::body::to_bytes(resp.into_body(), 64 << 20)
                    .await
                    .unwrap();
                (status, bytes)
            }
        };
        let (st, before) = call("POST", "/v1/solve", Some("application/json"), GOOD.into()).await;
        assert_eq!(st, 200);
        let (st, created) = call(
            "POST",
            "/v1/sessions",
            Some("application/json"),
            session_request(4).into_bytes(),
        )
        .await;
        assert_eq!(st, 201);
        let session = serde_json::from_slice::<Value>(&created).unwrap()["id"]
            .as_str()
            .unwrap()
            .to_owned();
        let mut r = rng(2026);
        let mut by_status = std::collections::BTreeMap::new();
        for i in 0..5000 {
            let (m, p, ct, body) = junk(&mut r, GOOD, &session);
            let (st, bytes) = call(&m, &p, ct.as_deref(), body.clone()).await;
            *by_status.entry(st).or_insert(0) += 1;
            assert!(
                st < 500,
                "case {i}: {m} {p} {ct:?} -> {st}: {}",
                String::from_utf8_lossy(&bytes)
            );
            if st >= 400 {
                let v: Value =
                    serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("case {i}: {e}"));
                assert!(
                    v["error"]["code"].is_string() && v["error"]["message"].is_string(),
                    "case {i}: {v}"
                );
            }
            if st == 200 && p == "/v1/solve" {
                let typed: SolveResponse =
                    serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("case {i}: {e}"));
                assert!(
                    typed
                        .target_velocity
                        .iter()
                        .chain([&typed.target_heading, &typed.elapsed_us])
                        .all(|x| x.is_finite())
                );
            }
        }
        eprintln!("statuses of the 5 000 cases: {by_status:?}");
        let (st, after) = call("POST", "/v1/solve", Some("application/json"), GOOD.into()).await;
        assert_eq!(st, 200);
        let (b, a): (Value, Value) = (
            serde_json::from_slice(&before).unwrap(),
            serde_json::from_slice(&after).unwrap(),
        );
        assert_eq!(untimed(b), untimed(a));
    });
}

#[test]
fn sigterm_lets_the_request_in_flight_finish_then_exits_0() {
    use std::io::BufRead;
    // A batching window of three seconds keeps a solve in flight (queued) that long; the signal
    // goes once the metrics show it queued, and must come before its answer (events, not a
    // sleep that a loaded machine could outlast either way).
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_ccoguide"))
        .args([
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--backend",
            "cpu",
            "--batch-window-us",
            "3000000",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = serde_json::from_str::<Value>(&line).unwrap()["listening"]
        .as_str()
        .unwrap()
        .to_owned();
    let base = format!("http://{addr}");
    let url = format!("{base}/v1/solve");
    let inflight = std::thread::spawn(move || {
        let a = post(&agent(), &url, GOOD);
        (a, std::time::Instant::now())
    });
    wait_for("the solve to be queued", || a_job_is_queued(&base));
    let signalled = std::time::Instant::now(); // the signal goes after this
    let kill = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let (ans, answered) = inflight.join().unwrap();
    assert_eq!(ans.status, 200, "{}", ans.body);
    assert!(ans.json()["outcome"].is_string(), "{}", ans.body);
    assert!(
        signalled < answered,
        "the request ended before the signal ({:?} before)",
        signalled.duration_since(answered)
    );
    let status = child.wait().unwrap();
    assert!(status.success(), "exit status {status}");
}

#[test]
fn a_tick_that_certifies_nothing_escalates_and_says_so() {
    // Given a robust session with the `default` samples (escalation 4) and one with
    // `samples.escalate: 0`, ticked with obstacles closing in from six sides (every sample
    // inside the CCO): the first answers `escalated: true` with its fallback, the second
    // `false`; /metrics counts the escalations and the outcomes; a factor past the request
    // limit is refused naming samples.escalate.
    let s = server(cpu_config());
    let a = agent();
    let base = s.url();
    let open = |escalate: Option<u64>| -> (Value, String) {
        let mut req: Value = serde_json::from_str(&session_request(5)).unwrap();
        if let Some(e) = escalate {
            req["samples"]["escalate"] = json!(e);
        }
        let c = post(&a, &format!("{base}/v1/sessions"), &req.to_string());
        assert_eq!(c.status, 201, "{}", c.body);
        let v = c.json();
        let id = v["id"].as_str().unwrap().to_owned();
        (v, id)
    };
    let closing = json!({
        "t": 0.0,
        "state": {"position": [0,0,0], "velocity": [0,0,0],
                  "attitude": [1,0,0,0], "angular_velocity": [0,0,0]},
        "obstacles": [
            {"id": "px", "position": [4,0,0], "velocity": [-2,0,0], "radius": 1.5},
            {"id": "nx", "position": [-4,0,0], "velocity": [2,0,0], "radius": 1.5},
            {"id": "py", "position": [0,4,0], "velocity": [0,-2,0], "radius": 1.5},
            {"id": "ny", "position": [0,-4,0], "velocity": [0,2,0], "radius": 1.5},
            {"id": "pz", "position": [0,0,4], "velocity": [0,0,-2], "radius": 1.5},
            {"id": "nz", "position": [0,0,-4], "velocity": [0,0,2], "radius": 1.5}]
    });
    let (created, id) = open(None);
    assert_eq!(created["samples"]["escalate"], 4);
    let r = post(
        &a,
        &format!("{base}/v1/sessions/{id}/tick"),
        &closing.to_string(),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let t = r.json();
    assert_eq!(t["outcome"], "max_time_to_collision", "{t}");
    assert_eq!(t["escalated"], true, "{t}");
    // 800 uniform + 400 local, 4 × more, the bridge (9) and v_pref.
    assert_eq!(t["counts"]["velocity_samples"], 5 * 1_200 + 9 + 1, "{t}");
    let (created, id) = open(Some(0));
    assert_eq!(created["samples"]["escalate"], 0);
    let r = post(
        &a,
        &format!("{base}/v1/sessions/{id}/tick"),
        &closing.to_string(),
    );
    let t = r.json();
    assert_eq!(t["escalated"], false, "{t}");
    assert_eq!(t["counts"]["velocity_samples"], 1_200 + 9 + 1, "{t}");
    let m = get(&a, &format!("{base}/metrics")).body;
    for line in [
        "ccoguide_escalations_total 1",
        "ccoguide_outcomes_total{outcome=\"max_time_to_collision\"} 2",
    ] {
        assert!(m.contains(line), "{line} missing in\n{m}");
    }
    let mut req: Value = serde_json::from_str(&session_request(5)).unwrap();
    // (15 000 + 400) × 5 = 77 000 velocity samples past the 65 536 of a request.
    req["samples"]["velocity"] = json!(15_000);
    let c = post(&a, &format!("{base}/v1/sessions"), &req.to_string());
    assert_eq!(c.status, 400, "{}", c.body);
    assert!(
        c.json()["error"]["message"]
            .as_str()
            .unwrap()
            .contains("samples.escalate"),
        "{}",
        c.body
    );
}

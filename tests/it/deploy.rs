//! The service tried as a client on a network would try it (README, *Deploying*): oversized and
//! slow bodies, half headers, a crowd of slow connections against a vehicle's ticks, the
//! connection cap, and the bearer token end to end (`sim --service` included). Raw sockets
//! where a well-behaved HTTP client would not misbehave on purpose.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use crate::common;

use ccoguide::guidance::backend::BackendKind;
use ccoguide::service::ServiceConfig;
use ccoguide::service::auth::BearerToken;
use ccoguide::service::limits::Limits;
use ccoguide::service::server::Loopback;
use serde_json::{Value, json};

fn config(limits: Limits) -> ServiceConfig {
    ServiceConfig {
        backend: BackendKind::Cpu,
        log_requests: false,
        limits,
        ..ServiceConfig::default()
    }
}

/// A CPU service on a loopback port with `limits`.
fn server(limits: Limits) -> Loopback {
    Loopback::start(config(limits)).unwrap()
}

fn connect(s: &Loopback) -> TcpStream {
    let c = TcpStream::connect(s.addr()).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    c
}

/// Reads until the peer closes (or the read timeout): everything received.
fn read_to_close(c: &mut TcpStream) -> Vec<u8> {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match c.read(&mut buf) {
            Ok(0) | Err(_) => return out,
            Ok(n) => out.extend_from_slice(&buf[..n]),
        }
    }
}

/// One HTTP/1.1 response on a kept-alive connection: (status, body).
fn read_response(c: &mut TcpStream) -> (u16, String) {
    let mut head = Vec::new();
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        assert_eq!(c.read(&mut byte).unwrap(), 1, "connection closed mid-head");
        head.push(byte[0]);
    }
    let head = String::from_utf8(head).unwrap();
    let status = head[9..12].parse().unwrap();
    let len: usize = head
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case("content-length")
                .then(|| v.trim().parse().unwrap())
        })
        .unwrap_or(0);
    let mut body = vec![0u8; len];
    c.read_exact(&mut body).unwrap();
    (status, String::from_utf8(body).unwrap())
}

fn metric(s: &Loopback, name: &str) -> f64 {
    let text = ureq::get(format!("{}/metrics", s.url()))
        .call()
        .unwrap()
        .body_mut()
        .read_to_string()
        .unwrap();
    text.lines()
        .find(|l| l.starts_with(name))
        .and_then(|l| l.split_whitespace().last())
        .map_or(0.0, |x| x.parse().unwrap())
}

#[test]
fn a_declared_oversized_body_is_refused_413_before_it_is_read() {
    // Given the 8 MiB limit, a request that announces 64 MiB (and 9 MiB) and then sends a few
    // bytes is answered 413 with the JSON error shape within 1 s, and its connection closed.
    let s = server(Limits::default());
    for declared in [64u64 << 20, 9 << 20] {
        let mut c = connect(&s);
        let started = Instant::now();
        write!(
            c,
            "POST /v1/solve HTTP/1.1\r\nhost: x\r\ncontent-type: application/json\r\ncontent-length: {declared}\r\n\r\n{{\"ref"
        )
        .unwrap();
        let got = String::from_utf8_lossy(&read_to_close(&mut c)).into_owned();
        let took = started.elapsed();
        eprintln!("{declared} bytes announced: answered after {took:?}");
        assert!(got.starts_with("HTTP/1.1 413"), "{declared}: {got}");
        assert!(got.contains("\"payload_too_large\""), "{got}");
        assert!(took < Duration::from_secs(1), "{declared}: {took:?}");
    }
    assert!(
        metric(
            &s,
            "ccoguide_rejections_total{reason=\"payload_too_large\"}"
        ) >= 2.0
    );
}

#[test]
fn half_a_header_is_disconnected_within_the_header_timeout() {
    // Given a 400 ms header timeout, a client that sends half a request head is disconnected
    // after it (not before 300 ms, and well within 5 s on a loaded machine), counted as a
    // header timeout; an idle kept-alive connection is closed the same way.
    let limits = Limits {
        header_timeout: Duration::from_millis(400),
        ..Limits::default()
    };
    let s = server(limits);
    let mut c = connect(&s);
    let started = Instant::now();
    c.write_all(b"POST /v1/solve HTTP/1.1\r\nhost: x\r\ncontent-ty")
        .unwrap();
    let got = read_to_close(&mut c);
    let took = started.elapsed();
    eprintln!("half a head: closed after {took:?}");
    assert!(
        took >= Duration::from_millis(300) && took < Duration::from_secs(5),
        "closed after {took:?}"
    );
    assert!(!got.starts_with(b"HTTP/1.1 200"), "answered a half head");
    // Kept alive after one answer, then idle: closed after the same timeout.
    let mut c = connect(&s);
    c.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n")
        .unwrap();
    assert_eq!(read_response(&mut c).0, 200);
    let idle = Instant::now();
    assert!(read_to_close(&mut c).is_empty());
    eprintln!(
        "idle kept-alive connection: closed after {:?}",
        idle.elapsed()
    );
    assert!(
        idle.elapsed() < Duration::from_secs(5),
        "{:?}",
        idle.elapsed()
    );
    assert!(metric(&s, "ccoguide_rejections_total{reason=\"header_timeout\"}") >= 1.0);
}

#[test]
fn a_body_slower_than_the_minimum_rate_is_cut_off_with_408() {
    // Given 2 000 bytes/s after a 300 ms grace, a body of 20 000 declared bytes sent 10 bytes
    // every 100 ms is answered 408 (JSON) and its connection closed, long before the 30 s
    // request timeout; a body at full speed on the same server is answered.
    let limits = Limits {
        header_timeout: Duration::from_millis(300),
        min_body_rate: 2_000,
        ..Limits::default()
    };
    let s = server(limits);
    let mut c = connect(&s);
    c.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let started = Instant::now();
    write!(
        c,
        "POST /v1/solve HTTP/1.1\r\nhost: x\r\ncontent-type: application/json\r\ncontent-length: 20000\r\n\r\n"
    )
    .unwrap();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    while started.elapsed() < Duration::from_secs(10) {
        if c.write_all(b"          ").is_err() {
            break;
        }
        match c.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(_) => {}
        }
        if got.ends_with(b"}}") {
            break;
        }
    }
    let got = String::from_utf8_lossy(&got).into_owned();
    eprintln!("slow body: answered after {:?}", started.elapsed());
    assert!(got.starts_with("HTTP/1.1 408"), "{got}");
    assert!(got.contains("\"request_timeout\""), "{got}");
    assert!(started.elapsed() < Duration::from_secs(10));
    assert!(metric(&s, "ccoguide_rejections_total{reason=\"slow_body\"}") >= 1.0);
    let ok = ureq::get(format!("{}/healthz", s.url())).call().unwrap();
    assert_eq!(ok.status(), 200);
}

/// A vehicle ticking one session of a server at 50 Hz simulated time.
struct Vehicle {
    agent: ureq::Agent,
    url: String,
    k: u32,
}

impl Vehicle {
    fn new(s: &Loopback, seed: u64) -> Self {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .build()
            .into();
        let create = json!({
            "samples": {"preset": "paper", "seed": seed},
            "initial_state": {"t": 0.0, "position": [0,0,0], "velocity": [0,0,0], "attitude": [1,0,0,0], "angular_velocity": [0,0,0]},
            "desired": {"position": [20, 20, 10], "heading": 0.0}
        });
        let mut r = agent
            .post(format!("{}/v1/sessions", s.url()))
            .header("content-type", "application/json")
            .send(create.to_string())
            .unwrap();
        assert_eq!(r.status(), 201);
        let body: Value = serde_json::from_str(&r.body_mut().read_to_string().unwrap()).unwrap();
        let id = body["id"].as_str().unwrap().to_owned();
        Self {
            agent,
            url: format!("{}/v1/sessions/{id}/tick", s.url()),
            k: 0,
        }
    }

    /// One tick: its round trip [s] and whether it was answered 200.
    fn tick(&mut self) -> (f64, bool) {
        let t = 0.02 * f64::from(self.k);
        self.k += 1;
        let tick = json!({
            "t": t,
            "state": {"position": [0.1 * t, 0.1 * t, 0.0], "velocity": [0.1, 0.1, 0.0], "attitude": [1,0,0,0], "angular_velocity": [0,0,0]},
            "obstacles": [{"id": "a", "position": [5.0, 5.0 - t, 3.0], "velocity": [0, -1, 0], "radius": 0.7}],
        });
        let started = Instant::now();
        let resp = self
            .agent
            .post(&self.url)
            .header("content-type", "application/json")
            .send(tick.to_string())
            .unwrap();
        (started.elapsed().as_secs_f64(), resp.status() == 200)
    }
}

fn p99(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[(0.99 * v.len() as f64).ceil() as usize - 1]
}

/// 2 000 connections to `s`, each holding half a request head, all of them accepted by the
/// server when this returns: a fresh connection made after them is answered, and the accept
/// loop takes connections in the order they arrived.
fn slow_crowd(s: &Loopback) -> Vec<TcpStream> {
    let crowd = (0..2000)
        .map(|_| {
            let mut c = TcpStream::connect(s.addr()).unwrap();
            c.write_all(b"POST /v1/solve HTTP/1.1\r\nhost: x\r\ncontent-le")
                .unwrap();
            c
        })
        .collect();
    let mut last = TcpStream::connect(s.addr()).unwrap();
    last.write_all(b"GET /v1/info HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n")
        .unwrap();
    let mut answer = Vec::new();
    last.read_to_end(&mut answer).unwrap();
    assert!(
        answer.starts_with(b"HTTP/1.1 200"),
        "the server answers beside the crowd"
    );
    crowd
}

#[test]
fn two_thousand_slow_connections_do_not_stop_a_vehicle() {
    // Given a server whose header timeout outlasts the test (so that an attack holds all its
    // connections), a vehicle's ticks in blocks of 200, every other block while 2 000
    // connections each hold half a request head: every tick is answered 200, and the ticks'
    // p99 under the attack (the median of its five blocks' p99s) stays within 2× of their p99
    // without it (the worst of its five blocks). On a loaded 2-core machine a block's p99
    // flips between ~0.7 ms and ~9 ms with the other processes (measured with and without the
    // attack alike), so the quiet side is taken at its worst block: the machine's own stalls
    // in this run. Five blocks each, not three: in a full-suite run two of three attack blocks
    // once fell on the other tests' load and none of the quiet ones (0.83, 4.25, 3.24 against
    // 0.97 ms). A server that the crowd slowed down would lose by far more (or time out).
    let limits = Limits {
        header_timeout: Duration::from_secs(120),
        ..Limits::default()
    };
    let s = server(limits);
    let mut v = Vehicle::new(&s, 1);
    for _ in 0..30 {
        // Warm: tables, allocations, the connection.
        v.tick();
    }
    let (mut without, mut with) = (Vec::new(), Vec::new());
    let mut all_ok = true;
    for block in 0..10 {
        let attack = (block % 2 == 1).then(|| slow_crowd(&s));
        let mut times = Vec::with_capacity(200);
        for _ in 0..200 {
            let (t, ok) = v.tick();
            times.push(t);
            all_ok &= ok;
        }
        if let Some(mut attack) = attack {
            // The attack's connections are all still open: none was answered or closed.
            for c in attack.iter_mut().step_by(97) {
                c.set_nonblocking(true).unwrap();
                let mut byte = [0u8; 1];
                assert!(
                    matches!(c.read(&mut byte), Err(e) if e.kind() == std::io::ErrorKind::WouldBlock),
                    "an attack connection was closed or answered"
                );
            }
            with.push(p99(times));
            drop(attack);
            // Let the server see the 2 000 closes before the next quiet block.
            std::thread::sleep(Duration::from_millis(300));
        } else {
            without.push(p99(times));
        }
    }
    let ms = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{:.2}", x * 1e3))
            .collect::<Vec<_>>()
            .join(", ")
    };
    eprintln!(
        "block p99s [ms]: without {}, with {}",
        ms(&without),
        ms(&with)
    );
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let p_without = without.iter().copied().fold(0.0, f64::max);
    let p_with = median(with);
    eprintln!(
        "tick p99 without the attack {:.2} ms, with 2 000 slow connections {:.2} ms",
        p_without * 1e3,
        p_with * 1e3
    );
    assert!(all_ok, "a tick was not answered 200");
    assert!(
        p_with <= 2.0 * p_without,
        "p99 {:.2} ms under the attack against {:.2} ms without",
        p_with * 1e3,
        p_without * 1e3
    );
}

#[test]
fn past_the_connection_cap_new_connections_are_refused_and_open_ones_served() {
    // Given --max-connections 4 and four kept-alive connections, a fifth is closed at once
    // without an answer (counted), the four are still served, and once one closes a new one
    // is served again.
    let limits = Limits {
        max_connections: 4,
        ..Limits::default()
    };
    let s = server(limits);
    let ask = |c: &mut TcpStream| {
        c.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n")
            .unwrap();
        read_response(c).0
    };
    let mut open: Vec<TcpStream> = (0..4).map(|_| connect(&s)).collect();
    for c in &mut open {
        assert_eq!(ask(c), 200);
    }
    let mut fifth = connect(&s);
    let _ = fifth.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n");
    let started = Instant::now();
    assert!(
        read_to_close(&mut fifth).is_empty(),
        "the fifth was answered"
    );
    assert!(started.elapsed() < Duration::from_secs(5));
    for c in &mut open {
        assert_eq!(ask(c), 200);
    }
    assert!(
        metric_on(
            &mut open[0],
            "ccoguide_rejections_total{reason=\"connection_cap\"}"
        ) >= 1.0
    );
    drop(open.pop());
    // The server notices the close and frees the permit: a new connection is served.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let mut c = connect(&s);
        let _ = c.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n");
        let got = read_to_close_or_response(&mut c);
        if got == Some(200) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "no connection served after one closed"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A metric read over an open connection (a new one would be refused at the cap).
fn metric_on(c: &mut TcpStream, name: &str) -> f64 {
    c.write_all(b"GET /metrics HTTP/1.1\r\nhost: x\r\n\r\n")
        .unwrap();
    let (status, text) = read_response(c);
    assert_eq!(status, 200);
    text.lines()
        .find(|l| l.starts_with(name))
        .and_then(|l| l.split_whitespace().last())
        .map_or(0.0, |x| x.parse().unwrap())
}

/// The status of the answer on `c`, or None when it is closed without one.
fn read_to_close_or_response(c: &mut TcpStream) -> Option<u16> {
    let mut b = [0u8; 12];
    c.read_exact(&mut b).ok()?;
    std::str::from_utf8(&b[9..12]).ok()?.parse().ok()
}

fn token_file(name: &str, content: &str) -> std::path::PathBuf {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("deploy");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, content).unwrap();
    p
}

#[test]
fn a_token_guards_every_v1_route_and_health_stays_open() {
    // Given a token file with a trailing newline (trimmed), no token and a wrong one get 401
    // with the JSON shape and WWW-Authenticate, the right one is served; /healthz,
    // /openapi.json and /metrics stay open, /metrics too unless protected.
    let path = token_file("token", "c0rrect-h0rse\n");
    let token = BearerToken::from_file(&path).unwrap();
    let a: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    for protect_metrics in [false, true] {
        let s = Loopback::start(ServiceConfig {
            token: Some(token.clone()),
            protect_metrics,
            ..config(Limits::default())
        })
        .unwrap();
        let info = |auth: Option<&str>| {
            let mut r = a.get(format!("{}/v1/info", s.url()));
            if let Some(h) = auth {
                r = r.header("authorization", h);
            }
            r.call().unwrap()
        };
        for auth in [None, Some("Bearer wrong"), Some("Bearer c0rrect-h0rse")] {
            let mut r = info(auth);
            let status = r.status().as_u16();
            if auth == Some("Bearer c0rrect-h0rse") {
                assert_eq!(status, 200);
                continue;
            }
            assert_eq!(status, 401, "{auth:?}");
            let www = r
                .headers()
                .get("www-authenticate")
                .unwrap()
                .to_str()
                .unwrap();
            assert!(www.starts_with("Bearer"), "{www}");
            let body: Value =
                serde_json::from_str(&r.body_mut().read_to_string().unwrap()).unwrap();
            assert_eq!(body["error"]["code"], "unauthorized", "{body}");
            assert!(!body.to_string().contains("c0rrect"));
        }
        // A POST without the token is refused before its body is parsed.
        let r = a
            .post(format!("{}/v1/solve", s.url()))
            .header("content-type", "application/json")
            .send("not even json")
            .unwrap();
        assert_eq!(r.status(), 401);
        for open in ["/healthz", "/openapi.json"] {
            assert_eq!(
                a.get(format!("{}{open}", s.url())).call().unwrap().status(),
                200
            );
        }
        let m = a
            .get(format!("{}/metrics", s.url()))
            .call()
            .unwrap()
            .status();
        assert_eq!(m, if protect_metrics { 401 } else { 200 });
    }
}

#[test]
fn sim_flies_against_a_served_token_with_the_same_variable() {
    // Given `ccoguide serve --token-file F` on a free port, `sim --service URL` flies with
    // CCOGUIDE_TOKEN_FILE=F and fails, with one line naming the 401, without it.
    let path = token_file("sim-token", "  s1m-t0ken  \n");
    let (mut serve, addr) = common::spawn_serve(
        &[
            "--addr",
            "127.0.0.1:0",
            "--backend",
            "cpu",
            "--token-file",
            path.to_str().unwrap(),
        ],
        false,
    );
    let out = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("deploy-sim");
    let sim = |with_token: bool| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_ccoguide"));
        c.args([
            "sim",
            "--service",
            &format!("http://{addr}"),
            "--duration",
            "0.5",
        ])
        .arg("--out")
        .arg(&out)
        .env("RUST_LOG", "error");
        if with_token {
            c.env("CCOGUIDE_TOKEN_FILE", &path);
        } else {
            c.env_remove("CCOGUIDE_TOKEN_FILE");
        }
        c.output().unwrap()
    };
    let ok = sim(true);
    let flown = sim(false);
    let _ = serve.kill();
    let _ = serve.wait();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let summary: Value = serde_json::from_slice(&ok.stdout).unwrap();
    assert_eq!(summary["failed"], json!(false), "{summary}");
    assert!(summary["guidance_ticks"].as_u64().unwrap() >= 25);
    // Without the token the session is refused: the run records why and stops.
    let summary: Value = serde_json::from_slice(&flown.stdout).unwrap();
    let why = summary["failed"]["message"].as_str().unwrap_or_default();
    assert!(why.contains("401"), "{summary}");
}

#[test]
fn a_non_loopback_address_without_a_token_is_warned_about() {
    // Given `serve --addr 0.0.0.0:0` without a token, the log warns at start.
    let (mut serve, addr) = common::spawn_serve(&["--addr", "0.0.0.0:0", "--backend", "cpu"], true);
    assert!(addr.starts_with("0.0.0.0:"), "{addr}");
    let _ = serve.kill();
    let out = serve.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("without authentication"), "{err}");
}

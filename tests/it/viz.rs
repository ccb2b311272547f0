//! Runs and sessions in Foxglove: a `sim` run's MCAP read back with the `mcap` crate (topics,
//! schemas, one message per tick, log times, obstacle positions against `timeseries.csv`, the
//! sample cloud against the tick's counts and target), the cloud changing no choice, Monte
//! Carlo recordings exactly for the runs that collided, an unwritable path refused before the
//! run, and a live session seen over the Foxglove WebSocket (advertised, streamed,
//! unadvertised), a client that never reads not slowing the ticks.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ccoguide::guidance::backend::BackendKind;
use ccoguide::service::server::Loopback;
use ccoguide::service::{AppState, ServiceConfig, app};
use ccoguide::sim::closed_loop::{CloudEvery, RunOutput, SimConfig, SimMode, Transport, run};
use ccoguide::sim::output::write_run;
use ccoguide::sim::scenario::ScenarioKind;
use ccoguide::viz::CloudClass;
use ccoguide::viz::scene::{CLOUD_SCALE, log_time};
use foxglove::Decode;
use foxglove::messages::{FrameTransform, PointCloud, SceneUpdate};
use serde_json::{Value, json};

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `paper-mc` seed 0, robust, the first 4 s (the closest approach comes at 2.8 s), in process.
fn config(mcap: Option<PathBuf>, cloud: CloudEvery) -> SimConfig {
    let mut c = SimConfig::new(ScenarioKind::PaperMc, 0, SimMode::Robust);
    c.scenario.duration = 4.0;
    c.transport = Transport::InProcess;
    c.mcap = mcap;
    c.mcap_cloud = cloud;
    c
}

/// One field of a protobuf message as it travels.
#[derive(Clone, Copy, Debug)]
enum Raw<'a> {
    Varint(u64),
    Fixed64(u64),
    Bytes(&'a [u8]),
    Fixed32(u32),
}

fn varint(b: &mut &[u8]) -> u64 {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = b[0];
        *b = &b[1..];
        v |= u64::from(byte & 0x7f) << shift;
        if byte < 0x80 {
            break;
        }
    }
    v
}

/// The fields of a protobuf message by field number (a reader written from the wire format,
/// independent of the SDK that wrote it).
fn fields(mut b: &[u8]) -> BTreeMap<u32, Vec<Raw<'_>>> {
    let mut out: BTreeMap<u32, Vec<Raw>> = BTreeMap::new();
    while !b.is_empty() {
        let key = varint(&mut b);
        let raw = match key & 7 {
            0 => Raw::Varint(varint(&mut b)),
            1 => {
                let (x, rest) = b.split_at(8);
                b = rest;
                Raw::Fixed64(u64::from_le_bytes(x.try_into().unwrap()))
            }
            2 => {
                let n = varint(&mut b) as usize;
                let (x, rest) = b.split_at(n);
                b = rest;
                Raw::Bytes(x)
            }
            5 => {
                let (x, rest) = b.split_at(4);
                b = rest;
                Raw::Fixed32(u32::from_le_bytes(x.try_into().unwrap()))
            }
            w => panic!("wire type {w}"),
        };
        out.entry((key >> 3) as u32).or_default().push(raw);
    }
    out
}

/// The field numbers of message `name` in a protobuf schema (a FileDescriptorSet).
fn field_numbers(schema: &[u8], name: &str) -> BTreeMap<String, u32> {
    use prost::Message;
    let set = foxglove::prost_types::FileDescriptorSet::decode(schema).unwrap();
    let short = name.rsplit('.').next().unwrap();
    let msg = set
        .file
        .iter()
        .flat_map(|f| &f.message_type)
        .find(|m| m.name() == short)
        .unwrap_or_else(|| panic!("no message {name} in the schema"));
    msg.field
        .iter()
        .map(|f| (f.name().to_owned(), f.number() as u32))
        .collect()
}

/// A decoded `ccoguide` telemetry message: field name → the f64 (doubles), u64 (integers),
/// or string it holds.
#[derive(Debug, Default)]
struct Telemetry {
    numbers: BTreeMap<String, f64>,
    strings: BTreeMap<String, String>,
    rotor_thrust_n: Vec<f64>,
}

fn telemetry(data: &[u8], numbers: &BTreeMap<String, u32>) -> Telemetry {
    let f = fields(data);
    let mut t = Telemetry::default();
    for (name, n) in numbers {
        for raw in f.get(n).into_iter().flatten() {
            match (*raw, name.as_str()) {
                (Raw::Bytes(b), "rotor_thrust_n") => t.rotor_thrust_n.extend(
                    b.chunks(8)
                        .map(|c| f64::from_le_bytes(c.try_into().unwrap())),
                ),
                (Raw::Fixed64(x), "rotor_thrust_n") => t.rotor_thrust_n.push(f64::from_bits(x)),
                (Raw::Bytes(b), _) => {
                    t.strings
                        .insert(name.clone(), String::from_utf8(b.to_vec()).unwrap());
                }
                (Raw::Fixed64(x), _) => {
                    t.numbers.insert(name.clone(), f64::from_bits(x));
                }
                (Raw::Varint(x), _) => {
                    t.numbers.insert(name.clone(), x as f64);
                }
                (Raw::Fixed32(x), _) => {
                    t.numbers.insert(name.clone(), f32::from_bits(x).into());
                }
            }
        }
    }
    t
}

/// Every message of an MCAP file: topic → (schema name, [(log time, data)]).
pub(crate) fn read_mcap(path: &Path) -> BTreeMap<String, (String, Vec<u8>, Vec<(u64, Vec<u8>)>)> {
    let bytes = std::fs::read(path).unwrap();
    let mut topics: BTreeMap<String, (String, Vec<u8>, Vec<(u64, Vec<u8>)>)> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        topics
            .entry(m.channel.topic.clone())
            .or_insert_with(|| (schema.name.clone(), schema.data.to_vec(), Vec::new()))
            .2
            .push((m.log_time, m.data.to_vec()));
    }
    topics
}

/// The rows of `timeseries.csv` by time (exact: a row's `t_s` prints the f64 it holds).
fn csv_rows(path: &Path) -> (Vec<String>, BTreeMap<u64, Vec<f64>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(str::to_owned).collect();
    let rows = r
        .records()
        .map(|rec| {
            let v: Vec<f64> = rec.unwrap().iter().map(|x| x.parse().unwrap()).collect();
            (v[0].to_bits(), v)
        })
        .collect();
    (header, rows)
}

#[test]
fn a_sim_runs_mcap_reads_back_topic_by_topic() {
    // Given a 4 s robust run recorded with the cloud on every 5th tick: every topic has its
    // schema; each per-tick topic one message per tick, at log times equal to the ticks' times;
    // the obstacles where timeseries.csv puts them (its clearances from its own vehicle
    // positions, to 1e-9 m); each cloud's classes match its tick's counts, and its chosen point
    // is the target (to f32 rounding, 1e-4 m).
    let dir = out_dir("foxglove-sim");
    let mcap = dir.join("run.mcap");
    let out: RunOutput = run(&config(Some(mcap.clone()), CloudEvery::Nth(5))).unwrap();
    write_run(&dir, &out).unwrap();
    let recorded = out.recorded.clone().unwrap().unwrap();
    assert_eq!(recorded.path, mcap);
    let topics = read_mcap(&mcap);
    let ticks = out.summary.guidance_ticks as usize;
    assert_eq!(ticks, 201);
    for (topic, schema) in [
        ("/tf", "foxglove.FrameTransform"),
        ("/vehicle/pose", "foxglove.PoseInFrame"),
        ("/vehicle/trajectory", "foxglove.SceneUpdate"),
        ("/goal", "foxglove.SceneUpdate"),
        ("/obstacles", "foxglove.SceneUpdate"),
        ("/guidance/arrows", "foxglove.SceneUpdate"),
        ("/guidance/reference", "foxglove.SceneUpdate"),
        ("/guidance/samples", "foxglove.PointCloud"),
    ] {
        let got = &topics
            .get(topic)
            .unwrap_or_else(|| panic!("{topic} missing"))
            .0;
        assert_eq!(got, schema, "{topic}");
    }
    let telemetry_schema = &topics["/telemetry"];
    assert!(
        telemetry_schema.0.ends_with("Telemetry"),
        "{}",
        telemetry_schema.0
    );
    let numbers = field_numbers(&telemetry_schema.1, &telemetry_schema.0);
    // Tick j is at control step 20 j (1 kHz control, 50 Hz guidance).
    let tick_time = |j: usize| (20 * j) as f64 / 1000.0;
    for topic in [
        "/tf",
        "/vehicle/pose",
        "/obstacles",
        "/guidance/arrows",
        "/guidance/reference",
        "/telemetry",
    ] {
        let msgs = &topics[topic].2;
        assert_eq!(msgs.len(), ticks, "{topic}");
        for (j, (at, _)) in msgs.iter().enumerate() {
            assert_eq!(*at, log_time(tick_time(j)), "{topic} message {j}");
        }
    }
    assert_eq!(topics["/goal"].2.len(), 1);
    assert_eq!(topics["/guidance/samples"].2.len(), ticks.div_ceil(5));
    // Obstacles against the CSV.
    let (header, rows) = csv_rows(&dir.join("timeseries.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let rho_b = 0.5;
    for (j, (_, data)) in topics["/obstacles"].2.iter().enumerate() {
        let row = &rows[&tick_time(j).to_bits()];
        let r = nalgebra::Vector3::new(row[col("r_x_m")], row[col("r_y_m")], row[col("r_z_m")]);
        let update = SceneUpdate::decode(&data[..]).unwrap();
        for i in 0..5 {
            let e = update
                .entities
                .iter()
                .find(|e| e.id == format!("obstacle/o{i}"))
                .unwrap();
            let s = &e.spheres[0];
            let p = s.pose.as_ref().unwrap().position.as_ref().unwrap();
            let radius = s.size.as_ref().unwrap().x / 2.0;
            let clearance = (r - nalgebra::Vector3::new(p.x, p.y, p.z)).norm() - rho_b - radius;
            let want = row[col(&format!("clearance{}_m", i + 1))];
            assert!(
                (clearance - want).abs() < 1e-9,
                "tick {j} obstacle {i}: {clearance} vs {want}"
            );
        }
    }
    // Clouds against their ticks' counts and targets.
    let telemetry_at: BTreeMap<u64, Telemetry> = topics["/telemetry"]
        .2
        .iter()
        .map(|(at, d)| (*at, telemetry(d, &numbers)))
        .collect();
    let tf_at: BTreeMap<u64, FrameTransform> = topics["/tf"]
        .2
        .iter()
        .map(|(at, d)| (*at, FrameTransform::decode(&d[..]).unwrap()))
        .collect();
    let mut checked = 0;
    for (at, data) in &topics["/guidance/samples"].2 {
        let cloud = PointCloud::decode(&data[..]).unwrap();
        let stride = cloud.point_stride as usize;
        let class_at = cloud
            .fields
            .iter()
            .find(|f| f.name == "class")
            .unwrap()
            .offset as usize;
        let mut counts = [0usize; 4];
        let mut chosen = Vec::new();
        for p in cloud.data.chunks(stride) {
            let c = p[class_at] as usize;
            counts[c] += 1;
            if c == CloudClass::Chosen as usize {
                let x = |o: usize| f64::from(f32::from_le_bytes(p[o..o + 4].try_into().unwrap()));
                chosen.push(nalgebra::Vector3::new(x(0), x(4), x(8)));
            }
        }
        let t = &telemetry_at[at];
        let samples = t.numbers["velocity_samples"] as usize;
        let outside = t.numbers["outside_cco"] as usize;
        let feasible_pairs = t.numbers.get("feasible_pairs").copied().unwrap_or(0.0);
        assert_eq!(counts.iter().sum::<usize>(), samples);
        let chosen_outside = usize::from(t.strings["outcome"] == "collision_free");
        assert_eq!(
            counts[0] + (counts[3] - chosen_outside),
            samples - outside,
            "inside"
        );
        assert_eq!(counts[1] + counts[2] + chosen_outside, outside, "outside");
        // A sample with a feasible heading exists exactly when some pair is feasible.
        assert_eq!(counts[2] + counts[3] > 0, feasible_pairs > 0.0);
        assert_eq!(counts[3] > 0, t.strings["outcome"] != "no_feasible_sample");
        if let Some(p) = chosen.first() {
            let tf = &tf_at[at];
            let r = tf.translation.as_ref().unwrap();
            let target = (p - nalgebra::Vector3::new(r.x, r.y, r.z)) / CLOUD_SCALE;
            let want = t.numbers["target_speed_mps"];
            assert!(
                (target.norm() - want).abs() < 1e-4,
                "{} vs {want}",
                target.norm()
            );
        }
        checked += 1;
    }
    assert_eq!(checked, ticks.div_ceil(5));
    // The figure of the closest approach's cloud.
    let closest = out.closest_cloud.as_ref().unwrap();
    assert!(dir.join(format!("samples_t{:.2}.png", closest.t)).exists());
    eprintln!(
        "run.mcap: {} bytes for {ticks} ticks, written in {:.3} s",
        recorded.bytes, recorded.write_s
    );
}

#[test]
fn recording_the_cloud_changes_no_choice() {
    // The cloud's ticks evaluate every pair; the choice is the early exit's, so the run is the
    // same with the cloud on every tick as without a recording (every summary field but the
    // timings).
    let dir = out_dir("foxglove-same");
    let with = run(&config(Some(dir.join("run.mcap")), CloudEvery::Nth(1))).unwrap();
    let without = run(&config(None, CloudEvery::Never)).unwrap();
    let untimed = |o: &RunOutput| {
        let mut v = serde_json::to_value(&o.summary).unwrap();
        for k in ["wall_s", "guidance_p50_us", "guidance_p99_us"] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    assert_eq!(untimed(&with), untimed(&without));
    assert_eq!(with.series.len(), without.series.len());
    for (a, b) in with.series.iter().zip(&without.series) {
        assert_eq!(a.r, b.r, "t = {}", a.t);
    }
}

#[test]
fn montecarlo_keeps_recordings_exactly_for_the_runs_that_collided() {
    // Given 4 original-CCO runs (seed 1 collides, README), `--mcap collided` leaves a file for
    // each run that collided or failed in runs.csv, and no other file.
    let dir = out_dir("foxglove-mc");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ccoguide"))
        .args([
            "montecarlo",
            "--runs",
            "4",
            "--modes",
            "original-cco",
            "--out",
        ])
        .arg(&dir)
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut r = csv::Reader::from_path(dir.join("runs.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    let at = |n: &str| header.iter().position(|h| h == n).unwrap();
    let mut want: Vec<String> = Vec::new();
    for rec in r.records() {
        let rec = rec.unwrap();
        if rec[at("collisions")].parse::<u32>().unwrap() > 0 || !rec[at("failed")].is_empty() {
            want.push(format!(
                "{}-seed{}.mcap",
                &rec[at("mode")],
                &rec[at("seed")]
            ));
        }
    }
    let mut got: Vec<String> = std::fs::read_dir(dir.join("mcap"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    got.sort();
    want.sort();
    assert!(!want.is_empty(), "no run collided: the test shows nothing");
    assert_eq!(got, want);
}

#[test]
fn an_unwritable_mcap_path_is_refused_before_the_run() {
    let dir = out_dir("foxglove-bad");
    let started = Instant::now();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ccoguide"))
        .args(["sim", "--mcap", "/proc/no-such-dir/run.mcap", "--out"])
        .arg(&dir)
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("/proc/no-such-dir/run.mcap"), "{err}");
    // Refused before the run: nothing written, and well under a run's time.
    assert!(!dir.join("summary.json").exists());
    assert!(started.elapsed() < Duration::from_secs(10));
}

/// A live service with a Foxglove WebSocket on a free port: (service, ws URL).
fn live_service() -> (Loopback, String) {
    let state = AppState::new(ServiceConfig {
        backend: BackendKind::Cpu,
        log_requests: false,
        foxglove: Some("127.0.0.1:0".parse().unwrap()),
        ..ServiceConfig::default()
    })
    .unwrap();
    let ws = format!("ws://{}", state.0.live.as_ref().unwrap().addr());
    (Loopback::start_with(state, app).unwrap(), ws)
}

fn http() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into()
}

fn post(a: &ureq::Agent, url: &str, body: &Value) -> (u16, Value) {
    let mut r = a
        .post(url)
        .header("content-type", "application/json")
        .send(body.to_string())
        .unwrap();
    let status = r.status().as_u16();
    let text = r.body_mut().read_to_string().unwrap();
    (status, serde_json::from_str(&text).unwrap_or(Value::Null))
}

fn create_session(a: &ureq::Agent, base: &str) -> String {
    let (status, body) = post(
        a,
        &format!("{base}/v1/sessions"),
        &json!({
            "samples": {"preset": "paper", "seed": 3},
            "initial_state": {"t": 0.0, "position": [0,0,0], "velocity": [0,0,0], "attitude": [1,0,0,0], "angular_velocity": [0,0,0]},
            "desired": {"position": [20, 20, 10], "heading": 0.0}
        }),
    );
    assert_eq!(status, 201, "{body}");
    body["id"].as_str().unwrap().to_owned()
}

fn tick(k: u32, obstacle: [f64; 3]) -> Value {
    let t = 0.02 * f64::from(k);
    json!({
        "t": t,
        "state": {"position": [0.1 * t, 0.1 * t, 0.0], "velocity": [0.1, 0.1, 0.0], "attitude": [1,0,0,0], "angular_velocity": [0,0,0]},
        "obstacles": [{"id": "a", "position": obstacle, "velocity": [0, -1, 0], "radius": 0.7}],
    })
}

#[test]
fn a_live_session_is_advertised_streamed_and_unadvertised() {
    // Given `serve --foxglove` on free ports and a WebSocket client speaking foxglove.sdk.v1: a
    // new session's channels are advertised under /sessions/{id}/; subscribed to its
    // obstacles, the client receives a SceneUpdate whose obstacle is where the tick put it; on
    // DELETE the channels are unadvertised.
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::Message;
    let (s, ws_url) = live_service();
    let base = s.url();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let a = http();
        let id = tokio::task::block_in_place(|| create_session(&a, &base));
        let prefix = format!("/sessions/{id}/");
        let (mut ws, channels) = connect_and_await_session(&ws_url, &id).await;
        let ours: Vec<u64> = channels
            .iter()
            .filter(|(t, _)| t.starts_with(&prefix))
            .map(|(_, id)| *id)
            .collect();
        assert!(ours.len() >= 8, "{channels:?}");
        let obstacles = channels[&format!("{prefix}obstacles")];
        ws.send(Message::Text(
            json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": obstacles}]})
                .to_string()
                .into(),
        ))
        .await
        .unwrap();
        // Tick until a message of the subscription arrives (the subscription takes a moment).
        let mut k = 0;
        let position = [5.0, 4.5, 3.0];
        let update = loop {
            assert!(k < 200, "no message on the obstacles channel");
            let (status, body) = tokio::task::block_in_place(|| {
                post(
                    &a,
                    &format!("{base}/v1/sessions/{id}/tick"),
                    &tick(k, position),
                )
            });
            assert_eq!(status, 200, "{body}");
            k += 1;
            let got = tokio::time::timeout(Duration::from_millis(200), async {
                loop {
                    match ws.next().await {
                        Some(Ok(Message::Binary(b))) if b[0] == 1 => {
                            let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                            if sub == 7 {
                                return Some(SceneUpdate::decode(&b[13..]).unwrap());
                            }
                        }
                        Some(Ok(_)) => {}
                        _ => return None,
                    }
                }
            })
            .await;
            if let Ok(Some(u)) = got {
                break u;
            }
        };
        let e = update
            .entities
            .iter()
            .find(|e| e.id == "obstacle/a")
            .unwrap();
        let p = e.spheres[0]
            .pose
            .as_ref()
            .unwrap()
            .position
            .as_ref()
            .unwrap();
        assert_eq!([p.x, p.y, p.z], position);
        // DELETE: the session's channels are unadvertised.
        let del = tokio::task::block_in_place(|| {
            a.delete(format!("{base}/v1/sessions/{id}")).call().unwrap()
        });
        assert_eq!(del.status(), 204);
        let mut gone: Vec<u64> = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(20);
        while ours.iter().any(|c| !gone.contains(c)) {
            assert!(
                Instant::now() < deadline,
                "not unadvertised: {ours:?} vs {gone:?}"
            );
            if let Some(v) = next_json(&mut ws).await {
                if v["op"] == "unadvertise" {
                    gone.extend(
                        v["channelIds"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|x| x.as_u64().unwrap()),
                    );
                }
            }
        }
    });
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// The next message of `ws` (within 10 s): its JSON when it is a text (JSON) message, None
/// for a binary one.
async fn next_json(ws: &mut Ws) -> Option<Value> {
    use futures_util::StreamExt;
    use tokio_tungstenite::tungstenite::Message;
    let msg = tokio::time::timeout(Duration::from_secs(10), ws.next())
        .await
        .expect("a message")
        .unwrap()
        .unwrap();
    match msg {
        Message::Text(text) => Some(serde_json::from_str(&text).unwrap()),
        _ => None,
    }
}

/// Connects a Foxglove WebSocket client (foxglove.sdk.v1) and waits for the advertisement of
/// session `id`'s channels: the client and those channels' ids by topic.
async fn connect_and_await_session(ws_url: &str, id: &str) -> (Ws, BTreeMap<String, u64>) {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut req = ws_url.into_client_request().unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, resp) = tokio_tungstenite::connect_async(req).await.unwrap();
    assert_eq!(
        resp.headers().get("sec-websocket-protocol").unwrap(),
        "foxglove.sdk.v1"
    );
    let prefix = format!("/sessions/{id}/");
    let mut channels: BTreeMap<String, u64> = BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !channels.contains_key(&format!("{prefix}telemetry")) {
        assert!(Instant::now() < deadline, "no advertisement for {prefix}");
        if let Some(v) = next_json(&mut ws).await {
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    let topic = c["topic"].as_str().unwrap();
                    if topic.starts_with(&prefix) {
                        channels.insert(topic.to_owned(), c["id"].as_u64().unwrap());
                    }
                }
            }
        }
    }
    (ws, channels)
}

#[test]
fn a_client_that_never_reads_does_not_slow_the_ticks() {
    // Given a WebSocket client subscribed to every channel of a session that then never reads
    // a byte (the socket's buffers fill and stay full), 300 ticks of the session asking for
    // their cloud are all answered 200 and their median latency stays within 2× of the same
    // session's ticks without the client (medians: the tails on this shared machine are its
    // other processes'); both printed. The quiet side is 300 ticks before the client came and
    // 300 after it left, taken at the slower of the two: a stall of the machine during one
    // block is the machine's, as in the deploy test.
    use futures_util::SinkExt;
    use tokio_tungstenite::tungstenite::Message;
    let (s, ws_url) = live_service();
    let base = s.url();
    let a = http();
    let id = create_session(&a, &base);
    let url = format!("{base}/v1/sessions/{id}/tick");
    let mut k = 0;
    let ticks = |n: usize, k: &mut u32| -> Vec<f64> {
        (0..n)
            .map(|_| {
                let mut body = tick(*k, [5.0, 5.0 - 0.02 * f64::from(*k), 3.0]);
                body["diagnostics"] = json!(true);
                let started = Instant::now();
                let (status, resp) = post(&a, &url, &body);
                assert_eq!(status, 200, "{resp}");
                *k += 1;
                started.elapsed().as_secs_f64()
            })
            .collect()
    };
    let _ = ticks(30, &mut k);
    let mut before = ticks(300, &mut k);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let (ws, channels) = rt.block_on(async {
        let (mut ws, channels) = connect_and_await_session(&ws_url, &id).await;
        let subs: Vec<Value> = channels
            .values()
            .enumerate()
            .map(|(i, c)| json!({"id": i + 1, "channelId": c}))
            .collect();
        ws.send(Message::Text(
            json!({"op": "subscribe", "subscriptions": subs})
                .to_string()
                .into(),
        ))
        .await
        .unwrap();
        (ws, channels)
    });
    assert!(channels.len() >= 8, "{channels:?}");
    // From here on nobody reads `ws`.
    let mut during = ticks(300, &mut k);
    drop(ws);
    let mut after = ticks(300, &mut k);
    let pct = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[(0.99 * v.len() as f64) as usize])
    };
    let (q1, q2) = (pct(&mut before), pct(&mut after));
    let (b50, b99) = if q1.0 >= q2.0 { q1 } else { q2 };
    let (d50, d99) = pct(&mut during);
    eprintln!(
        "tick p50 · p99 without a client (the slower of before and after) {:.2} · {:.2} ms, with one that never reads {:.2} · {:.2} ms",
        b50 * 1e3,
        b99 * 1e3,
        d50 * 1e3,
        d99 * 1e3
    );
    assert!(
        d50 <= 2.0 * b50,
        "median {:.2} ms against {:.2} ms",
        d50 * 1e3,
        b50 * 1e3
    );
}

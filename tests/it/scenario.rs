//! Scenario files: the built-ins are the files that read back, `paper-mc` and `track` fly the
//! runs of the code before scenario files existed, explicit obstacles fly as generated ones
//! do, sensing is seeded, and bad files get one line naming the field.

use ccoguide::guidance::samples::SamplePreset;
use ccoguide::sim::closed_loop::{SimConfig, SimMode, run, run_sample_seed, run_samples};
use ccoguide::sim::scenario::{Motion, ScenarioKind};
use ccoguide::sim::scenario_file::{ObstacleSpec, ObstaclesSpec, ScenarioSpec};

#[test]
fn every_builtin_is_the_file_that_reads_back() {
    // Given each shipped file, it parses, and printing it gives the file byte for byte (every
    // field written, defaults included), which parses to the same scenario.
    for k in ScenarioKind::ALL {
        let spec = ScenarioSpec::parse(k.file()).unwrap_or_else(|e| panic!("{}: {e}", k.name()));
        assert_eq!(spec.name, k.name());
        assert!(
            !spec.description.is_empty(),
            "{} documents what it tests",
            k.name()
        );
        assert_eq!(
            spec.to_file(),
            k.file(),
            "{} is in canonical form",
            k.name()
        );
        assert_eq!(ScenarioSpec::parse(&spec.to_file()).unwrap(), spec);
        assert_eq!(spec.has_obstacles(), k != ScenarioKind::Track);
    }
}

#[test]
fn paper_mc_and_track_fly_the_runs_of_the_code_before_scenario_files() {
    // Given the summaries that the code of main 4d47edf wrote (tests/it/data/
    // legacy_summaries.json: `ccoguide sim --scenario S --seed N --mode M --in-process
    // [--samples paper --params '{"horizon": 5}']`, every run then drawing its samples from
    // samples.seed 7), the built-in files fly the same runs bit for bit when the sample seed
    // is fixed at 7, the fallback ranks by the grid t_col (`fallback: "grid"`, the rule of
    // that code) and no tick escalates (`samples.escalate = 0`): every field equal but the
    // timings (f64 compared exactly, through their
    // shortest round-trip representation).
    let legacy: serde_json::Value =
        serde_json::from_str(include_str!("data/legacy_summaries.json")).unwrap();
    let timing = ["guidance_p50_us", "guidance_p99_us", "wall_s"];
    for case in legacy.as_array().unwrap() {
        let kind = ScenarioKind::from_name(case["scenario"].as_str().unwrap()).unwrap();
        let seed = case["seed"].as_u64().unwrap();
        let mode: SimMode = serde_json::from_value(case["mode"].clone()).unwrap();
        let preset: SamplePreset = serde_json::from_value(case["samples"].clone()).unwrap();
        let mut c = SimConfig::new(kind, seed, mode);
        c.record_every = 0;
        c.samples = run_samples(preset, seed, Some(7));
        // That code's `default` preset (200 local samples, no escalation) and horizon (2.5 s).
        if preset == SamplePreset::Default {
            c.samples.local = 200;
        }
        c.samples.escalate = 0;
        c.guidance.horizon = 2.5;
        c.guidance.fallback = ccoguide::guidance::Fallback::Grid;
        if let Some(h) = case["horizon"].as_f64() {
            c.guidance.horizon = h;
        }
        let now = serde_json::to_value(run(&c).unwrap().summary).unwrap();
        for (k, v) in case["summary"].as_object().unwrap() {
            if !timing.contains(&k.as_str()) {
                assert_eq!(
                    &now[k],
                    v,
                    "{} seed {seed} {}: {k}",
                    kind.name(),
                    mode.name()
                );
            }
        }
    }
}

/// paper-mc seed 0 with its generated obstacles written out as an explicit list.
fn explicit_paper_mc(seed: u64) -> ScenarioSpec {
    let mut spec = ScenarioKind::PaperMc.spec();
    let drawn = spec.instantiate(seed).unwrap();
    spec.name = "explicit".into();
    spec.obstacles = ObstaclesSpec::List(
        drawn
            .obstacles
            .iter()
            .map(|o| {
                let Motion::Sinusoidal(m) = &o.motion else {
                    unreachable!("paper-mc draws sinusoidal trajectories")
                };
                ObstacleSpec {
                    radius: o.radius,
                    position: Some(m.crossing_r.into()),
                    velocity: Some(m.crossing_velocity_r.into()),
                    time: Some(m.crossing_time),
                    accel_amplitude: Some(m.accel_amplitude.into()),
                    omega: Some(m.omega),
                    phase: Some(m.phase.into()),
                    waypoints: None,
                }
            })
            .collect(),
    );
    spec
}

#[test]
fn explicit_obstacles_fly_as_the_generated_ones() {
    // Given paper-mc seed 4's obstacles written into a file as an explicit list, the file
    // reads back and its robust run over 6 s equals paper-mc seed 4's (same sample seed): the
    // explicit form is the generator's trajectory, not an approximation.
    let spec = ScenarioSpec::parse(&explicit_paper_mc(4).to_file()).unwrap();
    let fly = |spec: &ScenarioSpec| {
        let mut c = SimConfig::from_scenario(spec, 4, SimMode::Robust).unwrap();
        c.record_every = 0;
        c.scenario.duration = 6.0;
        let mut s = serde_json::to_value(run(&c).unwrap().summary).unwrap();
        for k in ["scenario", "guidance_p50_us", "guidance_p99_us", "wall_s"] {
            s.as_object_mut().unwrap().remove(k);
        }
        s
    };
    assert_eq!(fly(&spec), fly(&ScenarioKind::PaperMc.spec()));
}

#[test]
fn sensing_is_seeded_and_changes_what_the_guidance_sees() {
    // Given `noisy` (σ_p 0.05 m, σ_v 0.1 m/s, 40 ms delay, 5 % dropout) over 4 s: the same seed
    // flies the same run twice (the noise replays from the scenario seed), and the run differs
    // from paper-mc's, whose obstacles are the same (the same generator and seed) but seen
    // exactly.
    let fly = |kind: ScenarioKind| {
        let mut c = SimConfig::new(kind, 2, SimMode::Robust);
        c.record_every = 0;
        c.scenario.duration = 4.0;
        let s = run(&c).unwrap().summary;
        (s.min_clearance_m, s.final_distance_m, s.outcomes)
    };
    let noisy = fly(ScenarioKind::Noisy);
    assert_eq!(noisy, fly(ScenarioKind::Noisy));
    assert_ne!(noisy.1, fly(ScenarioKind::PaperMc).1);
    assert_eq!(
        ScenarioKind::Noisy.spec().instantiate(2).unwrap().obstacles,
        ScenarioKind::PaperMc
            .spec()
            .instantiate(2)
            .unwrap()
            .obstacles
    );
}

#[test]
fn every_run_draws_its_own_samples_unless_fixed() {
    // Issue 16: run i's sample seed derives from its scenario seed; a fixed one is kept.
    let seeds: Vec<u64> = (0..50).map(run_sample_seed).collect();
    let mut unique = seeds.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), 50);
    assert!(
        seeds.iter().zip(0..).all(|(s, i)| *s != i),
        "not the seed itself"
    );
    assert_eq!(
        run_samples(SamplePreset::Paper, 3, None).seed,
        run_sample_seed(3)
    );
    assert_eq!(run_samples(SamplePreset::Paper, 3, Some(7)).seed, 7);
    assert_eq!(
        SimConfig::new(ScenarioKind::PaperMc, 5, SimMode::Robust)
            .samples
            .seed,
        run_sample_seed(5)
    );
}

#[test]
fn bad_scenario_files_name_the_field() {
    // Given paper-mc's file with one change each, parsing fails with one line that names the
    // field: unknown fields, impossible ranges, negative radii, counts over the limit,
    // obstacles that start inside the vehicle, a K1 that breaks (24).
    let base = ScenarioKind::PaperMc.file();
    let edit = |from: &str, to: &str| base.replacen(from, to, 1);
    let explicit = |obstacle: &str| {
        let mut v: serde_json::Value = serde_json::from_str(base).unwrap();
        v["obstacles"] = serde_json::from_str(obstacle).unwrap();
        v.to_string()
    };
    let cases: Vec<(String, &str)> = vec![
        (
            edit("\"duration\": 20.0", "\"duration\": 20.0, \"colour\": 1"),
            "colour",
        ),
        (
            edit("\"count\": 5", "\"count\": 5, \"spin\": 2"),
            "obstacles.generator.spin",
        ),
        (
            edit(
                "\"speed\": [\n        2.0,\n        5.0",
                "\"speed\": [\n        5.0,\n        2.0",
            ),
            "obstacles.generator.speed",
        ),
        (
            edit("\"count\": 5", "\"count\": 65"),
            "obstacles.generator.count",
        ),
        (
            edit("\"radius\": 0.7", "\"radius\": -0.7"),
            "obstacles.generator.radius",
        ),
        (
            edit("\"start_radius\": 3.0", "\"start_radius\": 1.0"),
            "obstacles.generator.keep_clear.start_radius",
        ),
        (edit("\"duration\": 20.0", "\"duration\": -1"), "duration"),
        (
            edit("\"dropout\": 0.0", "\"dropout\": 1.5"),
            "sensing.dropout",
        ),
        (
            edit("\"vehicle\": \"quad-x\"", "\"vehicle\": \"tri-y\""),
            "vehicle",
        ),
        (
            edit("\"tau_max\": [\n      0.005", "\"tau_max\": [\n      0.05"),
            "bounds.k1[0]",
        ),
        (
            explicit(r#"[{"position": [0.5, 0.2, 0], "velocity": [1, 0, 0], "radius": 0.7}]"#),
            "obstacles[0]",
        ),
        (
            explicit(r#"[{"position": [9, 9, 9], "velocity": [1, 0, 0], "radius": -1}]"#),
            "obstacles[0].radius",
        ),
        (
            explicit(r#"[{"waypoints": [[0, 9, 9, 9], [0, 8, 8, 8]], "radius": 0.7}]"#),
            "obstacles[0].waypoints[1]",
        ),
        (
            explicit(
                r#"[{"position": [9, 9, 9], "velocity": [1, 0, 0], "radius": 0.7, "mass": 3}]"#,
            ),
            "obstacles[0].mass",
        ),
    ];
    for (text, field) in &cases {
        assert_ne!(text, base, "the case {field} applies");
        let e = ScenarioSpec::parse(text).expect_err(field).to_string();
        assert!(e.starts_with(field), "{field}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    // A waypoint obstacle that is fine reads back.
    let ok = explicit(r#"[{"waypoints": [[0, 9, 9, 9], [4, 0, 9, 9]], "radius": 0.7}]"#);
    let spec = ScenarioSpec::parse(&ok).unwrap();
    assert_eq!(ScenarioSpec::parse(&spec.to_file()).unwrap(), spec);
}

/// The schema's properties of the object schema `s` (through `$ref` and `oneOf`).
fn schema_properties<'a>(
    root: &'a serde_json::Value,
    s: &'a serde_json::Value,
) -> Vec<&'a serde_json::Value> {
    if let Some(r) = s.get("$ref").and_then(|r| r.as_str()) {
        let name = r.trim_start_matches("#/$defs/");
        return schema_properties(root, &root["$defs"][name]);
    }
    let mut out: Vec<&serde_json::Value> = s.get("properties").into_iter().collect();
    if let Some(alts) = s.get("oneOf").and_then(|a| a.as_array()) {
        for a in alts {
            out.extend(schema_properties(root, a));
        }
    }
    out
}

/// Every key of `v` is a property of schema `s` (recursively); the path of the first that is
/// not.
fn undocumented(
    root: &serde_json::Value,
    s: &serde_json::Value,
    v: &serde_json::Value,
    path: &str,
) -> Option<String> {
    match v {
        serde_json::Value::Object(o) => {
            let props = schema_properties(root, s);
            for (k, x) in o {
                let Some(p) = props.iter().find_map(|p| p.get(k)) else {
                    return Some(format!("{path}.{k}"));
                };
                if let Some(u) = undocumented(root, p, x, &format!("{path}.{k}")) {
                    return Some(u);
                }
            }
            None
        }
        serde_json::Value::Array(a) => {
            let items = s.get("items").or_else(|| {
                s.get("oneOf")?
                    .as_array()?
                    .iter()
                    .find_map(|alt| alt.get("items"))
            })?;
            a.iter()
                .enumerate()
                .find_map(|(i, x)| undocumented(root, items, x, &format!("{path}[{i}]")))
        }
        _ => None,
    }
}

#[test]
fn the_schema_documents_every_field_a_file_holds() {
    // Given docs/scenario.schema.json and every built-in printed with all its fields (plus
    // explicit and waypoint obstacles), every key the program writes is a property of the
    // schema, and every property of the schema's top level is one the program writes.
    let root: serde_json::Value =
        serde_json::from_str(include_str!("../../docs/scenario.schema.json")).unwrap();
    let mut files: Vec<String> = ScenarioKind::ALL
        .iter()
        .map(|k| k.file().to_owned())
        .collect();
    let mut waypoints = explicit_paper_mc(1);
    if let ObstaclesSpec::List(l) = &mut waypoints.obstacles {
        l.push(ObstacleSpec {
            radius: 0.7,
            position: None,
            velocity: None,
            time: None,
            accel_amplitude: None,
            omega: None,
            phase: None,
            waypoints: Some(vec![[0.0, 9.0, 9.0, 9.0], [3.0, 0.0, 9.0, 9.0]]),
        });
    }
    files.push(waypoints.to_file());
    for f in &files {
        let v: serde_json::Value = serde_json::from_str(f).unwrap();
        assert_eq!(undocumented(&root, &root, &v, ""), None);
        let written: Vec<&String> = v.as_object().unwrap().keys().collect();
        for k in root["properties"].as_object().unwrap().keys() {
            assert!(written.contains(&k), "the schema's {k} is not written");
        }
    }
}

#[test]
fn the_documented_scenario_files_load_and_say_what_the_readme_says() {
    // Given the scenario files of the README's findings (docs/scenarios/), each loads, prints
    // back to itself, and gusty-hex-x's tightened band excludes hover (the README's finding:
    // margins of up to 2.0 N per rotor leave hex-x the common band [2.998, 3.002] N, hover at
    // 2.45 N), with the warning the CLI logs.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/scenarios");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let spec = ScenarioSpec::load(path.to_str().unwrap()).unwrap();
        let back = ScenarioSpec::parse(&spec.to_file()).unwrap();
        assert_eq!(back, spec, "{}", path.display());
        n += 1;
    }
    assert!(n >= 1);
    let ghx = ScenarioSpec::load(dir.join("gusty-hex-x.json").to_str().unwrap()).unwrap();
    let band = ghx.tightened_band().unwrap();
    // The band the CLI prints is the one common to the six rotors (the highest floor, the
    // lowest ceiling); tolerance 1 mN, as the README quotes it to three decimals.
    let (lo, hi) = band.common();
    assert!(
        (lo - 2.998).abs() < 1e-3 && (hi - 3.002).abs() < 1e-3,
        "[{lo}, {hi}]"
    );
    // Hover lies below every rotor's own floor.
    for (h, l) in band.hover.iter().zip(&band.lower) {
        assert!(h < l, "hover {h} N, floor {l} N");
    }
    assert!(ghx.warnings().iter().any(|w| w.contains("hover")));
}

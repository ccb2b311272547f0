//! Shared seeded generators for the tests (one strategy module, as nalgebra's tests do), and
//! the one rule of the GPU tests: [`gpu_available`].

use ccoguide::guidance::cco::Obstacle;
use ccoguide::guidance::samples::{headings, velocity_ball};
use ccoguide::guidance::{GuidanceParams, Mode, Problem};
use ccoguide::math::filter::ReferenceState;
use ccoguide::model::vehicle::{Inertia, PerRotor, Rotor, VehicleParams, allocation_from_geometry};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The variable that lets the suite pass on a machine without a GPU adapter: `1`, and only `1`.
pub const ALLOW_NO_GPU: &str = "CCOGUIDE_ALLOW_NO_GPU";

/// How to get an adapter on a machine without a GPU (Mesa's software Vulkan driver, lavapipe).
pub const GPU_INSTALL: &str = "sudo apt-get install mesa-vulkan-drivers libvulkan1";

/// The adapter the GPU tests open (the sampler's choice, `compute::adapters`), looked up once:
/// its description, or why there is none.
fn adapter() -> &'static Result<String, String> {
    static ADAPTER: std::sync::OnceLock<Result<String, String>> = std::sync::OnceLock::new();
    ADAPTER.get_or_init(|| {
        let (list, chosen) = ccoguide::compute::adapters();
        match chosen {
            Some(i) => Ok(format!("{:?}", list[i])),
            None if list.is_empty() => Err("no GPU adapter found".to_owned()),
            None => Err(format!(
                "none of the adapters found is taken ({} found: {:?}; CCOGUIDE_ADAPTER = {:?})",
                list.len(),
                list.iter().map(|a| a.name.as_str()).collect::<Vec<_>>(),
                std::env::var("CCOGUIDE_ADAPTER").ok()
            )),
        }
    })
}

/// Whether `CCOGUIDE_ALLOW_NO_GPU=1` waives the GPU tests.
pub fn no_gpu_allowed() -> bool {
    std::env::var(ALLOW_NO_GPU).is_ok_and(|v| v == "1")
}

/// Whether the GPU test `what` runs. With an adapter: true. Without one the test fails, with
/// the install command — unless `CCOGUIDE_ALLOW_NO_GPU=1` waives it: then it returns false
/// (the test returns at once) and says so on the terminal, where the harness does not hide it.
/// A test that gets true opens the GPU itself and fails on any error (only a missing adapter
/// is waived).
pub fn gpu_available(what: &str) -> bool {
    match adapter() {
        Ok(_) => true,
        Err(why) if no_gpu_allowed() => {
            // The harness names each test's thread after the test.
            let test = std::thread::current().name().unwrap_or("?").to_owned();
            loud(&format!(
                "*** GPU TEST NOT RUN: {test} ({what}): {why} ({ALLOW_NO_GPU}=1) ***"
            ));
            false
        }
        Err(why) => panic!("{}", no_gpu_message(what, why)),
    }
}

/// The failure of a GPU test without an adapter.
pub fn no_gpu_message(what: &str, why: &str) -> String {
    format!(
        "{what} needs a GPU adapter: {why}. Install one (on Debian/Ubuntu without a GPU: `{GPU_INSTALL}`), or set {ALLOW_NO_GPU}=1 to pass without the GPU tests"
    )
}

/// The adapter the GPU tests open (its description), or why there is none.
pub fn gpu_adapter() -> Result<&'static str, &'static str> {
    adapter().as_deref().map_err(String::as_str)
}

/// Writes `msg` straight to stderr: the test harness captures `eprintln!` (and shows it only
/// for failing tests), not writes to the stream itself.
pub fn loud(msg: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "\n{msg}\n");
}

/// An empty scratch directory `name` under the target's test directory.
pub fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The guidance of `mode` on `vehicle` with `params` and the default controller gains, at the
/// guidance's 50 Hz time step.
pub fn guidance_with(
    mode: Mode,
    params: GuidanceParams,
    vehicle: &ccoguide::model::vehicle::Vehicle,
) -> ccoguide::guidance::Guidance {
    ccoguide::guidance::Guidance::new(
        mode,
        params,
        &ccoguide::control::ControlGains::default(),
        vehicle,
        0.05,
    )
    .expect("valid parameters")
}

/// [`guidance_with`] the default parameters (the set-up most tests solve their random problems
/// with).
pub fn default_guidance(
    mode: Mode,
    vehicle: &ccoguide::model::vehicle::Vehicle,
) -> ccoguide::guidance::Guidance {
    guidance_with(mode, GuidanceParams::default(), vehicle)
}

/// The GPU sampler for the GPU tests of `what`, or None where no adapter exists and
/// `CCOGUIDE_ALLOW_NO_GPU=1` waives them ([`gpu_available`]: without it they fail).
pub fn gpu_sampler(what: &str) -> Option<ccoguide::compute::GpuSampler> {
    if !gpu_available(what) {
        return None;
    }
    let g =
        ccoguide::compute::GpuSampler::new().expect("the GPU sampler opens on the adapter found");
    eprintln!("GPU adapter: {:?}", g.adapter());
    Some(g)
}

/// Each problem solved alone on the GPU, then all of them in one GPU batch and in one CPU batch
/// (every pair with `exhaustive`, else the early exit): (alone, GPU batch, CPU batch), each in
/// the problems' order.
pub fn alone_and_batched(
    guidance: &mut [ccoguide::guidance::Guidance],
    problems: &[RandomProblem],
    gpu: &mut ccoguide::compute::GpuSampler,
    exhaustive: bool,
) -> (
    Vec<ccoguide::guidance::Solution>,
    Vec<ccoguide::guidance::Solution>,
    Vec<ccoguide::guidance::Solution>,
) {
    use ccoguide::guidance::{EvalJob, solve_batch, solve_gpu_batch};
    let alone = guidance
        .iter_mut()
        .zip(problems)
        .map(|(g, p)| g.solve_gpu(&problem(p), gpu, exhaustive).unwrap())
        .collect();
    let mut jobs: Vec<EvalJob> = guidance
        .iter_mut()
        .zip(problems)
        .map(|(g, p)| EvalJob {
            guidance: g,
            problem: problem(p),
            exhaustive,
        })
        .collect();
    let batch = solve_gpu_batch(&mut jobs, gpu).unwrap();
    let cpu = solve_batch(&mut jobs);
    (alone, batch, cpu)
}

/// The tolerance of the CPU/GPU comparisons on a CCO interval margin \[m\]: f32 rounds a
/// distance of tens of metres to about 2e-6 m per operation, so 1 mm leaves the kernels' short
/// chains of operations some 500 roundings of room.
pub const TOL_CCO: f64 = 1e-3;
/// The tolerance on a rotor slack \[N\]: thrusts of a few newtons through the thrust test's
/// chain of products, with the same f32 error per operation.
pub const TOL_THRUST: f64 = 1e-3;

/// The tolerance on the margin m_{k−1} at a boundary of t_col's sub-steps \[m\]
/// (`CcoTables::substep_margin`): the same f32 margin as [`TOL_CCO`] judges, before the
/// division by L_k Δ that the interval test does not take; tighter, because the boundaries lie
/// L_k Δ/256 (about 1–5 mm) apart, and a margin's f32 error stays below 1e-5 m at these scales.
pub const TOL_SUBSTEP: f64 = 1e-4;

/// The collision key k·S + j of a t_col \[s\] on `g`'s grid (`CcoTables::collision_key`; the
/// inverse of `cco::t_col_seconds`, which is exact to far better than half a sub-step).
pub fn collision_key_of(g: &ccoguide::guidance::Guidance, t: Option<f64>) -> Option<u32> {
    let s = g.cco_tables().substeps();
    t.map(|t| (t * f64::from(s) / g.grid().step).round() as u32 + s)
}

/// Whether velocity `v`'s collision key lies near a boundary on `g`'s prepared tick: an
/// interval margin within [`TOL_CCO`], or its sub-step's margin within [`TOL_SUBSTEP`].
pub fn near_cco_boundary(g: &ccoguide::guidance::Guidance, v: &Vector3<f64>) -> bool {
    let t = g.cco_tables();
    t.interval_margins(v)
        .iter()
        .skip(1)
        .any(|x| x.abs() <= TOL_CCO)
        || t.substep_margin(v).is_some_and(|x| x <= TOL_SUBSTEP)
}

/// An obstacle touching a vehicle at `at` (every sample inside the CCO from δ = 0).
pub fn touching_obstacles(at: &Vector3<f64>) -> Vec<Obstacle> {
    vec![Obstacle {
        position_r: at + Vector3::new(0.3, 0.0, 0.0),
        velocity_r: Vector3::zeros(),
        radius: 0.7,
        accel_bound: 0.0,
    }]
}

/// 14 obstacles all around `at`, 8 m away and closing in at 2 m/s (a golden-angle spiral
/// turned by `spin` rad): an empty free set, with first intervals and sub-steps spread out.
pub fn surrounding_obstacles(at: &Vector3<f64>, spin: f64) -> Vec<Obstacle> {
    (0..14)
        .map(|i| {
            let a = spin + i as f64 * 2.4;
            let d = Vector3::new(a.cos(), a.sin(), ((i % 3) as f64 - 1.0) * 0.7).normalize();
            Obstacle {
                position_r: at + d * 8.0,
                velocity_r: -d * 2.0,
                radius: 3.0,
                accel_bound: 1.0,
            }
        })
        .collect()
}

/// A random robust problem with every sample inside the CCO: an obstacle touching the vehicle
/// (every sample flags interval 1 with sub-step 0: t_col ties everywhere, broken by cost).
pub fn touching(rng: &mut ChaCha8Rng, nv: usize, nh: usize) -> RandomProblem {
    let mut p = random_problem_with(rng, Mode::Robust, nv, nh, 0);
    p.obstacles = touching_obstacles(&p.reference.position[0]);
    p
}

/// Obstacles all around, closing in ([`surrounding_obstacles`], turned at random): the
/// fallback of (77) decides.
pub fn surrounded(rng: &mut ChaCha8Rng, nv: usize, nh: usize) -> RandomProblem {
    let mut p = random_problem_with(rng, Mode::Robust, nv, nh, 0);
    let spin = uniform(rng, 0.0, 6.0);
    p.obstacles = surrounding_obstacles(&p.reference.position[0], spin);
    p
}

/// Case `case` of a fallback-heavy sweep: [`closing_in`] with the `default` preset's samples,
/// and with the `dense` preset's every `dense_every`-th case; each to be solved with both
/// fallback rules (`FALLBACKS`).
pub fn closing_in_case(rng: &mut ChaCha8Rng, case: usize, dense_every: usize) -> RandomProblem {
    use ccoguide::guidance::samples::SamplePreset;
    let preset = if case % dense_every == dense_every - 1 {
        SamplePreset::Dense
    } else {
        SamplePreset::Default
    };
    closing_in(rng, preset)
}

/// Both fallback rules, the continuous t_col first.
pub const FALLBACKS: [ccoguide::guidance::Fallback; 2] = [
    ccoguide::guidance::Fallback::Continuous,
    ccoguide::guidance::Fallback::Grid,
];

/// A robust tick in flight with nothing certifiable, as the fallback of (77) meets it: a
/// reference cruising at up to 4 m/s (small acceleration and jerk), 14 obstacles all around
/// and closing in, and the samples of `preset` as a session draws them (uniform, local around
/// the held target — here the reference velocity — and the bridge toward v_pref), so that the
/// thrust-feasible candidates crowd around the current velocity. No escalation (a test sets
/// `escalation` from the preset's `tick_escalation` where it wants one).
pub fn closing_in(
    rng: &mut ChaCha8Rng,
    preset: ccoguide::guidance::samples::SamplePreset,
) -> RandomProblem {
    let mut p = surrounded(rng, 0, 0);
    p.reference = ReferenceState::initial(
        2,
        p.reference.position[0],
        vector(rng, 4.0 / 3f64.sqrt()),
        uniform(rng, -3.0, 3.0),
        0.0,
    );
    p.reference.position[2] = vector(rng, 0.3);
    p.reference.position[3] = vector(rng, 0.5);
    for o in &mut p.obstacles {
        o.position_r = p.reference.position[0] + (o.position_r - p.reference.position[0]) * 1.2;
    }
    let params = GuidanceParams::default();
    let limit = params.speed_limit(Mode::Robust);
    let hold = ccoguide::guidance::Target {
        velocity_r: p.reference.position[1],
        heading: p.reference.heading[0],
    };
    let v_pref = ccoguide::guidance::preferred::preferred_velocity(
        &p.reference.position[0],
        &p.goal,
        limit,
        params.k_pref,
    );
    let mut spec = preset.spec();
    spec.seed = rng.random();
    let (v, h) = spec.tick_samples(0, limit, &hold, &v_pref, p.desired_heading);
    p.velocities = v;
    p.headings = h;
    p
}

/// Whether the CPU's slack of one pair lies within the thrust tolerance of its boundary at its
/// decisive step (the first one below zero, else the smallest), or before it.
pub fn near_thrust_boundary(m: &[f64]) -> bool {
    let decisive = m
        .iter()
        .copied()
        .find(|x| *x < 0.0)
        .unwrap_or_else(|| m.iter().copied().fold(f64::INFINITY, f64::min));
    m.iter()
        .take_while(|x| **x >= 0.0)
        .chain(std::iter::once(&decisive))
        .any(|x| x.abs() <= TOL_THRUST)
}

/// The tests' RNG, always seeded.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Uniform in [lo, hi).
pub fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

/// A vector with components uniform in [−a, a).
pub fn vector(rng: &mut ChaCha8Rng, a: f64) -> Vector3<f64> {
    Vector3::new(
        uniform(rng, -a, a),
        uniform(rng, -a, a),
        uniform(rng, -a, a),
    )
}

/// A unit vector, uniform on the sphere.
pub fn unit_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = vector(rng, 1.0);
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v / n;
        }
    }
}

/// A random problem: a reference cruising somewhere, 0–8 obstacles around the path, a goal.
#[derive(Clone)]
pub struct RandomProblem {
    pub reference: ReferenceState,
    pub goal: Vector3<f64>,
    pub desired_heading: f64,
    pub obstacles: Vec<Obstacle>,
    pub velocities: Vec<Vector3<f64>>,
    pub headings: Vec<f64>,
    /// What the tick adds when its samples certify nothing (None: no escalation).
    pub escalation: Option<ccoguide::guidance::samples::Escalation>,
}

pub fn random_problem(rng: &mut ChaCha8Rng, mode: Mode) -> RandomProblem {
    let n_obs = uniform(rng, 0.0, 9.0) as usize;
    let nv = uniform(rng, 20.0, 200.0) as usize;
    let nh = uniform(rng, 4.0, 40.0) as usize;
    random_problem_with(rng, mode, nv, nh, n_obs)
}

/// A random problem with `nv` velocity samples, `nh` headings and `n_obs` obstacles.
pub fn random_problem_with(
    rng: &mut ChaCha8Rng,
    mode: Mode,
    nv: usize,
    nh: usize,
    n_obs: usize,
) -> RandomProblem {
    let params = GuidanceParams::default();
    let pos = vector(rng, 10.0);
    let cruise = vector(rng, 2.0);
    let mut reference = ReferenceState::initial(2, pos, cruise, uniform(rng, -3.0, 3.0), 0.0);
    // Small accelerations and jerks, as in flight.
    reference.position[2] = vector(rng, 0.5);
    reference.position[3] = vector(rng, 1.0);
    let goal = pos + vector(rng, 20.0);
    let obstacles = (0..n_obs)
        .map(|_| Obstacle {
            position_r: pos + vector(rng, 12.0),
            velocity_r: vector(rng, 3.0),
            radius: uniform(rng, 0.3, 1.0),
            accel_bound: uniform(rng, 0.0, 2.0),
        })
        .collect();
    RandomProblem {
        reference,
        goal,
        desired_heading: uniform(rng, -3.1, 3.1),
        obstacles,
        velocities: velocity_ball(nv, params.speed_limit(mode), uniform(rng, 0.0, 1e6) as u64),
        headings: headings(nh),
        escalation: None,
    }
}

pub fn problem(p: &RandomProblem) -> Problem<'_> {
    Problem {
        reference: &p.reference,
        goal_r: p.goal,
        desired_heading: p.desired_heading,
        obstacles: &p.obstacles,
        velocity_samples: &p.velocities,
        heading_samples: &p.headings,
        previous_target: None,
        escalation: p.escalation,
    }
}

/// Classical RK4 of ẏ = A y + b u with `steps` equal steps over `t` (y0 for no steps).
pub fn rk4_linear(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    y0: &DVector<f64>,
    u: f64,
    t: f64,
    steps: usize,
) -> DVector<f64> {
    let mut y = y0.clone();
    if steps == 0 {
        return y;
    }
    let h = t / steps as f64;
    let f = |y: &DVector<f64>| a * y + b * u;
    for _ in 0..steps {
        let k1 = f(&y);
        let k2 = f(&(&y + &k1 * (h / 2.0)));
        let k3 = f(&(&y + &k2 * (h / 2.0)));
        let k4 = f(&(&y + &k3 * h));
        y += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    y
}

/// A flat multirotor with `n` rotors evenly spaced on a 0.3 m circle (the first at 180°/n from
/// x_b), alternating yaw signs, a full inertia matrix, F = [0.5, 6] N per rotor.
pub fn multirotor(n: usize) -> VehicleParams {
    let rotors: Vec<Rotor> = (0..n)
        .map(|i| {
            let a = (180.0 / n as f64 + 360.0 / n as f64 * i as f64).to_radians();
            Rotor {
                position_b: [0.3 * a.cos(), 0.3 * a.sin()],
                yaw_sign: if i % 2 == 0 { 1.0 } else { -1.0 },
            }
        })
        .collect();
    let g = allocation_from_geometry(&rotors, 0.02);
    VehicleParams {
        mass: 2.0,
        inertia: Inertia::Matrix([[0.03, 0.001, 0.0], [0.001, 0.03, 0.0], [0.0, 0.0, 0.05]]),
        allocation: (0..4).map(|i| g.row(i).iter().copied().collect()).collect(),
        rotor_min: PerRotor::All(0.5),
        rotor_max: PerRotor::Each(vec![6.0; n]),
        radius: 0.6,
    }
}

/// `ccoguide serve ARGS` started as a child process (stderr piped when `capture_log`, else
/// dropped), and the address it printed once bound (`{"listening": ADDR}`).
pub fn spawn_serve(args: &[&str], capture_log: bool) -> (std::process::Child, String) {
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_ccoguide"))
        .arg("serve")
        .args(args)
        .env_remove("CCOGUIDE_TOKEN_FILE")
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(if capture_log {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stdout.as_mut().unwrap()),
        &mut line,
    )
    .unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line:?}"));
    let addr = v["listening"].as_str().unwrap().to_owned();
    (child, addr)
}

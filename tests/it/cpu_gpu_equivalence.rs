//! The GPU path (f32 WGSL kernels on lavapipe or a real GPU) decides as the CPU path (f64)
//! does, except where a decision lies within the f32 tolerance of its boundary.
//!
//! Tolerances (the CPU's f64 margin within which the f32 kernels may decide the other way):
//! - CCO: 1e-3 m on the interval test `(m_{k−1} + m_k)/2 − L_k Δ/2`: positions here are below
//!   100 m, f32 rounds at 6e-8 relative, and the test takes about 20 roundings (1.2e-4 m);
//!   1e-4 m on the margin m_{k−1} at a boundary of t_col's sub-steps (`common::TOL_SUBSTEP`);
//! - thrust: 1e-3 N on a rotor's slack to its tightened bound: rotor forces are sums of terms of
//!   up to ~30 N (the yaw row scales torque by 1/(4c) ≈ 10), whose f32 roundings and the
//!   divisions of the attitude derivatives stay below 1e-4 N.
//!
//! Without an adapter the tests fail with the install command, unless `CCOGUIDE_ALLOW_NO_GPU=1`
//! waives them (`common::gpu_available`).

use crate::common;

use ccoguide::compute::GpuSampler;
use ccoguide::control::ControlGains;
use ccoguide::guidance::samples::{heading_order, headings, velocity_ball};
use ccoguide::guidance::thrust::pair_margins;
use ccoguide::guidance::{Guidance, GuidanceParams, Mode, Problem, Solution};
use ccoguide::model::vehicle::{PerRotor, Vehicle};
use common::{RandomProblem, problem, random_problem_with};
use nalgebra::Vector3;

use common::{TOL_CCO, TOL_SUBSTEP, near_thrust_boundary};

/// Disagreements between the two evaluations of one problem.
#[derive(Default, Debug)]
struct Tally {
    cco: usize,
    substep: usize,
    heading: usize,
    pair_count: usize,
    selection: usize,
}

/// Compares the CPU's and the GPU's per-sample results and selections; panics on a
/// disagreement that is not near a boundary.
fn compare(
    g: &mut Guidance,
    headings: &[f64],
    desired: f64,
    cpu: &Solution,
    gpu: &Solution,
    what: &str,
) -> Tally {
    let (ec, eg) = (
        cpu.evaluation.as_ref().unwrap(),
        gpu.evaluation.as_ref().unwrap(),
    );
    let subs = g.cco_tables().substeps();
    let order_h = heading_order(headings, desired);
    let rank = |h: Option<usize>| {
        h.map_or(usize::MAX, |h| {
            order_h.iter().position(|&j| j == h).unwrap()
        })
    };
    let mut tally = Tally::default();
    let mut near_decisive = false;
    for (s, v) in ec.velocity_samples.iter().enumerate() {
        let key = |t: Option<f64>| common::collision_key_of(g, t).unwrap_or(u32::MAX);
        let (kc, kg) = (key(ec.t_col[s]), key(eg.t_col[s]));
        if kc != kg {
            let interval = |k: u32| {
                if k == u32::MAX {
                    usize::MAX
                } else {
                    (k / subs) as usize
                }
            };
            let (ic, ig) = (interval(kc), interval(kg));
            if ic == ig {
                // The same interval, another sub-step.
                let m = g.cco_tables().substep_margin(v);
                assert!(
                    m.is_some_and(|m| m <= TOL_SUBSTEP),
                    "{what}: sample {s}: collision key {kc} (CPU) vs {kg} (GPU), sub-step margin {m:?} m"
                );
                tally.substep += 1;
            } else {
                let q = g.cco_tables().interval_margins(v);
                let k = ic.min(ig);
                assert!(
                    q[k].abs() <= TOL_CCO,
                    "{what}: sample {s}: CCO interval {ic} (CPU) vs {ig} (GPU), CPU margin {} m",
                    q[k]
                );
                tally.cco += 1;
            }
            near_decisive = true;
        }
        let (rc, rg) = (
            rank(ec.first_feasible_heading[s]),
            rank(eg.first_feasible_heading[s]),
        );
        if rc != rg {
            let j = order_h[rc.min(rg)];
            let m = pair_margins(g.thrust_tables(), g.prediction(), v, g.heading_table(j));
            assert!(
                near_thrust_boundary(&m),
                "{what}: sample {s}: first feasible heading rank {rc} (CPU) vs {rg} (GPU), CPU slacks {m:?} N"
            );
            tally.heading += 1;
            near_decisive = true;
        }
    }
    // The feasible pair counts: a difference needs a pair near its boundary (searched only then).
    if cpu.counts.feasible_pairs != gpu.counts.feasible_pairs {
        let near = g.mode().checks_thrust()
            && ec.velocity_samples.iter().any(|v| {
                (0..headings.len()).any(|j| {
                    near_thrust_boundary(&pair_margins(
                        g.thrust_tables(),
                        g.prediction(),
                        v,
                        g.heading_table(j),
                    ))
                })
            });
        assert!(
            near,
            "{what}: feasible pairs {:?} (CPU) vs {:?} (GPU) without a pair near its boundary",
            cpu.counts.feasible_pairs, gpu.counts.feasible_pairs
        );
        tally.pair_count += 1;
    }
    if cpu.chosen != gpu.chosen || cpu.outcome != gpu.outcome {
        assert!(
            near_decisive,
            "{what}: selections differ ({:?} {:?} vs {:?} {:?}) without a near-boundary sample",
            cpu.outcome, cpu.chosen, gpu.outcome, gpu.chosen
        );
        tally.selection += 1;
    }
    tally
}

#[test]
fn gpu_and_cpu_decide_the_same_on_random_problems() {
    // Given 300 seeded random problems per mode — obstacles 0–16, velocity samples from 64 to
    // 65 536 (mostly small, a few at the largest sizes), headings 8–128 — the GPU and CPU paths
    // agree on every per-sample flag and on the selection, except near a boundary.
    let Some(mut gpu) = common::gpu_sampler("the CPU/GPU equivalence") else {
        return;
    };
    let vehicle = Vehicle::quad_x();
    let mut totals = Tally::default();
    let mut problems = 0;
    let mut with_feasible_pairs = 0;
    for mode in Mode::ALL {
        let mut g = common::default_guidance(mode, &vehicle);
        let mut rng = common::rng(4000 + mode as u64);
        for case in 0..300 {
            // The large cases come last, so that the buffers also grow between ticks.
            let (nv, nh) = match case {
                299 => (65_536, 16),
                298 => (16_384, 64),
                297 => (4_096, 128),
                290..=296 => (4_096, 32),
                _ => (
                    common::uniform(&mut rng, 64.0, 1_000.0) as usize,
                    common::uniform(&mut rng, 8.0, 65.0) as usize,
                ),
            };
            let n_obs = common::uniform(&mut rng, 0.0, 17.0) as usize;
            let p = random_problem_with(&mut rng, mode, nv, nh, n_obs);
            let cpu = g.solve(&problem(&p), true);
            let gpu_sol = g.solve_gpu(&problem(&p), &mut gpu, true).unwrap();
            let t = compare(
                &mut g,
                &p.headings,
                p.desired_heading,
                &cpu,
                &gpu_sol,
                &format!("{mode:?} case {case}"),
            );
            totals.cco += t.cco;
            totals.substep += t.substep;
            totals.heading += t.heading;
            totals.pair_count += t.pair_count;
            totals.selection += t.selection;
            problems += 1;
            if mode.checks_thrust() && gpu_sol.counts.feasible_pairs.is_some_and(|n| n > 0) {
                with_feasible_pairs += 1;
            }
        }
    }
    eprintln!(
        "{problems} problems: near-boundary disagreements: {} CCO flags, {} t_col sub-steps, {} first headings, {} pair counts, {} selections; {with_feasible_pairs} robust problems with feasible pairs",
        totals.cco, totals.substep, totals.heading, totals.pair_count, totals.selection
    );
    // The thrust kernels' survivor pass is exercised: some robust problems have pairs feasible
    // over the whole horizon.
    assert!(with_feasible_pairs >= 10, "{with_feasible_pairs}");
}

#[test]
fn gpu_and_cpu_decide_the_same_where_every_sample_is_inside_the_cco() {
    // Given 60 fallback-heavy problems (a vehicle in flight, 14 obstacles all around and closing
    // in: nearly every sample inside the CCO, so the fallback of (77) decides; the `default` and
    // `dense` presets' samples as a session draws them; τ = 2.5 s and 5 s), each solved
    // exhaustively with the continuous t_col and with the grid value, the CPU and the GPU
    // agree on every sample's collision key and on the selection, except near a boundary
    // (counted: at most 1 % of the samples); the continuous t_col leaves far fewer samples
    // tied at the chosen t_col than the grid value does.
    let Some(mut gpu) = common::gpu_sampler("the CPU/GPU equivalence") else {
        return;
    };
    let vehicle = Vehicle::quad_x();
    let mut rng = common::rng(2525);
    let mut ties = [0usize; 2];
    let mut fallbacks = [0usize; 2];
    let (mut samples, mut inside, mut totals) = (0usize, 0usize, Tally::default());
    for case in 0..60 {
        // The `default` preset, and every fifth case the `dense` one.
        let p = common::closing_in_case(&mut rng, case, 5);
        for (r, fallback) in common::FALLBACKS.into_iter().enumerate() {
            // The product's horizon and the paper's, alternately.
            let horizon = if case % 2 == 0 { 2.5 } else { 5.0 };
            let params = GuidanceParams {
                fallback,
                horizon,
                ..GuidanceParams::default()
            };
            let mut g = common::guidance_with(Mode::Robust, params, &vehicle);
            let cpu = g.solve(&problem(&p), true);
            let gpu_sol = g.solve_gpu(&problem(&p), &mut gpu, true).unwrap();
            let what = format!("case {case} {} τ = {horizon} s", fallback.name());
            let e = cpu.evaluation.as_ref().unwrap();
            let t = compare(
                &mut g,
                &p.headings,
                p.desired_heading,
                &cpu,
                &gpu_sol,
                &what,
            );
            samples += e.t_col.len();
            inside += e.in_cco.iter().filter(|&&c| c).count();
            totals.cco += t.cco;
            totals.substep += t.substep;
            totals.selection += t.selection;
            if let Some(best) = cpu.time_to_collision {
                fallbacks[r] += 1;
                // Samples with a feasible heading at the chosen t_col (the chosen one included).
                ties[r] += e
                    .t_col
                    .iter()
                    .zip(&e.first_feasible_heading)
                    .filter(|(t, h)| **t == Some(best) && h.is_some())
                    .count();
            }
        }
    }
    eprintln!(
        "{inside} of {samples} samples inside: near-boundary disagreements {} CCO intervals, {} sub-steps, {} selections; fallback ticks (continuous, grid) {fallbacks:?}, samples tied at the chosen t_col {ties:?}",
        totals.cco, totals.substep, totals.selection
    );
    assert!(inside * 10 >= samples * 9, "{inside} of {samples} inside");
    assert!(fallbacks.iter().all(|&n| n >= 30), "{fallbacks:?}");
    assert!(
        (totals.cco + totals.substep) * 100 <= samples,
        "near-boundary disagreements on more than 1 % of {samples} samples: {totals:?}"
    );
    // Ties per fallback tick: the grid value ties whole sets, the continuous one few.
    let per = |r: usize| ties[r] as f64 / fallbacks[r] as f64;
    assert!(
        per(0) * 5.0 < per(1),
        "ties per tick {} vs {}",
        per(0),
        per(1)
    );
}

#[test]
fn gpu_and_cpu_agree_on_degenerate_problems() {
    // Obstacles touching the vehicle (everything in the CCO from δ = 0), an empty free set
    // (surrounded), and impossible thrust limits (no feasible pair): same outcomes.
    let Some(mut gpu) = common::gpu_sampler("the CPU/GPU equivalence") else {
        return;
    };
    let params = GuidanceParams::default();
    let mut rng = common::rng(99);
    let touching = |p: &mut RandomProblem| {
        p.obstacles = common::touching_obstacles(&p.reference.position[0]);
    };
    let surrounded = |p: &mut RandomProblem| {
        p.obstacles = common::surrounding_obstacles(&p.reference.position[0], 0.0);
    };
    let mut narrow = Vehicle::quad_x_params();
    narrow.rotor_min = PerRotor::All(2.4);
    narrow.rotor_max = PerRotor::All(2.6);
    let vehicles = [Vehicle::quad_x(), Vehicle::new(&narrow).unwrap()];
    for (vi, vehicle) in vehicles.iter().enumerate() {
        for mode in Mode::ALL {
            let mut g = Guidance::new(
                mode,
                params.clone(),
                &ControlGains::default(),
                vehicle,
                0.05,
            )
            .unwrap();
            for (name, edit) in [
                ("touching", &touching as &dyn Fn(&mut RandomProblem)),
                ("surrounded", &surrounded),
            ] {
                let mut p = random_problem_with(&mut rng, mode, 500, 24, 0);
                edit(&mut p);
                let cpu = g.solve(&problem(&p), true);
                let gpu_sol = g.solve_gpu(&problem(&p), &mut gpu, true).unwrap();
                compare(
                    &mut g,
                    &p.headings,
                    p.desired_heading,
                    &cpu,
                    &gpu_sol,
                    &format!("{name} vehicle {vi} {mode:?}"),
                );
                assert_eq!(cpu.outcome, gpu_sol.outcome, "{name} vehicle {vi} {mode:?}");
                if name == "touching" {
                    assert!(gpu_sol.evaluation.unwrap().in_cco.iter().all(|&c| c));
                }
                if vi == 1 && mode.checks_thrust() {
                    assert_eq!(gpu_sol.counts.feasible_pairs, Some(0));
                }
            }
        }
    }
    // Sample sets at the edges: a single velocity, a single heading.
    let vehicle = Vehicle::quad_x();
    let mut g = common::guidance_with(Mode::Robust, params.clone(), &vehicle);
    let reference = ccoguide::math::filter::ReferenceState::initial(
        2,
        Vector3::zeros(),
        Vector3::zeros(),
        0.0,
        0.0,
    );
    let vs = velocity_ball(1, 4.9, 1);
    let hs = headings(1);
    let p = Problem {
        reference: &reference,
        goal_r: Vector3::new(5.0, 0.0, 0.0),
        desired_heading: 0.0,
        obstacles: &[],
        velocity_samples: &vs,
        heading_samples: &hs,
        previous_target: None,
        escalation: None,
    };
    let cpu = g.solve(&p, true);
    let gpu_sol = g.solve_gpu(&p, &mut gpu, true).unwrap();
    assert_eq!(cpu.chosen, gpu_sol.chosen);
    assert_eq!(cpu.counts, gpu_sol.counts);
}

/// Flies `c` on the CPU with every tick recorded, and the guidance that solves its ticks again.
fn recorded_flight(
    mut c: ccoguide::sim::closed_loop::SimConfig,
) -> (Vec<ccoguide::guidance::OwnedProblem>, Guidance) {
    c.record_every = 0;
    c.record_ticks = true;
    let out = ccoguide::sim::closed_loop::run(&c).unwrap();
    let mode = c.mode.guidance().expect("a guided mode");
    let g = Guidance::new(
        mode,
        c.guidance.clone(),
        &c.control.gains,
        &c.vehicle,
        c.samples.time_step,
    )
    .unwrap();
    (out.ticks, g)
}

/// A recorded tick solved again, exhaustively, on the CPU and on the GPU.
fn solve_both(
    g: &mut Guidance,
    gpu: &mut GpuSampler,
    rec: &ccoguide::guidance::OwnedProblem,
) -> (Solution, Solution) {
    let p = rec.problem();
    let cpu = g.solve(&p, true);
    let gpu_sol = g.solve_gpu(&p, gpu, true).unwrap();
    (cpu, gpu_sol)
}

/// Flies `c` on the CPU with every tick recorded, then solves each tick again, exhaustively, on
/// the CPU and on the GPU and [`compare`]s them (which panics on a disagreement that is not
/// near a boundary): the ticks, and those whose selections differed near a boundary.
pub(crate) fn shadow_run(
    c: ccoguide::sim::closed_loop::SimConfig,
    gpu: &mut GpuSampler,
    what: &str,
) -> (usize, usize) {
    let (ticks, mut g) = recorded_flight(c);
    let mut near = 0;
    for (i, rec) in ticks.iter().enumerate() {
        let (cpu, gpu_sol) = solve_both(&mut g, gpu, rec);
        let t = compare(
            &mut g,
            &rec.heading_samples,
            rec.desired_heading,
            &cpu,
            &gpu_sol,
            &format!("{what} tick {i}"),
        );
        near += usize::from(t.selection > 0);
    }
    (ticks.len(), near)
}

#[test]
fn slow_shadow_every_tick_of_paper_mc_runs_on_the_gpu() {
    // Given CPU-backend paper-mc runs (seeds 0–2, robust and original-cco), every guidance tick
    // solved again on the GPU picks the same pair, except at ticks where a decisive sample lies
    // within the tolerances above (counted and printed).
    let Some(mut gpu) = common::gpu_sampler("the CPU/GPU equivalence") else {
        return;
    };
    use ccoguide::sim::closed_loop::SimConfig;
    use ccoguide::sim::scenario::ScenarioKind;
    let mut near_ticks = 0;
    let mut ticks = 0;
    for mode in [Mode::Robust, Mode::OriginalCco] {
        for seed in 0..3 {
            let c = SimConfig::new(ScenarioKind::PaperMc, seed, mode.into());
            let (n, near) = shadow_run(c, &mut gpu, &format!("{mode:?} seed {seed}"));
            ticks += n;
            near_ticks += near;
        }
    }
    eprintln!("shadow: {ticks} ticks, {near_ticks} with a near-boundary selection difference");
    assert!(ticks >= 6000);
}

#[test]
fn a_batch_decides_as_its_problems_one_by_one() {
    // Given 24 problems of the three modes on quad-x and a hexarotor (the batch pads the quad's
    // rotor rows to six), 64–4 096 samples, 8–64 headings, 0–16 obstacles: one batched
    // dispatch returns for each problem exactly what the problem alone returns on the GPU (the
    // same f32 kernels on the same rows: exact equality), the CPU batch returns exactly each
    // CPU solve, and the two paths agree except near a boundary.
    let Some(mut gpu) = common::gpu_sampler("the CPU/GPU equivalence") else {
        return;
    };
    let vehicles = [
        Vehicle::quad_x(),
        Vehicle::new(&common::multirotor(6)).unwrap(),
    ];
    let mut rng = common::rng(77);
    let mut guidance = Vec::new();
    let mut problems = Vec::new();
    for i in 0..24 {
        let mode = Mode::ALL[i % 3];
        let vehicle = &vehicles[(i / 3) % 2];
        guidance.push(common::default_guidance(mode, vehicle));
        let nv = common::uniform(&mut rng, 64.0, 4_097.0) as usize;
        let nh = common::uniform(&mut rng, 8.0, 65.0) as usize;
        let n_obs = common::uniform(&mut rng, 0.0, 17.0) as usize;
        problems.push(random_problem_with(&mut rng, mode, nv, nh, n_obs));
    }
    let (alone, batch, cpu_batch) =
        common::alone_and_batched(&mut guidance, &problems, &mut gpu, true);
    let mut totals = Tally::default();
    for (i, (g, p)) in guidance.iter_mut().zip(&problems).enumerate() {
        let (b, a) = (&batch[i], &alone[i]);
        assert_eq!(b.chosen, a.chosen, "problem {i}");
        assert_eq!(b.outcome, a.outcome, "problem {i}");
        assert_eq!(b.counts, a.counts, "problem {i}");
        let (eb, ea) = (
            b.evaluation.as_ref().unwrap(),
            a.evaluation.as_ref().unwrap(),
        );
        assert_eq!(eb.t_col, ea.t_col, "problem {i}");
        assert_eq!(
            eb.first_feasible_heading, ea.first_feasible_heading,
            "problem {i}"
        );
        let cpu = g.solve(&problem(p), true);
        assert_eq!(cpu_batch[i].chosen, cpu.chosen, "problem {i}");
        assert_eq!(cpu_batch[i].counts, cpu.counts, "problem {i}");
        let t = compare(
            g,
            &p.headings,
            p.desired_heading,
            &cpu,
            b,
            &format!("batch problem {i}"),
        );
        totals.cco += t.cco;
        totals.heading += t.heading;
        totals.selection += t.selection;
    }
    eprintln!(
        "batch of 24: near-boundary disagreements with the CPU: {} CCO flags, {} first headings, {} selections",
        totals.cco, totals.heading, totals.selection
    );
}

#[test]
fn a_vehicle_past_the_kernels_rotor_limit_is_answered_on_the_cpu() {
    // Given a ten-rotor vehicle (the kernels take at most eight), the GPU path refuses the
    // problem with a reason, and the `gpu` evaluator answers it on the CPU, as the CPU would.
    let Some(mut gpu) = common::gpu_sampler("the CPU/GPU equivalence") else {
        return;
    };
    use ccoguide::compute::GpuError;
    use ccoguide::guidance::backend::{Backend, BackendKind, Evaluator};
    let vehicle = Vehicle::new(&common::multirotor(10)).unwrap();
    let mut g = common::default_guidance(Mode::Robust, &vehicle);
    let mut rng = common::rng(1010);
    let p = random_problem_with(&mut rng, Mode::Robust, 300, 16, 3);
    match g.solve_gpu(&problem(&p), &mut gpu, true) {
        Err(GpuError::Unsupported(why)) => assert!(why.contains("10 rotors"), "{why}"),
        other => panic!("expected Unsupported, got {other:?}"),
    }
    let mut eval = Evaluator::new(BackendKind::Gpu).unwrap();
    let (s, used) = eval.solve(&mut g, &problem(&p), true);
    assert_eq!(used.backend, Backend::Cpu);
    let cpu = g.solve(&problem(&p), true);
    assert_eq!(s.chosen, cpu.chosen);
    assert_eq!(s.counts, cpu.counts);
    // The evaluator stays usable for a quad on the GPU.
    let quad = Vehicle::quad_x();
    let mut gq = common::default_guidance(Mode::Robust, &quad);
    let (_, used) = eval.solve(&mut gq, &problem(&p), true);
    assert_eq!(used.backend, Backend::Gpu);
}

#[test]
fn a_table_past_the_adapters_buffer_limit_is_refused_not_a_panic() {
    // Given a batch whose heading rows together are larger than the adapter's biggest binding
    // (problems that share one 16 MiB table, so that the test's own allocation stays bounded
    // whatever the adapter's limit), both GPU paths return `Unsupported` naming the table
    // (before this check, wgpu's validation panicked in create_bind_group) before anything is
    // uploaded, and the sampler keeps working for the next problem.
    let Some(mut gpu) = common::gpu_sampler("the CPU/GPU equivalence") else {
        return;
    };
    use ccoguide::compute::layout::{ObstacleRow, PredRow, RotorRow};
    use ccoguide::compute::{GpuError, GpuInput, ThrustTest};
    let limit = gpu.max_buffer_bytes();
    let n_steps = 2_049usize;
    let n_heading = 512usize;
    let per_problem = (16 * n_heading * n_steps) as u64;
    let problems = (limit / per_problem + 1) as usize;
    assert!(
        problems <= 4_096,
        "adapter limit {limit} bytes: {problems} problems"
    );
    let heading = vec![[1.0f32, 0.0, 0.0, 0.0]; n_heading * n_steps];
    let grid = vec![[1.0f32, 0.0, 0.0, 0.0]; n_steps];
    let pred = vec![PredRow::default(); n_steps];
    let rotors = vec![RotorRow::default(); 4];
    let velocity = vec![[0.0f32, 0.0, 0.0, 0.0]; 16];
    let input = GpuInput {
        n_heading: n_heading as u32,
        step: 0.05,
        gravity: 9.81,
        mass: 1.0,
        inertia: [
            [0.015, 0.0, 0.0, 0.0],
            [0.0, 0.015, 0.0, 0.0],
            [0.0, 0.0, 0.03, 0.0],
        ],
        velocity: &velocity,
        grid: &grid,
        obstacles: &[] as &[ObstacleRow],
        obstacle_start: &[],
        pred: &pred,
        heading: &heading,
        heading_token: 0,
        rotors: &rotors,
        thrust: ThrustTest::Run,
        cco_first: false,
        substeps: 256,
    };
    let batch = vec![input; problems];
    match gpu.evaluate_batch(&batch) {
        Err(GpuError::Unsupported(why)) => assert!(why.contains("heading rows"), "{why}"),
        other => panic!("expected Unsupported, got {:?}", other.map(|o| o.len())),
    }
    match gpu.select_batch(&batch) {
        Err(GpuError::Unsupported(why)) => assert!(why.contains("heading rows"), "{why}"),
        other => panic!("expected Unsupported, got {:?}", other.map(<[_]>::len)),
    }
    let vehicle = Vehicle::quad_x();
    let mut g = common::default_guidance(Mode::Robust, &vehicle);
    let mut rng = common::rng(2024);
    let p = random_problem_with(&mut rng, Mode::Robust, 200, 16, 2);
    assert!(g.solve_gpu(&problem(&p), &mut gpu, true).is_ok());
    assert!(g.solve_gpu(&problem(&p), &mut gpu, false).is_ok());
}

#[test]
fn slow_monte_carlo_runs_that_differ_first_differ_at_a_boundary() {
    // Given robust runs whose CPU and GPU Monte Carlo runs ended differently (README, *Monte
    // Carlo*) — the `dense` runs of paper-mc seeds 4 and 8 with τ = 5 s and the grid t_col
    // (sample seed 7), and the product defaults' paper-mc seeds 1, 3 and 14 (continuous t_col,
    // escalation; docs/fallback.md) —: replaying the CPU run's ticks on the GPU, the first tick
    // whose selections differ has every per-sample disagreement within the f32 tolerances
    // above (`compare` asserts it): a boundary case, not a bug.
    let Some(mut gpu) = common::gpu_sampler("the CPU/GPU equivalence") else {
        return;
    };
    use ccoguide::guidance::samples::SamplePreset;
    use ccoguide::sim::montecarlo::MonteCarloConfig;
    // Those dense runs drew every tick's samples from sample seed 7 (before each run drew its
    // own), with the grid value (before the continuous t_col).
    let dense = MonteCarloConfig {
        samples: SamplePreset::Dense,
        sample_seed: Some(7),
        params: GuidanceParams {
            fallback: ccoguide::guidance::Fallback::Grid,
            ..GuidanceParams::paper()
        },
        ..MonteCarloConfig::default()
    };
    let cases = [
        ("dense", dense, vec![4, 8]),
        ("default", MonteCarloConfig::default(), vec![1, 3, 14]),
    ];
    for (name, cfg, seeds) in cases {
        for seed in seeds {
            let (ticks, mut g) = recorded_flight(cfg.sim_config(Mode::Robust, seed).unwrap());
            let first = ticks.iter().enumerate().find_map(|(i, rec)| {
                let (cpu, gpu_sol) = solve_both(&mut g, &mut gpu, rec);
                (cpu.chosen != gpu_sol.chosen).then(|| {
                    let t = compare(
                        &mut g,
                        &rec.heading_samples,
                        rec.desired_heading,
                        &cpu,
                        &gpu_sol,
                        &format!("{name} seed {seed} tick {i}"),
                    );
                    (i, t, cpu.chosen, gpu_sol.chosen)
                })
            });
            match first {
                Some((i, t, c, g)) => eprintln!(
                    "{name} seed {seed}: first differing tick {i} (t = {:.2} s): CPU chose {c:?}, GPU {g:?}; near-boundary disagreements: {t:?}",
                    i as f64 * 0.02
                ),
                None => panic!(
                    "{name} seed {seed}: every replayed tick chose alike, yet the Monte Carlo runs differed"
                ),
            }
        }
    }
}

//! The GPU's early exit (`shaders/early.wgsl`: cost-ordered phase 1, the device-written plan,
//! phase 2 by indirect dispatch, selection on the device) decides as the exhaustive kernels and
//! as the CPU do, on random and on built edge cases, and does no more thrust work than the
//! exhaustive kernels.
//!
//! Tolerances (as `cpu_gpu_equivalence`): a selection may differ from the CPU's only where one
//! of the two chosen samples has a decision within the f32 tolerance of its boundary — a CCO
//! interval margin within 1e-3 m, the margin at a boundary of its t_col's sub-steps within
//! 1e-4 m (`common::TOL_SUBSTEP`), or a thrust slack within 1e-3 N at a pair's decisive step,
//! for the headings up to the chosen ones (the CPU's f64 margins judge). Against the exhaustive
//! kernels (the same f32 arithmetic: `cco_groups`, `feasible_four`) the same judge applies; a
//! difference there is counted and printed.

use crate::common;

use ccoguide::compute::{GpuError, GpuSampler};
use ccoguide::control::ControlGains;
use ccoguide::guidance::samples::{SamplePreset, heading_order};
use ccoguide::guidance::thrust::pair_margins;
use ccoguide::guidance::{CcoFirst, Guidance, GuidanceParams, Mode, Outcome, Solution};
use ccoguide::model::vehicle::{PerRotor, Vehicle};
use common::{
    RandomProblem, near_cco_boundary, problem, random_problem_with, surrounded, touching,
};
use nalgebra::Vector3;

use common::near_thrust_boundary;

/// Whether velocity sample `vi` has a decision near its boundary: a CCO interval margin or
/// its t_col's sub-step, or a thrust slack of one of the headings up to heading rank `upto`
/// (all with None).
fn sample_near(g: &Guidance, p: &RandomProblem, vi: usize, upto: Option<usize>) -> bool {
    let v = if vi < p.velocities.len() {
        p.velocities[vi]
    } else {
        g.preferred_velocity(&p.reference, &p.goal)
    };
    if near_cco_boundary(g, &v) {
        return true;
    }
    if !g.mode().checks_thrust() {
        return false;
    }
    let order_h = heading_order(&p.headings, p.desired_heading);
    let n = upto.map_or(order_h.len(), |r| (r + 1).min(order_h.len()));
    order_h[..n].iter().any(|&j| {
        near_thrust_boundary(&pair_margins(
            g.thrust_tables(),
            g.prediction(),
            &v,
            g.heading_table(j),
        ))
    })
}

/// Whether two selections of the same prepared tick may differ: the same, or a chosen sample
/// of either side near a boundary.
fn explained(g: &Guidance, p: &RandomProblem, a: &Solution, b: &Solution) -> bool {
    if a.chosen == b.chosen && a.outcome == b.outcome && a.time_to_collision == b.time_to_collision
    {
        return true;
    }
    let order_h = heading_order(&p.headings, p.desired_heading);
    let rank = |h: usize| order_h.iter().position(|&j| j == h);
    let upto = [a, b]
        .iter()
        .filter_map(|s| s.chosen.and_then(|(_, h)| rank(h)))
        .max();
    [a, b]
        .iter()
        .filter_map(|s| s.chosen)
        .any(|(vi, _)| sample_near(g, p, vi, upto))
}

/// Tallies of a comparison run.
#[derive(Default, Debug)]
struct Tally {
    problems: usize,
    by_outcome: [usize; 3],
    near_vs_exhaustive: usize,
    near_vs_cpu: usize,
    work_early: u64,
    work_exhaustive: u64,
    work_cpu: u64,
}

fn outcome_index(o: Outcome) -> usize {
    match o {
        Outcome::CollisionFree => 0,
        Outcome::MaxTimeToCollision => 1,
        Outcome::NoFeasibleSample => 2,
    }
}

/// Solves `p` four ways (CPU early exit and exhaustive, GPU exhaustive and early exit) and
/// checks the early exit against the other three; returns the early-exit solution.
fn check(
    g: &mut Guidance,
    gpu: &mut GpuSampler,
    p: &RandomProblem,
    what: &str,
    t: &mut Tally,
) -> Solution {
    let cpu = g.solve(&problem(p), false);
    let cpu_all = g.solve(&problem(p), true);
    let gpu_all = g.solve_gpu(&problem(p), gpu, true).unwrap();
    let early = g.solve_gpu(&problem(p), gpu, false).unwrap();
    // The early exit reports no per-sample counts and no work in `counts` (diagnostics only).
    assert_eq!(early.counts.outside_cco, None, "{what}");
    assert_eq!(early.counts.feasible_pairs, None, "{what}");
    assert_eq!(early.counts.pairs_evaluated, None, "{what}");
    assert!(early.evaluation.is_none(), "{what}");
    assert_eq!(
        cpu.chosen, cpu_all.chosen,
        "{what}: CPU early exit vs exhaustive"
    );
    if !explained(g, p, &early, &gpu_all) {
        panic!(
            "{what}: early exit {:?} {:?} {:?} vs exhaustive kernels {:?} {:?} {:?}, no sample near a boundary",
            early.outcome,
            early.chosen,
            early.time_to_collision,
            gpu_all.outcome,
            gpu_all.chosen,
            gpu_all.time_to_collision
        );
    }
    if early.chosen != gpu_all.chosen {
        t.near_vs_exhaustive += 1;
    }
    if !explained(g, p, &early, &cpu) {
        panic!(
            "{what}: GPU early exit {:?} {:?} {:?} vs CPU {:?} {:?} {:?}, no sample near a boundary",
            early.outcome,
            early.chosen,
            early.time_to_collision,
            cpu.outcome,
            cpu.chosen,
            cpu.time_to_collision
        );
    }
    if early.chosen != cpu.chosen {
        t.near_vs_cpu += 1;
    }
    // A subset of the exhaustive kernels' pair-steps: each pair tested stops no later.
    assert!(
        early.work.pair_steps <= gpu_all.work.pair_steps,
        "{what}: early exit {} pair-steps, exhaustive {}",
        early.work.pair_steps,
        gpu_all.work.pair_steps
    );
    assert!(
        early.work.pairs_evaluated <= gpu_all.work.pairs_evaluated,
        "{what}"
    );
    if !g.mode().checks_thrust() {
        assert_eq!(early.work.pair_steps, 0, "{what}");
    }
    t.problems += 1;
    t.by_outcome[outcome_index(early.outcome)] += 1;
    t.work_early += early.work.pair_steps;
    t.work_exhaustive += gpu_all.work.pair_steps;
    t.work_cpu += cpu.work.pair_steps;
    early
}

#[test]
fn the_early_exit_decides_as_the_exhaustive_kernels_and_the_cpu_on_random_problems() {
    // Given 600 seeded random problems (200 per mode: 64 to 3 000 velocity samples, 8 to 64
    // headings, 0 to 16 obstacles, quad-x and a hexarotor), the GPU's early exit chooses what
    // the exhaustive kernels and the CPU choose, except near a boundary, with at most the
    // exhaustive kernels' pair-steps; all three outcomes occur.
    let Some(mut gpu) = common::gpu_sampler("the GPU early-exit tests") else {
        return;
    };
    let vehicles = [
        Vehicle::quad_x(),
        Vehicle::new(&common::multirotor(6)).unwrap(),
    ];
    let mut t = Tally::default();
    for mode in Mode::ALL {
        for (vi, vehicle) in vehicles.iter().enumerate() {
            let mut g = common::default_guidance(mode, vehicle);
            let mut rng = common::rng(7000 + 10 * mode as u64 + vi as u64);
            for case in 0..100 {
                let nv = common::uniform(&mut rng, 64.0, 3_000.0) as usize;
                let nh = common::uniform(&mut rng, 8.0, 65.0) as usize;
                let n_obs = common::uniform(&mut rng, 0.0, 17.0) as usize;
                let p = random_problem_with(&mut rng, mode, nv, nh, n_obs);
                check(
                    &mut g,
                    &mut gpu,
                    &p,
                    &format!("{mode:?} vehicle {vi} case {case}"),
                    &mut t,
                );
            }
        }
    }
    eprintln!("random problems: {t:?}");
    assert_eq!(t.problems, 600);
    assert!(t.by_outcome.iter().all(|&n| n > 0), "{t:?}");
}

/// Cost ties: every sample repeated, and each one mirrored through v_pref (v_pref ± d have
/// exactly equal costs), so that the (cost, index) order decides between equals.
fn with_cost_ties(g: &Guidance, mut p: RandomProblem) -> RandomProblem {
    let v_pref = g.preferred_velocity(&p.reference, &p.goal);
    let n = p.velocities.len() / 3;
    let base: Vec<Vector3<f64>> = p.velocities[..n].to_vec();
    p.velocities.clear();
    for v in base {
        let d = v - v_pref;
        p.velocities.extend([v, v_pref - d, v]);
    }
    p
}

#[test]
fn the_early_exit_decides_the_edge_cases_as_the_cpu() {
    // Given the fallback cases (every sample inside the CCO: t_col ties, spread-out t_col, a
    // vehicle in flight closed in from all around with a session's samples),
    // cost ties (duplicates and mirrored samples), no feasible sample (rotor limits no pair
    // meets, and a band so narrow that almost nothing passes), on quad-x and a hexarotor, the
    // early exit decides as the exhaustive kernels and the CPU.
    let Some(mut gpu) = common::gpu_sampler("the GPU early-exit tests") else {
        return;
    };
    let mut narrow = Vehicle::quad_x_params();
    narrow.rotor_min = PerRotor::All(2.4);
    narrow.rotor_max = PerRotor::All(2.6);
    let mut tight = Vehicle::quad_x_params();
    tight.rotor_min = PerRotor::All(1.9);
    tight.rotor_max = PerRotor::All(4.0);
    let vehicles = [
        ("quad-x", Vehicle::quad_x()),
        ("hexa", Vehicle::new(&common::multirotor(6)).unwrap()),
        ("impossible", Vehicle::new(&narrow).unwrap()),
        ("tight", Vehicle::new(&tight).unwrap()),
    ];
    let mut rng = common::rng(4242);
    let mut t = Tally::default();
    let mut ties_resolved = 0;
    for (name, vehicle) in &vehicles {
        for mode in Mode::ALL {
            let mut g = common::default_guidance(mode, vehicle);
            for case in 0..12 {
                let nv = common::uniform(&mut rng, 100.0, 2_000.0) as usize;
                let nh = common::uniform(&mut rng, 4.0, 70.0) as usize;
                let cases = [
                    ("touching", touching(&mut rng, nv, nh)),
                    ("surrounded", surrounded(&mut rng, nv, nh)),
                    ("cost ties", {
                        let p = random_problem_with(&mut rng, mode, nv, nh, 6);
                        with_cost_ties(&g, p)
                    }),
                    ("cost and t_col ties", {
                        let p = touching(&mut rng, nv, nh);
                        with_cost_ties(&g, p)
                    }),
                    (
                        "closing in",
                        common::closing_in(&mut rng, SamplePreset::Default),
                    ),
                ];
                for (kind, p) in cases {
                    let s = check(
                        &mut g,
                        &mut gpu,
                        &p,
                        &format!("{name} {mode:?} {kind} {case}"),
                        &mut t,
                    );
                    if kind.contains("ties")
                        && let Some((vi, _)) = s.chosen
                    {
                        // The duplicate of the chosen sample (one index later) was not chosen.
                        ties_resolved += usize::from(vi % 3 == 0);
                    }
                    if *name == "impossible" && mode.checks_thrust() {
                        assert_eq!(s.outcome, Outcome::NoFeasibleSample, "{name} {kind}");
                        assert_eq!(s.work.pair_steps, 0, "no work where no pair can pass");
                    }
                    if kind.starts_with("touching") || kind == "cost and t_col ties" {
                        assert_ne!(s.outcome, Outcome::CollisionFree, "{name} {kind}");
                    }
                }
            }
        }
    }
    eprintln!("edge cases: {t:?}, ties resolved to the first of equals: {ties_resolved}");
    assert!(t.problems >= 500, "{}", t.problems);
    assert!(t.by_outcome.iter().all(|&n| n > 0), "{t:?}");
    assert!(ties_resolved > 0);
}

/// Problem `i` of a batch (`batch`) chose as it does alone on the GPU (`alone`: the same
/// kernels, exact) and as the CPU (`cpu`, near a boundary aside).
fn decides_as_alone_and_cpu(
    i: usize,
    g: &mut Guidance,
    p: &RandomProblem,
    batch: &Solution,
    alone: &Solution,
    cpu: &Solution,
) {
    assert_eq!(batch.chosen, alone.chosen, "problem {i}");
    assert_eq!(batch.outcome, alone.outcome, "problem {i}");
    assert_eq!(
        batch.time_to_collision, alone.time_to_collision,
        "problem {i}"
    );
    // Re-prepare the tick for the judge's margins.
    let again = g.solve(&problem(p), false);
    assert_eq!(again.chosen, cpu.chosen, "problem {i}");
    assert!(
        explained(g, p, batch, cpu),
        "problem {i}: GPU {:?} {:?} vs CPU {:?} {:?}",
        batch.outcome,
        batch.chosen,
        cpu.outcome,
        cpu.chosen
    );
}

#[test]
fn a_batch_mixing_phase_1_phase_2_and_neither_decides_as_its_problems_alone() {
    // Given one batch of 30 problems: collision-free ones (answered in phase 1), every sample
    // inside (phase 2), impossible rotor limits (neither), all three modes, quad-x and a
    // hexarotor (the batch pads the quad's rotor rows): the batched early exit chooses for each
    // problem what the problem alone chooses on the GPU (the same kernels: exact) and what the
    // CPU chooses (near a boundary aside).
    let Some(mut gpu) = common::gpu_sampler("the GPU early-exit tests") else {
        return;
    };
    let mut narrow = Vehicle::quad_x_params();
    narrow.rotor_min = PerRotor::All(2.4);
    narrow.rotor_max = PerRotor::All(2.6);
    let vehicles = [
        Vehicle::quad_x(),
        Vehicle::new(&common::multirotor(6)).unwrap(),
        Vehicle::new(&narrow).unwrap(),
    ];
    let mut rng = common::rng(31337);
    let mut guidance = Vec::new();
    let mut problems = Vec::new();
    for i in 0..30 {
        let mode = Mode::ALL[i % 3];
        let vehicle = &vehicles[(i / 3) % 3];
        guidance.push(common::default_guidance(mode, vehicle));
        let nv = common::uniform(&mut rng, 64.0, 4_000.0) as usize;
        let nh = common::uniform(&mut rng, 8.0, 65.0) as usize;
        problems.push(match i % 4 {
            0 => touching(&mut rng, nv, nh),
            1 => surrounded(&mut rng, nv, nh),
            _ => {
                let n_obs = common::uniform(&mut rng, 0.0, 6.0) as usize;
                random_problem_with(&mut rng, mode, nv, nh, n_obs)
            }
        });
    }
    let (alone, batch, cpu) = common::alone_and_batched(&mut guidance, &problems, &mut gpu, false);
    let mut outcomes = [0; 3];
    for (i, (g, p)) in guidance.iter_mut().zip(&problems).enumerate() {
        decides_as_alone_and_cpu(i, g, p, &batch[i], &alone[i], &cpu[i]);
        outcomes[outcome_index(batch[i].outcome)] += 1;
    }
    eprintln!("batch of 30: outcomes {outcomes:?}");
    assert!(outcomes.iter().all(|&n| n > 0), "{outcomes:?}");
}

#[test]
fn a_fallback_key_past_32_bits_is_refused_and_answered_on_the_cpu() {
    // Given a problem whose fallback key does not fit 32 bits (2^18 + 1 velocity samples take
    // 19 rank bits, leaving 13 for the collision key, and a grid of K = 10 000 steps of 256
    // sub-steps takes 22),
    // the early exit refuses it with a reason naming the key, the `gpu` evaluator answers it on
    // the CPU as the CPU would, and the sampler keeps working.
    let Some(mut gpu) = common::gpu_sampler("the GPU early-exit tests") else {
        return;
    };
    use ccoguide::compute::batch::key_fits;
    use ccoguide::guidance::backend::{Backend, BackendKind, Evaluator};
    // The grid value (1 sub-step): ranks and intervals share the 32 bits.
    assert!(key_fits(65_537, 10_001, 1));
    assert!(key_fits(1 << 20, 2_048, 1));
    assert!(!key_fits((1 << 20) + 1, 2_049, 1));
    assert!(!key_fits((1 << 18) + 1, 10_001, 1));
    // The continuous t_col (256 sub-steps, 8 bits more): the service's largest request (65 537
    // samples, 17 bits) on the paper's grid (K = 100: 101 × 256 − 1 < 2^15), twice as many
    // with K = 50, four times as many on the product's grid (K = 40), not past them.
    assert!(key_fits(65_537, 101, 256));
    assert!(key_fits(131_073, 51, 256));
    assert!(key_fits(262_144, 41, 256) && !key_fits(262_145, 41, 256));
    assert!(!key_fits(65_537, 129, 256));
    assert!(!key_fits(131_073, 65, 256));
    let params = GuidanceParams {
        horizon: 5.0,
        ..GuidanceParams::default()
    };
    let vehicle = Vehicle::quad_x();
    let mut g = Guidance::new(
        Mode::OriginalCco,
        params,
        &ControlGains::default(),
        &vehicle,
        0.0005,
    )
    .unwrap();
    assert_eq!(g.grid().delta.len(), 10_001);
    let mut rng = common::rng(99);
    let p = random_problem_with(&mut rng, Mode::OriginalCco, 1 << 18, 2, 0);
    match g.solve_gpu(&problem(&p), &mut gpu, false) {
        Err(GpuError::Unsupported(why)) => assert!(why.contains("fallback key"), "{why}"),
        other => panic!("expected Unsupported, got {:?}", other.map(|s| s.outcome)),
    }
    let mut eval = Evaluator::new(BackendKind::Gpu).unwrap();
    let (s, used) = eval.solve(&mut g, &problem(&p), false);
    assert_eq!(used.backend, Backend::Cpu);
    assert_eq!(s.chosen, g.solve(&problem(&p), false).chosen);
    let mut small = common::default_guidance(Mode::Robust, &vehicle);
    let q = random_problem_with(&mut rng, Mode::Robust, 300, 16, 3);
    let (_, used) = eval.solve(&mut small, &problem(&q), false);
    assert_eq!(used.backend, Backend::Gpu);
}

#[test]
fn headings_too_wide_to_pack_are_answered_through_finish_in_a_batch_with_packed_ones() {
    // Given a problem whose heading rank does not fit below the rank and the fallback key (2 049
    // samples take 12 rank bits, 256 headings 8, a grid of K = 4 000 steps of 256 sub-steps 20:
    // 40 bits) in one
    // batch with a small one that packs: the unpacked one is answered through the `finish`
    // kernel (HEAD1, HEAD2), the packed one from its BEST words, each as it is alone and as the
    // CPU chooses (near a boundary aside).
    use ccoguide::compute::batch::heading_bits;
    use ccoguide::compute::layout::HEADING_UNPACKED;
    let Some(mut gpu) = common::gpu_sampler("the GPU early-exit tests") else {
        return;
    };
    assert_eq!(heading_bits(9_225, 73, 101, 1), 7);
    assert_eq!(heading_bits(65_536, 512, 101, 1), 9);
    assert_eq!(heading_bits(65_536, 513, 101, 1), HEADING_UNPACKED);
    assert_eq!(heading_bits(1, 1, 1, 1), 0);
    // The continuous t_col's 8 sub-step bits: the `default` preset (1 210 samples, 59
    // headings) on the product's grid (K = 40) packs, the `dense` one (9 226, 64) does not.
    assert_eq!(heading_bits(1_210, 59, 41, 256), 6);
    assert_eq!(heading_bits(9_226, 64, 41, 256), HEADING_UNPACKED);
    let params = GuidanceParams {
        horizon: 5.0,
        ..GuidanceParams::default()
    };
    let vehicle = Vehicle::quad_x();
    let wide = Guidance::new(
        Mode::Robust,
        params,
        &ControlGains::default(),
        &vehicle,
        0.00125,
    )
    .unwrap();
    assert_eq!(wide.grid().delta.len(), 4_001);
    assert!(ccoguide::compute::batch::key_fits(2_049, 4_001, 256));
    assert_eq!(heading_bits(2_049, 256, 4_001, 256), HEADING_UNPACKED);
    let mut guidance = vec![wide, common::default_guidance(Mode::Robust, &vehicle)];
    let mut rng = common::rng(4242);
    let mut problems = Vec::new();
    for (nv, nh, n_obs) in [(2_048, 256, 3), (1_000, 200, 2)] {
        // The sampler adds v_pref: 2 049 samples in the first.
        problems.push(random_problem_with(&mut rng, Mode::Robust, nv, nh, n_obs));
    }
    let (alone, batch, cpu) = common::alone_and_batched(&mut guidance, &problems, &mut gpu, false);
    for (i, (g, p)) in guidance.iter_mut().zip(&problems).enumerate() {
        decides_as_alone_and_cpu(i, g, p, &batch[i], &alone[i], &cpu[i]);
        // Both choose a pair (the seeded problems: max_time_to_collision through HEAD2 in the
        // wide one, collision_free from BEST1's low bits in the small one), so the headings
        // are decoded, not absent.
        assert!(
            batch[i].chosen.is_some(),
            "problem {i}: {:?}",
            batch[i].outcome
        );
    }
}

#[test]
fn the_cco_test_run_first_in_a_spatial_order_decides_exactly_as_in_phase_1() {
    // Given 120 seeded random problems (three modes, quad-x and a hexarotor, 64 to 3 000
    // velocity samples, 8 to 64 headings; a third with 0 to 16 random obstacles, a third with an
    // obstacle touching the vehicle, a third surrounded: the fallback), each solved on the GPU
    // with its CCO test in phase 1 (cost order) and run first (`cco_first`, a spatial order),
    // alone and in batches of 12 mixing both: the same choice, outcome and t_col, exactly (the
    // same kernels' f32 arithmetic: the CCO test gives a sample the same first flagged interval
    // in any grouping), and as the CPU chooses (near a boundary aside). By default a guidance
    // runs the CCO test first after a fallback answer and not after a collision-free one.
    let Some(mut gpu) = common::gpu_sampler("the GPU early-exit tests") else {
        return;
    };
    let vehicles = [
        Vehicle::quad_x(),
        Vehicle::new(&common::multirotor(6)).unwrap(),
    ];
    let mut rng = common::rng(4242);
    let mut switched = [0; 2];
    for batch in 0..10 {
        let mut guidance = Vec::new();
        let mut problems = Vec::new();
        for i in 0..12 {
            let mode = Mode::ALL[(batch + i) % 3];
            guidance.push(common::default_guidance(mode, &vehicles[i % 2]));
            let nv = common::uniform(&mut rng, 64.0, 3_000.0) as usize;
            let nh = common::uniform(&mut rng, 8.0, 65.0) as usize;
            problems.push(match (batch + i) % 3 {
                0 => touching(&mut rng, nv, nh),
                1 => surrounded(&mut rng, nv, nh),
                _ => {
                    let n_obs = common::uniform(&mut rng, 0.0, 17.0) as usize;
                    random_problem_with(&mut rng, mode, nv, nh, n_obs)
                }
            });
        }
        let mut in_phase_1 = Vec::new();
        for (i, (g, p)) in guidance.iter_mut().zip(&problems).enumerate() {
            // The default follows the last answer.
            let first = g.solve_gpu(&problem(p), &mut gpu, false).unwrap();
            let fallback = first.outcome != Outcome::CollisionFree;
            assert_eq!(
                g.gpu_cco_first_next(),
                fallback,
                "batch {batch} problem {i}"
            );
            switched[usize::from(fallback)] += 1;
            g.set_gpu_cco_first(CcoFirst::Never);
            assert!(!g.gpu_cco_first_next());
            let never = g.solve_gpu(&problem(p), &mut gpu, false).unwrap();
            // Another problem in between, so that nothing of this one's is left in the
            // sampler's buffers.
            let other = random_problem_with(&mut rng, g.mode(), 97, 9, 3);
            g.solve_gpu(&problem(&other), &mut gpu, false).unwrap();
            g.set_gpu_cco_first(CcoFirst::Always);
            assert!(g.gpu_cco_first_next());
            let always = g.solve_gpu(&problem(p), &mut gpu, false).unwrap();
            let what = format!("batch {batch} problem {i}");
            for s in [&first, &always] {
                assert_eq!(s.chosen, never.chosen, "{what}");
                assert_eq!(s.outcome, never.outcome, "{what}");
                assert_eq!(s.time_to_collision, never.time_to_collision, "{what}");
            }
            // Half of the batch runs the CCO test first, half in phase 1.
            if i % 2 == 0 {
                g.set_gpu_cco_first(CcoFirst::Never);
            }
            in_phase_1.push(never);
        }
        let (alone, batched, cpu) =
            common::alone_and_batched(&mut guidance, &problems, &mut gpu, false);
        for (i, (g, p)) in guidance.iter_mut().zip(&problems).enumerate() {
            assert_eq!(
                alone[i].chosen, in_phase_1[i].chosen,
                "batch {batch} problem {i}"
            );
            decides_as_alone_and_cpu(i, g, p, &batched[i], &in_phase_1[i], &cpu[i]);
        }
    }
    eprintln!("answers before the switch (collision-free, fallback): {switched:?}");
    assert!(switched.iter().all(|&n| n > 10), "{switched:?}");
}

#[test]
fn escalating_ticks_decide_on_the_gpu_as_on_the_cpu_alone_and_batched() {
    // Given 3 batches of 12 robust problems, half of them closed in from all around with the
    // `default` preset's samples and escalation (4 × 800 uniform + 400 local more when the own
    // samples certify nothing), half random with a few obstacles and no escalation: in one GPU
    // batch each problem decides exactly as alone on the GPU (the second, escalated submission
    // included), and as the CPU decides (escalated alike, and the same pair near a boundary
    // aside, judged on the escalated sample list).
    use ccoguide::guidance::Target;
    let Some(mut gpu) = common::gpu_sampler("the GPU early-exit tests") else {
        return;
    };
    let vehicle = Vehicle::quad_x();
    let limit = GuidanceParams::default().speed_limit(Mode::Robust);
    let mut rng = common::rng(6060);
    let mut escalated = 0;
    for batch in 0..3 {
        let mut guidance = Vec::new();
        let mut problems = Vec::new();
        for i in 0..12 {
            guidance.push(common::default_guidance(Mode::Robust, &vehicle));
            problems.push(if i % 2 == 0 {
                let mut p = common::closing_in(&mut rng, SamplePreset::Default);
                let hold = Target {
                    velocity_r: p.reference.position[1],
                    heading: p.reference.heading[0],
                };
                p.escalation = SamplePreset::Default
                    .spec()
                    .tick_escalation(i, limit, &hold);
                p
            } else {
                random_problem_with(&mut rng, Mode::Robust, 900, 40, 3)
            });
        }
        let (alone, batched, cpu) =
            common::alone_and_batched(&mut guidance, &problems, &mut gpu, false);
        for (i, (g, p)) in guidance.iter_mut().zip(&problems).enumerate() {
            let what = format!("batch {batch} problem {i}");
            assert_eq!(batched[i].chosen, alone[i].chosen, "{what}");
            assert_eq!(batched[i].outcome, alone[i].outcome, "{what}");
            assert_eq!(batched[i].escalated, alone[i].escalated, "{what}");
            assert_eq!(
                batched[i].escalated, cpu[i].escalated,
                "{what}: escalated on one side"
            );
            escalated += usize::from(cpu[i].escalated);
            // The judge's margins on the list the answer chose from.
            let mut q = RandomProblem {
                escalation: None,
                ..p.clone()
            };
            if cpu[i].escalated {
                p.escalation.unwrap().draw(&mut q.velocities);
            }
            let again = g.solve(&problem(&q), false);
            assert_eq!(again.chosen, cpu[i].chosen, "{what}: the judge's list");
            assert!(
                explained(g, &q, &batched[i], &cpu[i]),
                "{what}: GPU {:?} {:?} vs CPU {:?} {:?}",
                batched[i].outcome,
                batched[i].chosen,
                cpu[i].outcome,
                cpu[i].chosen
            );
        }
    }
    eprintln!("escalated ticks: {escalated} of 36");
    assert!(escalated >= 12, "{escalated}");
}

//! Selection (Algorithm 1, SPEC §2) and CCO soundness on seeded random problems, and the
//! hand-made cases of the guidance issue.

use crate::common;

use common::{RandomProblem, problem, random_problem};

use ccoguide::control::ControlGains;
use ccoguide::guidance::cco::Obstacle;
use ccoguide::guidance::samples::{SamplePreset, headings, velocity_ball};
use ccoguide::guidance::thrust::{VelocitySteps, pair_feasible};
use ccoguide::guidance::{Guidance, GuidanceParams, Mode, Outcome, Problem, Solution, Target};
use ccoguide::math::filter::ReferenceState;
use ccoguide::model::vehicle::Vehicle;
use nalgebra::Vector3;

/// Algorithm 1 exactly as the paper writes it, sequentially, on the solver's own primitives
/// (CCO membership and the pair test), after the solver prepared the tick.
fn plain_algorithm_1(
    g: &mut Guidance,
    p: &RandomProblem,
    v_pref: Vector3<f64>,
) -> Option<(usize, usize, Option<f64>)> {
    let mut samples = p.velocities.clone();
    samples.push(v_pref);
    // Orders written out here (not the product's): ascending cost, ties by index.
    let mut order_v: Vec<usize> = (0..samples.len()).collect();
    order_v.sort_by(|&a, &b| {
        let (ca, cb) = ((v_pref - samples[a]).norm(), (v_pref - samples[b]).norm());
        ca.partial_cmp(&cb).unwrap().then(a.cmp(&b))
    });
    let angle = |h: f64| {
        let d = (h - p.desired_heading).rem_euclid(std::f64::consts::TAU);
        d.min(std::f64::consts::TAU - d)
    };
    let mut order_h: Vec<usize> = (0..p.headings.len()).collect();
    order_h.sort_by(|&a, &b| {
        angle(p.headings[a])
            .partial_cmp(&angle(p.headings[b]))
            .unwrap()
            .then(a.cmp(&b))
    });
    let mut stored: Vec<(usize, usize, f64)> = Vec::new();
    let mut steps = VelocitySteps::default();
    for &vi in &order_v {
        let v = samples[vi];
        let t_col = g.cco_tables().time_to_collision(&v);
        steps.reset(&v);
        let mut feasible = |j: usize| -> bool {
            if !g.mode().checks_thrust() {
                return true;
            }
            if g.thrust_tables().impossible() {
                return false;
            }
            pair_feasible(
                g.thrust_tables(),
                g.prediction(),
                &mut steps,
                g.heading_table(j),
            )
        };
        match t_col {
            None => {
                for &j in &order_h {
                    if feasible(j) {
                        return Some((vi, j, None));
                    }
                }
            }
            Some(t) => {
                for &j in &order_h {
                    if feasible(j) {
                        stored.push((vi, j, t));
                        break;
                    }
                }
            }
        }
    }
    // The pair with the largest t_col; the first stored (lower cost) wins ties.
    let mut best: Option<(usize, usize, f64)> = None;
    for s in stored {
        if best.is_none_or(|b| s.2 > b.2) {
            best = Some(s);
        }
    }
    best.map(|(v, h, t)| (v, h, Some(t)))
}

fn chosen(s: &Solution) -> Option<(usize, usize, Option<f64>)> {
    s.chosen.map(|(v, h)| (v, h, s.time_to_collision))
}

#[test]
fn selection_equals_a_plain_sequential_algorithm_1_in_every_mode() {
    // Given 300 random problems per mode, the early-exit solver, the exhaustive solver and a
    // plain transcription of Algorithm 1 choose the same pair (exact equality: all three read
    // the same f64 primitives in the same order).
    let vehicle = Vehicle::quad_x();
    let mut outcomes = [0usize; 3];
    for mode in Mode::ALL {
        let mut g = common::default_guidance(mode, &vehicle);
        let mut rng = common::rng(100 + mode as u64);
        for case in 0..300 {
            let p = random_problem(&mut rng, mode);
            let early = g.solve(&problem(&p), false);
            let plain = plain_algorithm_1(&mut g, &p, early.preferred_velocity);
            let all = g.solve(&problem(&p), true);
            assert_eq!(
                chosen(&early),
                plain,
                "{mode:?} case {case}: early vs plain"
            );
            assert_eq!(
                chosen(&all),
                plain,
                "{mode:?} case {case}: exhaustive vs plain"
            );
            assert_eq!(early.target, all.target);
            assert_eq!(early.outcome, all.outcome);
            outcomes[early.outcome as usize] += 1;
        }
    }
    eprintln!("outcomes (collision_free, max_time_to_collision, no_feasible_sample): {outcomes:?}");
    // The random problems exercise every outcome.
    assert!(outcomes.iter().all(|&n| n > 0), "{outcomes:?}");
}

#[test]
fn where_nothing_can_be_certified_every_path_picks_the_same_fallback() {
    // Given 80 fallback-heavy problems (a vehicle in flight with obstacles closing in from all
    // around, the `default` and `dense` presets' samples as a session draws them), with the
    // continuous t_col and with the grid value: the early-exit solver, the exhaustive solver
    // and a plain transcription of Algorithm 1 choose the same pair (exact: the same f64
    // primitives), and most ticks end in the fallback of (77).
    let vehicle = Vehicle::quad_x();
    let mut rng = common::rng(5150);
    let mut fallbacks = [0usize; 2];
    for case in 0..40 {
        let p = common::closing_in_case(&mut rng, case, 4);
        for (r, fallback) in common::FALLBACKS.into_iter().enumerate() {
            let params = GuidanceParams {
                fallback,
                ..GuidanceParams::default()
            };
            let mut g = common::guidance_with(Mode::Robust, params, &vehicle);
            let early = g.solve(&problem(&p), false);
            let plain = plain_algorithm_1(&mut g, &p, early.preferred_velocity);
            let all = g.solve(&problem(&p), true);
            let what = format!("case {case} {}", fallback.name());
            assert_eq!(chosen(&early), plain, "{what}: early vs plain");
            assert_eq!(chosen(&all), plain, "{what}: exhaustive vs plain");
            fallbacks[r] += usize::from(early.outcome == Outcome::MaxTimeToCollision);
        }
    }
    eprintln!("fallback ticks of 40 (continuous, grid): {fallbacks:?}");
    assert!(fallbacks.iter().all(|&n| n >= 30), "{fallbacks:?}");
}

#[test]
fn a_tick_that_certifies_nothing_escalates_and_never_does_worse() {
    // Given 120 robust problems with an escalation — 60 closed in from all around with the
    // `default` preset's (4 × its 800 uniform + 400 local samples, drawn from the tick's seed on
    // a stream of their own), 60 random ones with 30 or 300 uniform samples and 16 times as
    // many more —: a tick
    // whose own samples certify nothing is solved again over both sets and says so
    // (`escalated`, with both solves' work); that answer is exactly the solve of the combined
    // list without escalation, early exit and exhaustive alike; its fallback t_col is never
    // smaller than the first solve's; some escalated ticks find a collision-free target the
    // first set missed; a tick whose own samples certify a target does not escalate.
    use ccoguide::guidance::samples::{Escalation, SamplePreset};
    let vehicle = Vehicle::quad_x();
    let mut g = common::default_guidance(Mode::Robust, &vehicle);
    let mut rng = common::rng(8080);
    let limit = GuidanceParams::default().speed_limit(Mode::Robust);
    let (mut escalated, mut rescued, mut plain) = (0usize, 0usize, 0usize);
    for case in 0..120 {
        let mut p = if case % 2 == 0 {
            let mut p = common::closing_in(&mut rng, SamplePreset::Default);
            let hold = Target {
                velocity_r: p.reference.position[1],
                heading: p.reference.heading[0],
            };
            let spec = SamplePreset::Default.spec();
            p.escalation = spec.tick_escalation(case, limit, &hold);
            assert_eq!(
                p.escalation.map(|e| (e.velocity, e.local)),
                Some((3_200, 1_600))
            );
            p
        } else {
            // Few samples among many obstacles, or more among few.
            let (nv, n_obs) = if case % 4 == 1 { (30, 8) } else { (300, 2) };
            let mut p = common::random_problem_with(&mut rng, Mode::Robust, nv, 16, n_obs);
            p.escalation = Some(Escalation {
                velocity: 16 * nv,
                local: 0,
                local_radius: 0.5,
                center: p.reference.position[1],
                speed_limit: limit,
                seed: case,
            });
            p
        };
        let what = format!("case {case}");
        let first = {
            let e = p.escalation.take();
            let s = g.solve(&problem(&p), false);
            p.escalation = e;
            s
        };
        let early = g.solve(&problem(&p), false);
        let all = g.solve(&problem(&p), true);
        assert_eq!(early.chosen, all.chosen, "{what}: early exit vs exhaustive");
        assert_eq!(early.escalated, all.escalated, "{what}");
        if first.outcome == Outcome::CollisionFree {
            assert!(!early.escalated, "{what}: escalated although certified");
            assert_eq!(early.chosen, first.chosen, "{what}");
            plain += 1;
            continue;
        }
        assert!(
            early.escalated,
            "{what}: certified nothing and did not escalate"
        );
        escalated += 1;
        // The combined list solved directly, without escalation.
        let mut wider = p.velocities.clone();
        p.escalation.unwrap().draw(&mut wider);
        let e = p.escalation.unwrap();
        assert_eq!(
            wider.len(),
            p.velocities.len() + e.velocity + e.local,
            "{what}"
        );
        let direct = g.solve(
            &Problem {
                velocity_samples: &wider,
                escalation: None,
                ..problem(&p)
            },
            false,
        );
        assert_eq!(
            early.chosen, direct.chosen,
            "{what}: escalated vs the combined list"
        );
        assert_eq!(early.outcome, direct.outcome, "{what}");
        assert_eq!(
            early.work.pair_steps,
            direct.work.pair_steps + first.work.pair_steps,
            "{what}"
        );
        match (first.time_to_collision, early.outcome) {
            (Some(t0), Outcome::MaxTimeToCollision) => {
                assert!(early.time_to_collision.unwrap() >= t0, "{what}: t_col fell");
            }
            (_, Outcome::CollisionFree) => rescued += 1,
            _ => {}
        }
    }
    eprintln!(
        "escalated {escalated}, of which collision-free after it {rescued}; certified at once {plain}"
    );
    assert!(
        escalated >= 60 && rescued > 0 && plain > 0,
        "{escalated} {rescued} {plain}"
    );
}

#[test]
fn the_parallel_early_exit_scan_chooses_as_the_exhaustive_evaluation() {
    // Given 40 random problems per mode of 200 000 pairs or more (where the early-exit scan runs
    // over every core, in chunks), with 0–24 obstacles so that every outcome occurs, the
    // early-exit answer equals the exhaustive one and a plain sequential Algorithm 1 (exact
    // equality: the same f64 primitives in the same order).
    use ccoguide::guidance::solver::PARALLEL_SCAN_PAIRS;
    let vehicle = Vehicle::quad_x();
    let mut outcomes = [0usize; 3];
    for mode in Mode::ALL {
        let mut g = common::default_guidance(mode, &vehicle);
        let mut rng = common::rng(900 + mode as u64);
        for case in 0..40 {
            let nv = common::uniform(&mut rng, 6_300.0, 12_000.0) as usize;
            let nh = common::uniform(&mut rng, 32.0, 64.0) as usize;
            let n_obs = common::uniform(&mut rng, 0.0, 25.0) as usize;
            let p = common::random_problem_with(&mut rng, mode, nv, nh, n_obs);
            assert!(nv * nh >= PARALLEL_SCAN_PAIRS);
            let early = g.solve(&problem(&p), false);
            let all = g.solve(&problem(&p), true);
            let plain = plain_algorithm_1(&mut g, &p, early.preferred_velocity);
            assert_eq!(chosen(&early), chosen(&all), "{mode:?} case {case}");
            assert_eq!(
                chosen(&early),
                plain,
                "{mode:?} case {case}: early vs plain"
            );
            assert_eq!(early.target, all.target);
            assert_eq!(early.time_to_collision, all.time_to_collision);
            outcomes[early.outcome as usize] += 1;
        }
    }
    eprintln!("outcomes (collision_free, max_time_to_collision, no_feasible_sample): {outcomes:?}");
    assert!(outcomes.iter().all(|&n| n > 0), "{outcomes:?}");
}

#[test]
fn sound_grid_never_misses_a_membership_that_a_50x_finer_grid_finds() {
    // Given random problems (the paper's horizon τ = 5 s), the default grid (Δ = 0.05 s) with
    // the soundness bound declares membership wherever a grid 50× finer (Δ = 1 ms, plain point
    // test) finds it, and its continuous t_col is never later than the fine grid's first point
    // inside (tolerance 1e-9 s: f64 rounding of a product of the step); the sound test's extra
    // memberships (flagged only by the bound) are counted and reported. The continuous t_col
    // lies in the grid value's interval [t_grid, t_grid + Δ) (monotone: ordering by it refines
    // ordering by the first flagged interval), and differs from the grid value for most samples.
    use ccoguide::guidance::Fallback;
    let vehicle = Vehicle::quad_x();
    let mut rng = common::rng(7);
    let (mut total, mut extra, mut fine_members) = (0usize, 0usize, 0usize);
    let (mut inside, mut resolved, mut slack_sum) = (0usize, 0usize, 0.0f64);
    let guidance = |mode, fallback, step| {
        let params = GuidanceParams {
            fallback,
            ..GuidanceParams::paper()
        };
        Guidance::new(mode, params, &ControlGains::default(), &vehicle, step).unwrap()
    };
    for mode in Mode::ALL {
        let mut coarse = guidance(mode, Fallback::Continuous, 0.05);
        let mut grid = guidance(mode, Fallback::Grid, 0.05);
        let mut fine = guidance(mode, Fallback::Continuous, 0.001);
        for _ in 0..60 {
            let p = random_problem(&mut rng, mode);
            coarse.solve(&problem(&p), false);
            grid.solve(&problem(&p), false);
            fine.solve(&problem(&p), false);
            for v in &p.velocities {
                let sound = coarse.cco_tables().time_to_collision(v);
                let first_fine = fine.cco_tables().first_grid_membership(v);
                assert!(
                    first_fine.is_none() || sound.is_some(),
                    "the fine grid found a membership the sound grid missed at v = {v:?}"
                );
                if let (Some(t), Some(tf)) = (sound, first_fine) {
                    assert!(
                        t <= tf + 1e-9,
                        "t_col {t} s after the fine grid's first membership {tf} s at v = {v:?}"
                    );
                    slack_sum += tf - t;
                }
                let t_grid = grid.cco_tables().time_to_collision(v);
                assert_eq!(sound.is_some(), t_grid.is_some(), "membership at v = {v:?}");
                if let (Some(t), Some(tg)) = (sound, t_grid) {
                    assert!(
                        tg <= t && t < tg + 0.05,
                        "continuous t_col {t} s outside the grid value's interval from {tg} s"
                    );
                    inside += 1;
                    resolved += usize::from(t > tg);
                }
                total += 1;
                fine_members += usize::from(first_fine.is_some());
                extra += usize::from(sound.is_some() && first_fine.is_none());
            }
        }
    }
    let fraction = extra as f64 / total as f64;
    eprintln!(
        "sound test: {fine_members} of {total} samples in the CCO on the fine grid; {extra} extra ({:.2}%); continuous t_col past the grid value for {resolved} of {inside}, on average {:.3} s before the fine grid's first membership",
        100.0 * fraction,
        slack_sum / fine_members as f64
    );
    assert!(
        fine_members > total / 10,
        "the problems must put samples in the CCO"
    );
    assert!(fraction < 0.05, "extra memberships {fraction}");
    assert!(
        resolved * 2 > inside,
        "{resolved} of {inside} resolved inside the interval"
    );
}

fn at_rest() -> ReferenceState {
    ReferenceState::initial(2, Vector3::zeros(), Vector3::zeros(), 0.0, 0.0)
}

fn solve(
    mode: Mode,
    params: GuidanceParams,
    reference: &ReferenceState,
    obstacles: &[Obstacle],
    desired: f64,
    previous: Option<Target>,
) -> (Solution, Vec<Vector3<f64>>) {
    let vehicle = Vehicle::quad_x();
    let mut g = Guidance::new(
        mode,
        params.clone(),
        &ControlGains::default(),
        &vehicle,
        0.05,
    )
    .unwrap();
    // The paper's sample sets as sessions and solve requests build them: 800 uniform + the
    // bridge from the hold target toward v_pref and ψ̌.
    let goal = Vector3::new(20.0, 20.0, 10.0);
    let hold = previous.unwrap_or(Target {
        velocity_r: reference.position[1],
        heading: reference.heading[0],
    });
    let (vs, hs) = SamplePreset::Paper.spec().tick_samples(
        0,
        params.speed_limit(mode),
        &hold,
        &g.preferred_velocity(reference, &goal),
        desired,
    );
    let p = Problem {
        reference,
        goal_r: goal,
        desired_heading: desired,
        obstacles,
        velocity_samples: &vs,
        heading_samples: &hs,
        previous_target: previous,
        escalation: None,
    };
    (g.solve(&p, true), vs)
}

#[test]
fn no_obstacles_while_cruising_at_v_pref_targets_v_pref_exactly() {
    // Given the reference already cruising at v_pref (4.9 m/s toward the goal, no acceleration)
    // and no obstacles, then in every mode the target is v_pref itself (zero cost) and the
    // outcome collision_free.
    let dir = Vector3::new(20.0, 20.0, 10.0).normalize();
    for mode in Mode::ALL {
        let speed = GuidanceParams::default().speed_limit(mode);
        let reference = ReferenceState::initial(2, Vector3::zeros(), dir * speed, 0.0, 0.0);
        let (s, _) = solve(mode, GuidanceParams::default(), &reference, &[], 0.0, None);
        assert_eq!(s.outcome, Outcome::CollisionFree, "{mode:?}");
        assert_eq!(s.target.velocity_r, s.preferred_velocity, "{mode:?}");
        assert_eq!(s.target.heading, 0.0);
    }
    // From rest without the thrust test, v_pref is chosen too.
    let (s, _) = solve(
        Mode::RobustNoThrust,
        GuidanceParams::default(),
        &at_rest(),
        &[],
        0.0,
        None,
    );
    assert_eq!(s.target.velocity_r, s.preferred_velocity);
}

#[test]
fn from_rest_in_robust_mode_the_target_is_the_cheapest_feasible_sample() {
    // Given hover at rest, the 4.9 m/s step to v_pref needs a snap of 4.9/τ_p³ at δ = 0⁺ that
    // the rotors cannot give: v_pref is infeasible, and the target is the feasible sample of
    // least cost (checked against every pair's result).
    let (s, _) = solve(
        Mode::Robust,
        GuidanceParams::default(),
        &at_rest(),
        &[],
        0.0,
        None,
    );
    let e = s.evaluation.as_ref().unwrap();
    let n = e.velocity_samples.len();
    assert_eq!(
        e.first_feasible_heading[n - 1],
        None,
        "v_pref is thrust-infeasible from rest"
    );
    assert_eq!(s.outcome, Outcome::CollisionFree);
    let (vi, _) = s.chosen.unwrap();
    let cost = |i: usize| (s.preferred_velocity - e.velocity_samples[i]).norm();
    for i in 0..n {
        if e.first_feasible_heading[i].is_some() {
            assert!(cost(vi) <= cost(i));
        }
    }
    assert!(
        s.target.velocity_r.norm() < 2.0,
        "a small first step: {}",
        s.target.velocity_r.norm()
    );
}

#[test]
fn head_on_obstacle_puts_v_pref_in_the_cco_and_the_choice_follows_76_or_77() {
    // Given the reference cruising at v_pref and an obstacle 10 m ahead on the path, coming
    // head-on, v_pref is in the CCO. Without the thrust test the chosen velocity is outside it;
    // with it, from cruise only nearby velocities are feasible and the choice follows (76) or,
    // when no feasible sample leaves the CCO, (77).
    let dir = Vector3::new(20.0, 20.0, 10.0).normalize();
    let ob = Obstacle {
        position_r: dir * 10.0,
        velocity_r: -dir * 1.0,
        radius: 0.7,
        accel_bound: 0.5,
    };
    for mode in [Mode::RobustNoThrust, Mode::OriginalCco, Mode::Robust] {
        let speed = GuidanceParams::default().speed_limit(mode);
        let reference = ReferenceState::initial(2, Vector3::zeros(), dir * speed, 0.0, 0.0);
        let (s, _) = solve(
            mode,
            GuidanceParams::default(),
            &reference,
            &[ob],
            0.0,
            None,
        );
        let e = s.evaluation.as_ref().unwrap();
        assert!(*e.in_cco.last().unwrap(), "{mode:?}: v_pref is in the CCO");
        let (vi, _) = s.chosen.unwrap();
        if mode.checks_thrust() {
            // From cruise only small steps are thrust-feasible: the choice is (76)'s if a
            // feasible sample leaves the CCO, else (77)'s largest t_col among feasible samples.
            let feasible = |i: usize| e.first_feasible_heading[i].is_some();
            if s.outcome == Outcome::CollisionFree {
                assert!(!e.in_cco[vi]);
            } else {
                let best = (0..e.in_cco.len())
                    .filter(|&i| feasible(i))
                    .map(|i| e.t_col[i].unwrap())
                    .fold(0.0, f64::max);
                assert_eq!(s.time_to_collision, Some(best));
            }
        } else {
            assert_eq!(s.outcome, Outcome::CollisionFree, "{mode:?}");
            assert!(!e.in_cco[vi]);
            assert_ne!(s.target.velocity_r, s.preferred_velocity);
        }
    }
}

#[test]
fn obstacles_all_around_give_the_largest_time_to_collision() {
    // Given 14 obstacles closing in from every side, every sample is in the CCO over τ = 2.5 s:
    // the outcome is max_time_to_collision with the largest t_col among samples with a feasible
    // heading.
    let mut obstacles = Vec::new();
    for d in [
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
        Vector3::new(1.0, 1.0, 1.0),
        Vector3::new(-1.0, 1.0, 1.0),
        Vector3::new(1.0, -1.0, 1.0),
        Vector3::new(1.0, 1.0, -1.0),
        Vector3::new(-1.0, -1.0, 1.0),
        Vector3::new(-1.0, 1.0, -1.0),
        Vector3::new(1.0, -1.0, -1.0),
        Vector3::new(-1.0, -1.0, -1.0),
    ] {
        let d = d.normalize();
        obstacles.push(Obstacle {
            position_r: d * 8.0,
            velocity_r: -d * 2.0,
            radius: 3.0,
            accel_bound: 1.0,
        });
    }
    for mode in Mode::ALL {
        let params = GuidanceParams {
            horizon: 2.5,
            ..GuidanceParams::default()
        };
        let (s, _) = solve(mode, params, &at_rest(), &obstacles, 0.0, None);
        let e = s.evaluation.as_ref().unwrap();
        assert!(e.in_cco.iter().all(|&c| c), "{mode:?}");
        assert_eq!(s.outcome, Outcome::MaxTimeToCollision, "{mode:?}");
        let best = e
            .t_col
            .iter()
            .zip(&e.first_feasible_heading)
            .filter(|(_, h)| h.is_some())
            .map(|(t, _)| t.unwrap())
            .fold(0.0, f64::max);
        assert_eq!(s.time_to_collision, Some(best));
    }
}

#[test]
fn impossible_thrust_limits_give_no_feasible_sample_and_hold() {
    // Given a rotor band too narrow for the tightening margins (f⁺ − f⁻ = 0.2 N), no pair is
    // feasible: outcome no_feasible_sample, target = the previous target when given, else the
    // current reference velocity and heading.
    let mut p = Vehicle::quad_x_params();
    p.rotor_min = ccoguide::model::vehicle::PerRotor::All(2.4);
    p.rotor_max = ccoguide::model::vehicle::PerRotor::All(2.6);
    let vehicle = Vehicle::new(&p).unwrap();
    let params = GuidanceParams::default();
    let mut g = common::guidance_with(Mode::Robust, params.clone(), &vehicle);
    assert!(g.thrust_tables().impossible());
    let reference =
        ReferenceState::initial(2, Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0), 0.3, 0.0);
    let vs = velocity_ball(100, params.speed_limit(Mode::Robust), 3);
    let hs = headings(8);
    let mut problem = Problem {
        reference: &reference,
        goal_r: Vector3::new(20.0, 0.0, 0.0),
        desired_heading: 0.0,
        obstacles: &[],
        velocity_samples: &vs,
        heading_samples: &hs,
        previous_target: None,
        escalation: None,
    };
    let s = g.solve(&problem, false);
    assert_eq!(s.outcome, Outcome::NoFeasibleSample);
    assert_eq!(
        s.target,
        Target {
            velocity_r: Vector3::new(1.0, 0.0, 0.0),
            heading: 0.3
        }
    );
    let held = Target {
        velocity_r: Vector3::new(0.5, 0.5, 0.0),
        heading: -0.2,
    };
    problem.previous_target = Some(held);
    let s = g.solve(&problem, true);
    assert_eq!(s.outcome, Outcome::NoFeasibleSample);
    assert_eq!(s.target, held);
    assert_eq!(s.counts.feasible_pairs, Some(0));
}

#[test]
fn selection_from_costs_equals_the_ordered_scan_with_ties() {
    // Given samples on a lattice around v_pref (many equal costs) and t_col from a few values
    // (many equal times), the sort-free selection returns what the scan in SPEC §2's order
    // returns (exact equality: both compare the same f64 values).
    use ccoguide::guidance::samples::velocity_order;
    use ccoguide::guidance::solver::select;
    let mut rng = common::rng(5150);
    let v_pref = Vector3::new(0.5, -0.5, 0.0);
    let lattice: Vec<Vector3<f64>> = (0..343)
        .map(|i| Vector3::new((i % 7) as f64, ((i / 7) % 7) as f64, (i / 49) as f64) * 0.5)
        .map(|v| v - Vector3::repeat(1.5) + v_pref)
        .collect();
    for case in 0..200 {
        let n = lattice.len();
        let t_col: Vec<Option<f64>> = (0..n)
            .map(|_| {
                let r = common::uniform(&mut rng, 0.0, 1.0);
                (r > 0.02 * (case % 5) as f64)
                    .then(|| (common::uniform(&mut rng, 0.0, 4.0) as u32) as f64 * 0.5)
            })
            .collect();
        let first: Vec<Option<usize>> = (0..n)
            .map(|i| (common::uniform(&mut rng, 0.0, 1.0) > 0.3).then_some(i % 64))
            .collect();
        // The reference: scan in cost order, first outside wins, else the largest t_col seen
        // first.
        let mut want: Option<(usize, usize, Option<f64>)> = None;
        let mut best: Option<(usize, f64)> = None;
        for &vi in &velocity_order(&lattice, &v_pref) {
            let Some(h) = first[vi] else { continue };
            match t_col[vi] {
                None => {
                    want = Some((vi, h, None));
                    break;
                }
                Some(t) if best.is_none_or(|(_, bt)| t > bt) => best = Some((vi, t)),
                Some(_) => {}
            }
        }
        if want.is_none() {
            want = best.map(|(vi, t)| (vi, vi % 64, Some(t)));
        }
        let cost: Vec<f64> = lattice.iter().map(|v| (v_pref - v).norm()).collect();
        assert_eq!(select(&cost, &t_col, &first), want, "case {case}");
    }
}

//! The thrust test keeps its promise (paper eq. (72), SPEC §2): pairs it declares feasible,
//! flown through filters + controller + plant under random disturbances inside the bounds of
//! Assumptions 3–4, keep every rotor thrust command inside F; and pairs that leave F in flight
//! were declared infeasible (the same statement, read the other way).

use crate::common;

use std::sync::Arc;

use ccoguide::control::{ControlParams, initial_reference};
use ccoguide::guidance::preferred::unwrap_near;
use ccoguide::guidance::{GuidanceParams, Mode, Problem, Target};
use ccoguide::model::disturbance::SumOfSines;
use ccoguide::model::plant::PlantState;
use ccoguide::model::vehicle::Vehicle;
use ccoguide::sim::closed_loop::{SimConfig, SimMode, run};
use ccoguide::sim::scenario::ScenarioKind;
use nalgebra::{UnitQuaternion, Vector3};

/// Flies target (v*, ψ*) held for `horizon` seconds from `x0` (filters started by
/// `initial_reference`), rotors unsaturated; returns whether every rotor command stayed in F.
fn fly(
    vehicle: &Vehicle,
    x0: &PlantState,
    v_star: Vector3<f64>,
    psi_star: f64,
    horizon: f64,
    disturbance: SumOfSines,
) -> bool {
    // The closed loop (filters, controller, plant; rotors not saturated) holding (v*, ψ*)
    // from x0 for the horizon: whether every rotor command stayed in F and the controller
    // could fly every command.
    let mut c = SimConfig::new(ScenarioKind::Track, 0, SimMode::Direct);
    c.vehicle = vehicle.clone();
    c.initial_state = Some(*x0);
    c.direct_target = Some(Target {
        velocity_r: v_star,
        heading: psi_star,
    });
    c.disturbance = Arc::new(disturbance);
    c.saturate_rotors = false;
    c.scenario.duration = horizon;
    c.record_every = 0;
    let s = run(&c).unwrap().summary;
    s.failed.is_none() && s.thrust_constraint_ok
}

#[test]
fn declared_feasible_pairs_keep_the_rotors_in_f_in_flight() {
    // Given 300 random start states (hover or cruise up to 3 m/s, any heading, level) and a
    // random pair near each (velocity within 0.3 m/s of the start, heading within ±0.15 rad:
    // quad-x's tightened rotor band allows only small steps, so both kinds occur),
    // when the pair is checked by the robust thrust test (shipped ΔW̄) and then flown for the
    // horizon τ = 5 s under a random disturbance inside |f_d| ≤ 0.25 N, |f_d''| ≤ 1 N/s²,
    // |τ_d| ≤ 0.005 N·m, then no declared-feasible pair leaves F.
    let vehicle = Vehicle::quad_x();
    // The paper's horizon (5 s): the longest flight the promise covers.
    let params = GuidanceParams::paper();
    let mut g = common::guidance_with(Mode::Robust, params.clone(), &vehicle);
    let mut rng = common::rng(2024);
    let (mut feasible, mut infeasible, mut infeasible_but_flew_in_f) = (0, 0, 0);
    for case in 0..300 {
        let v0 = if case % 3 == 0 {
            Vector3::zeros()
        } else {
            let d = common::unit_vector(&mut rng);
            d * common::uniform(&mut rng, 0.0, 3.0)
        };
        let psi0 = common::uniform(&mut rng, -3.0, 3.0);
        let x0 = PlantState {
            r_r: Vector3::zeros(),
            v_r: v0,
            q_rb: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi0),
            omega_b: Vector3::zeros(),
        };
        let p = ControlParams::default();
        let reference = initial_reference(
            p.gains.h,
            &x0,
            vehicle.mass(),
            p.gains.gravity,
            vehicle.mass() * p.gains.gravity,
        );
        let v = v0 + common::unit_vector(&mut rng) * common::uniform(&mut rng, 0.0, 0.3);
        let psi = unwrap_near(
            psi0 + common::uniform(&mut rng, -0.15, 0.15),
            reference.heading[0],
        );
        let samples = [v];
        let headings = [psi];
        let problem = Problem {
            reference: &reference,
            goal_r: Vector3::new(100.0, 0.0, 0.0),
            desired_heading: psi,
            obstacles: &[],
            velocity_samples: &samples,
            heading_samples: &headings,
            previous_target: None,
            escalation: None,
        };
        let s = g.solve(&problem, true);
        let declared = s.evaluation.as_ref().unwrap().first_feasible_heading[0].is_some();
        let disturbance = SumOfSines::random(
            &mut rng,
            3,
            &Vector3::repeat(0.25),
            1.0,
            &Vector3::repeat(0.005),
            5.0,
        );
        let in_f = fly(&vehicle, &x0, v, psi, params.horizon, disturbance);
        if declared {
            feasible += 1;
            assert!(
                in_f,
                "case {case}: declared feasible (v0 {v0:?} → v {v:?}, ψ {psi0} → {psi}) but left F"
            );
        } else {
            infeasible += 1;
            infeasible_but_flew_in_f += usize::from(in_f);
        }
    }
    eprintln!(
        "thrust test: {feasible} pairs declared feasible, all stayed in F; {infeasible} declared infeasible, of which {infeasible_but_flew_in_f} stayed in F anyway (the test's conservatism)"
    );
    assert!(
        feasible >= 30 && infeasible >= 30,
        "both kinds occur: {feasible} / {infeasible}"
    );
}

#[test]
fn the_column_form_decides_every_heading_as_the_per_pair_test() {
    // Given random ticks (quad-x and a hexarotor with a full inertia matrix), the vectorized
    // column test of one grid step equals the per-pair test for every heading, velocity sample
    // and grid step (exact equality: both run the same f64 arithmetic).
    use ccoguide::guidance::thrust::{
        ColumnScratch, HeadingColumns, HeadingStep, step_feasible, step_feasible_columns,
        velocity_step,
    };
    let vehicles = [
        Vehicle::quad_x(),
        Vehicle::new(&common::multirotor(6)).unwrap(),
    ];
    let mut rng = common::rng(31);
    let mut scratch = ColumnScratch::default();
    let mut checked = [0usize; 2];
    for vehicle in &vehicles {
        let mut g = common::default_guidance(Mode::Robust, vehicle);
        for _ in 0..20 {
            let p = common::random_problem_with(&mut rng, Mode::Robust, 64, 24, 0);
            g.solve(&common::problem(&p), false);
            let tables: Vec<Vec<HeadingStep>> = (0..p.headings.len())
                .map(|j| g.heading_table(j).to_vec())
                .collect();
            let order: Vec<usize> = (0..p.headings.len()).rev().collect();
            for k in [0, 1, 7, tables[0].len() - 1] {
                let columns = HeadingColumns::at_step(&tables, &order, k);
                for v in &p.velocities {
                    let Some(s) = velocity_step(g.thrust_tables(), g.prediction(), v, k) else {
                        continue;
                    };
                    let all = step_feasible_columns(g.thrust_tables(), &s, &columns, &mut scratch);
                    for (i, &j) in order.iter().enumerate() {
                        let one = step_feasible(g.thrust_tables(), &s, &tables[j][k]);
                        assert_eq!(all[i], one, "k {k} heading {j}");
                        checked[usize::from(one)] += 1;
                    }
                }
            }
        }
    }
    eprintln!("(infeasible, feasible) pair-steps checked: {checked:?}");
    assert!(checked[0] > 0 && checked[1] > 0, "{checked:?}");
}

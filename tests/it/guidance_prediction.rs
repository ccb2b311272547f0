//! The guidance's closed-form prediction (eqs 53, 73, 74, 75) against independent numerical
//! integration of the filters and finite differences of the predicted attitude.

use crate::common;

use approx::assert_relative_eq;
use ccoguide::control::ControlGains;
use ccoguide::guidance::GuidanceParams;
use ccoguide::guidance::prediction::{GridTables, Prediction};
use ccoguide::guidance::thrust::{ThrustTables, heading_step, velocity_step};
use ccoguide::math::filter::{ChainFilter, ChainKind, ReferenceState};
use ccoguide::math::so3::Euler123;
use ccoguide::model::vehicle::Vehicle;
use nalgebra::{DVector, Matrix3, Vector3};

fn random_state(seed: u64, h: usize) -> ReferenceState {
    let mut rng = common::rng(seed);
    let mut s = ReferenceState::initial(
        h,
        common::vector(&mut rng, 10.0),
        common::vector(&mut rng, 3.0),
        common::uniform(&mut rng, -3.0, 3.0),
        common::uniform(&mut rng, -1.0, 1.0),
    );
    for j in 2..h + 2 {
        s.position[j] = common::vector(&mut rng, 2.0);
    }
    for j in 2..h {
        s.heading[j] = common::uniform(&mut rng, -1.0, 1.0);
    }
    s
}

/// RK4 of ẏ = A y + b u (scalar chain) from y0 to t with steps of 1e-4 s; y(t) and ẏ(t).
fn integrate(chain: &ChainFilter, y0: &[f64], u: f64, t: f64) -> (DVector<f64>, DVector<f64>) {
    let (a, b) = (chain.state_matrix(), chain.input_vector());
    let y = common::rk4_linear(
        &a,
        &b,
        &DVector::from_column_slice(y0),
        u,
        t,
        (t / 1e-4).round() as usize,
    );
    let yd = &a * &y + &b * u;
    (y, yd)
}

#[test]
fn prediction_equals_an_independent_integration_of_the_filters() {
    // Given random filter states (h = 2, 3) and targets, the free parts and gains on the grid
    // reproduce RK4 integrations of (47) and (45) (1e-4 s steps) at every 10th grid point, for
    // every row including the input-driven one (snap, ψ̈). Tolerance 1e-8 relative to the row's
    // scale: RK4 error (h/τ)^4 ~ 2e-11 per unit time constant, accumulated over 5 s.
    for (seed, h) in [(1, 2), (2, 3)] {
        let params = GuidanceParams::default();
        let gains = ControlGains {
            h,
            ..ControlGains::default()
        };
        let grid = GridTables::new(&params, &gains, 0.05).unwrap();
        let y = random_state(seed, h);
        let mut pred = Prediction::default();
        pred.compute(&grid, &y);
        let v_star = Vector3::new(2.0, -1.5, 0.7);
        let psi_star = 1.3;
        let pos = ChainFilter::new(ChainKind::Position, h, params.tau_p).unwrap();
        let head = ChainFilter::new(ChainKind::Heading, h, params.tau_psi).unwrap();
        for k in (0..=grid.steps()).step_by(10) {
            let d = grid.delta[k];
            for ax in 0..3 {
                let y0: Vec<f64> = y.position.iter().map(|r| r[ax]).collect();
                let (yt, ydt) = integrate(&pos, &y0, v_star[ax], d);
                let rows = [
                    &pred.position,
                    &pred.velocity,
                    &pred.accel,
                    &pred.jerk,
                    &pred.snap,
                ];
                for (j, row) in rows.iter().enumerate() {
                    let expect = if j < h + 2 { yt[j] } else { ydt[h + 1] };
                    let got = row[k].free[ax] + row[k].gain * v_star[ax];
                    let scale = expect.abs().max(1.0);
                    assert!(
                        (got - expect).abs() < 1e-8 * scale,
                        "h={h} k={k} row {j} axis {ax}: {got} vs {expect}"
                    );
                }
            }
            let (yt, ydt) = integrate(&head, &y.heading, psi_star, d);
            let rows = [&pred.heading, &pred.heading_rate, &pred.heading_accel];
            for (j, row) in rows.iter().enumerate() {
                let expect = if j < h { yt[j] } else { ydt[h - 1] };
                let got = row[k].free + row[k].gain * psi_star;
                assert!(
                    (got - expect).abs() < 1e-8 * expect.abs().max(1.0),
                    "h={h} k={k} heading row {j}"
                );
            }
        }
        // G1 = g0·I3 rises from 0: no position gain at δ = 0⁺, the snap gain is τ_p^{−(h+1)}.
        assert_eq!(pred.position[0].gain, 0.0);
        assert_relative_eq!(
            pred.snap[0].gain,
            if h == 2 { params.tau_p.powi(-3) } else { 0.0 },
            epsilon = 1e-9
        );
    }
}

fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

#[test]
fn predicted_body_rates_equal_finite_differences_of_the_predicted_attitude() {
    // Given a cruising reference and a target pair, the thrust test's ω̂ and ω̂̇ (75) at grid
    // points equal central differences (ε = 1e-5 s) of D̂(δ) = D(φ̂, θ̂, ψ̂) built from the
    // filter's exact state at δ ± ε (eqs 25–27 on n̂ = (â + g e3)/‖·‖). Tolerance 1e-6 on ω̂:
    // truncation ε²·|d³D| ≲ 1e-8, roundoff 1e-16/ε = 1e-11.
    let params = GuidanceParams::default();
    let vehicle = Vehicle::quad_x();
    let grid = GridTables::new(&params, &ControlGains::default(), 0.05).unwrap();
    let mut y = random_state(7, 2);
    y.position[2] *= 0.5;
    let mut pred = Prediction::default();
    pred.compute(&grid, &y);
    let tables = ThrustTables::new(&vehicle, &params, &ControlGains::default());
    let v = Vector3::new(1.5, 0.5, -0.3);
    let psi_star = 0.8;
    let steps: Vec<_> = (0..=grid.steps())
        .map(|k| velocity_step(&tables, &pred, &v, k).unwrap())
        .collect();
    let hs: Vec<_> = (0..=grid.steps())
        .map(|k| heading_step(&pred, psi_star, k))
        .collect();
    let pos = ChainFilter::new(ChainKind::Position, 2, params.tau_p).unwrap();
    let head = ChainFilter::new(ChainKind::Heading, 2, params.tau_psi).unwrap();
    let attitude = |d: f64| -> Matrix3<f64> {
        let tr = pos.transition(d);
        let n = tr.n;
        let mut a = Vector3::zeros();
        for (j, r) in y.position.iter().enumerate() {
            a += r * tr.phi[2 * n + j];
        }
        a += v * tr.gamma[2] + Vector3::new(0.0, 0.0, ControlGains::default().gravity);
        let nn = a.normalize();
        let th = head.transition(d);
        let psi = th.phi[0] * y.heading[0] + th.phi[1] * y.heading[1] + th.gamma[0] * psi_star;
        Euler123 {
            phi: -(nn.y / nn.z).atan(),
            theta: nn.x.asin(),
            psi,
        }
        .to_dcm()
    };
    let omega_at = |d: f64, e: f64| {
        let dd = (attitude(d + e) - attitude(d - e)) / (2.0 * e);
        vee(&(-dd * attitude(d).transpose()))
    };
    let e = 1e-5;
    for k in (1..=grid.steps()).step_by(7) {
        let d = grid.delta[k];
        let (omega, omega_dot) = steps[k]
            .parts
            .body_rates(hs[k].psi, hs[k].rate, hs[k].accel);
        assert_relative_eq!(omega, omega_at(d, e), epsilon = 1e-6);
        let fd_dot = (omega_at(d + 1e-4, e) - omega_at(d - 1e-4, e)) / 2e-4;
        // Outer difference over ±0.1 ms: truncation (1e-4)²/6·|ω⃛| with |ω⃛| ≲ 1e3 rad/s⁴
        // here (ψ̂'' reaches 43 rad/s²) is 2e-6; roundoff 1e-11/1e-4 = 1e-7.
        assert_relative_eq!(omega_dot, fd_dot, epsilon = 1e-5);
        assert_relative_eq!(
            steps[k].thrust / vehicle.mass(),
            (pred.accel[k].free
                + pred.accel[k].gain * v
                + Vector3::new(0.0, 0.0, ControlGains::default().gravity))
            .norm(),
            epsilon = 1e-12
        );
    }
}

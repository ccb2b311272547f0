//! The controller's parts (paper §3): gain condition (24), attitude command generator with its
//! analytic rates, K3 schedule (43), initial commands (38)/(42), and the attitude law (23)
//! tracking an analytic command under the bounded disturbance torque of Assumption 3.

use std::sync::Arc;

use approx::assert_relative_eq;
use ccoguide::control::attitude::AttitudeController;
use ccoguide::control::command::{AttitudeCommand, ForceCommand, HeadingCommand, attitude_command};
use ccoguide::control::position::k3_schedule;
use ccoguide::control::{ControlParams, Controller, ReferenceSignals, initial_reference};
use ccoguide::math::filter::ReferenceFilters;
use ccoguide::math::so3::{
    Euler123, body_rates_from_euler_rates, body_rates_from_euler_rates_dot, rotation_angle,
};
use ccoguide::model::disturbance::Sinusoidal;
use ccoguide::model::plant::{Plant, PlantState};
use ccoguide::model::vehicle::Vehicle;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

#[test]
fn gain_condition_24_is_checked_at_construction() {
    let v = Vehicle::quad_x();
    let law = |k1: [f64; 3]| {
        AttitudeController::new(
            Vector3::from(k1),
            Vector3::repeat(5.0),
            Vector3::repeat(0.005),
            *v.inertia_b(),
            *v.inertia_inv_b(),
        )
    };
    // Table 1's K1 holds (24) with β = √2 · min(K1 − ½|J⁻¹| τ_max) = √2 (0.25 − 0.005/0.06).
    let ok = law([0.5, 0.5, 0.25]).unwrap();
    assert_relative_eq!(
        ok.beta(),
        2f64.sqrt() * (0.25 - 0.005 / 0.06),
        epsilon = 1e-12
    );
    // ½ J_xx⁻¹ τ_max = 0.1667 > 0.1: rejected, naming the entry and the bound.
    let e = law([0.1, 0.5, 0.25]).unwrap_err().to_string();
    assert!(e.contains("k1[0]") && e.contains("0.166667"), "{e}");
}

/// A smooth force command: f = m (g e3 + a(t)) with a(t) analytic, and its derivatives.
fn force_at(t: f64) -> ForceCommand {
    let a = |t: f64| {
        Vector3::new(
            3.0 * (1.3 * t).sin(),
            -2.0 * (0.7 * t + 0.4).cos(),
            1.5 * (2.1 * t).sin(),
        )
    };
    let j = |t: f64| {
        Vector3::new(
            3.9 * (1.3 * t).cos(),
            1.4 * (0.7 * t + 0.4).sin(),
            3.15 * (2.1 * t).cos(),
        )
    };
    let s = |t: f64| {
        Vector3::new(
            -5.07 * (1.3 * t).sin(),
            0.98 * (0.7 * t + 0.4).cos(),
            -6.615 * (2.1 * t).sin(),
        )
    };
    ForceCommand {
        f_r: 1.2 * (Vector3::new(0.0, 0.0, 9.81) + a(t)),
        f_dot_r: 1.2 * j(t),
        f_ddot_r: 1.2 * s(t),
    }
}

fn heading_at(t: f64) -> HeadingCommand {
    HeadingCommand {
        psi: 0.8 * (0.9 * t).sin() + 0.3,
        psi_dot: 0.72 * (0.9 * t).cos(),
        psi_ddot: -0.648 * (0.9 * t).sin(),
    }
}

#[test]
fn attitude_command_rates_are_the_derivatives_of_the_commanded_attitude() {
    // Given smooth force and heading commands, the analytic ω̄ of the generator satisfies
    // eq. (1) for D̄(t) differenced centrally, and the analytic ω̄̇ is the derivative of ω̄.
    // Central differences with δ = 1e-5 s: truncation ~δ²·|third derivative| ≈ 1e-9, roundoff
    // ~1e-16/δ = 1e-11. Tolerance 1e-7 (rad/s and rad/s²).
    let d = 1e-5;
    for k in 0..200 {
        let t = 0.05 * k as f64;
        let c = attitude_command(&force_at(t), &heading_at(t)).unwrap();
        let cp = attitude_command(&force_at(t + d), &heading_at(t + d)).unwrap();
        let cm = attitude_command(&force_at(t - d), &heading_at(t - d)).unwrap();
        // (25)–(27): D̄'s third row is n̄ᵀ and its heading is ψ̄.
        assert_relative_eq!(c.d_br.transpose() * Vector3::z(), c.n_r, epsilon = 1e-14);
        assert_relative_eq!(
            Euler123::from_dcm(&c.d_br).psi,
            heading_at(t).psi,
            epsilon = 1e-14
        );
        let d_dot = (cp.d_br - cm.d_br) / (2.0 * d);
        let omega_fd = vee(&(-d_dot * c.d_br.transpose()));
        assert_relative_eq!(c.omega_b, omega_fd, epsilon = 1e-7);
        let omega_dot_fd = (cp.omega_b - cm.omega_b) / (2.0 * d);
        assert_relative_eq!(c.omega_dot_b, omega_dot_fd, epsilon = 1e-7);
    }
}

#[test]
fn k3_schedule_is_smooth_and_reaches_its_final_value() {
    // Eq. (43) for h = 2, 3: K3(0) = 0, K3(t ≥ t_s) = K̄3, and the returned derivatives match
    // central differences (δ = 1e-6 s, tolerance 1e-5 relative to K̄3/t_s^k).
    let k3 = Vector3::new(10.0, 8.0, 6.0);
    let ts = 0.2;
    for h in 2..=3 {
        let (k0, _, _) = k3_schedule(&k3, ts, h, 0.0);
        assert_relative_eq!(k0, Vector3::zeros(), epsilon = 1e-15);
        let (kf, kf1, kf2) = k3_schedule(&k3, ts, h, ts + 0.1);
        assert_eq!((kf, kf1, kf2), (k3, Vector3::zeros(), Vector3::zeros()));
        let d = 1e-6;
        for i in 1..40 {
            let t = ts * i as f64 / 40.0;
            let (_, k1, k2) = k3_schedule(&k3, ts, h, t);
            let fd1 =
                (k3_schedule(&k3, ts, h, t + d).0 - k3_schedule(&k3, ts, h, t - d).0) / (2.0 * d);
            let fd2 =
                (k3_schedule(&k3, ts, h, t + d).1 - k3_schedule(&k3, ts, h, t - d).1) / (2.0 * d);
            assert!((k1 - fd1).norm() < 1e-5 * 10.0 / ts, "h={h} t={t}");
            assert!((k2 - fd2).norm() < 1e-5 * 10.0 / (ts * ts), "h={h} t={t}");
        }
        // First derivative continuous at t_s (Lipschitz, as Remark 2 needs).
        let (_, k1_before, _) = k3_schedule(&k3, ts, h, ts - 1e-9);
        assert!(k1_before.norm() < 1e-6);
    }
}

#[test]
fn initial_commands_put_the_attitude_loop_on_its_sliding_set() {
    // Given a vehicle that starts tilted, turning and moving (not at hover), when the filters
    // start from initial_reference (eqs 46, 48, 38 and the corrected 42) and the controller
    // evaluates its first command, then D̄(0) = D(0) and ω̄(0) = ω(0) (Assumption 2), so s(0) = 0.
    // Tolerance 1e-12: a handful of trigonometric round trips.
    let v = Vehicle::quad_x();
    let params = ControlParams::default();
    let x0 = PlantState {
        r_r: Vector3::new(1.0, -2.0, 3.0),
        v_r: Vector3::new(1.0, 0.5, -0.2),
        q_rb: UnitQuaternion::from_matrix(
            &Euler123 {
                phi: 0.1,
                theta: -0.05,
                psi: 0.3,
            }
            .to_dcm()
            .transpose(),
        ),
        omega_b: Vector3::new(0.2, -0.1, 0.3),
    };
    let thrust0 = 11.0;
    let reference = initial_reference(params.gains.h, &x0, v.mass(), params.gains.gravity, thrust0);
    let filters = ReferenceFilters::new(params.gains.h, 0.15, 0.2, 1e-3).unwrap();
    let mut c = Controller::new(params, v, 1e-3, 0.0, &x0, &reference).unwrap();
    let signals = ReferenceSignals::from_state(&filters, &reference, x0.v_r, reference.heading[0]);
    let out = c.command(0.0, &x0, &signals).unwrap();
    assert!(rotation_angle(&(x0.d_br() * out.command.d_br.transpose())) < 1e-12);
    assert_relative_eq!(out.command.omega_b, x0.omega_b, epsilon = 1e-12);
    assert_relative_eq!(out.command.thrust, thrust0, epsilon = 1e-12);
    assert!(out.attitude.s.norm() < 1e-12, "s(0) = {}", out.attitude.s);
}

/// The attitude command of analytic Euler angles α(t) = α0 + A sin(w t) (ω̄ = W α̇ (75)).
fn euler_command(t: f64) -> AttitudeCommand {
    let amp = Vector3::new(0.3, -0.25, 0.8);
    let w = Vector3::new(1.1, 0.9, 0.6);
    let alpha = amp.zip_map(&w, |a, w| a * (w * t).sin());
    let alpha_dot = amp.zip_zip_map(&w, &Vector3::repeat(t), |a, w, t| a * w * (w * t).cos());
    let alpha_ddot = amp.zip_zip_map(&w, &Vector3::repeat(t), |a, w, t| {
        -a * w * w * (w * t).sin()
    });
    let e = Euler123 {
        phi: alpha.x,
        theta: alpha.y,
        psi: alpha.z,
    };
    let wm = body_rates_from_euler_rates(e.theta, e.psi);
    let wd = body_rates_from_euler_rates_dot(e.theta, e.psi, alpha_dot.y, alpha_dot.z);
    let d_br = e.to_dcm();
    AttitudeCommand {
        thrust: 9.81,
        n_r: d_br.transpose() * Vector3::z(),
        euler: e,
        d_br,
        omega_b: wm * alpha_dot,
        omega_dot_b: wd * alpha_dot + wm * alpha_ddot,
    }
}

#[test]
fn attitude_law_tracks_an_analytic_command_under_the_bounded_disturbance() {
    // Given the plant started on the command (Assumption 2) and the disturbance torque at its
    // bound τ_max (the paper's 0.005 [1, −1, −1] sin(0.5 t) N·m), when the attitude law (23)
    // runs at 1 kHz for 20 s with the torque held over each step (the command's ω̄̇ taken at the
    // middle of the step, as the controller does), then the attitude error stays below 1e-3 rad
    // and |s| below 0.02 (the bounds for the full loop). The discrete switching leaves
    // |s| ~ K1 δ = 5e-4.
    let v = Vehicle::quad_x();
    let p = ControlParams::default();
    let law = AttitudeController::from_params(&p, &v).unwrap();
    let plant = Plant::new(v, 9.81, Arc::new(Sinusoidal::paper()), false);
    let c0 = euler_command(0.0);
    let mut x = PlantState {
        r_r: Vector3::zeros(),
        v_r: Vector3::zeros(),
        q_rb: UnitQuaternion::from_matrix(&c0.d_br.transpose()),
        omega_b: c0.omega_b,
    };
    let dt = 1e-3;
    let (mut max_err, mut max_s): (f64, f64) = (0.0, 0.0);
    for k in 0..20_000 {
        let t = k as f64 * dt;
        let mut cmd = euler_command(t);
        cmd.omega_dot_b = euler_command(t + 0.5 * dt).omega_dot_b;
        let out = law.torque(&x.d_br(), &x.omega_b, &cmd);
        max_err = max_err.max(rotation_angle(&(x.d_br() * cmd.d_br.transpose())));
        max_s = max_s.max(out.s.norm());
        x = plant.step_wrench(t, &x, 9.81, &out.torque_b, dt);
    }
    assert!(max_err < 1e-3, "attitude error {max_err}");
    assert!(max_s < 0.02, "|s| {max_s}");
}

#[test]
fn attitude_law_drives_s_at_the_switching_rate_away_from_the_sliding_set() {
    // Given the vehicle 0.4 rad off its command with a rate error (far from s = 0), and no
    // disturbance, one plant step of δ = 1 µs under the torque of (23) changes s at the rate
    // eq. (22) with (23) predicts: ṡ = −K1 sign(s). Tolerance 1e-3 per component: the step's
    // own truncation (δ·s̈ ~ 1e-6 · 1e2) is far below it, while dropping a term of (16), (17)
    // or (20) changes ṡ by 0.09 or more.
    let v = Vehicle::quad_x();
    let p = ControlParams::default();
    let law = AttitudeController::from_params(&p, &v).unwrap();
    let plant = Plant::new(
        v,
        9.81,
        Arc::new(ccoguide::model::disturbance::NoDisturbance),
        false,
    );
    let t = 0.7;
    let c0 = euler_command(t);
    let off = UnitQuaternion::from_scaled_axis(Vector3::new(0.25, -0.2, 0.25));
    let x = PlantState {
        r_r: Vector3::zeros(),
        v_r: Vector3::zeros(),
        q_rb: UnitQuaternion::from_matrix(&c0.d_br.transpose()) * off,
        omega_b: c0.omega_b + Vector3::new(0.3, -0.5, 0.2),
    };
    let d = 1e-6;
    let out0 = law.torque(&x.d_br(), &x.omega_b, &c0);
    assert!(
        out0.s.norm() > 0.1,
        "far from the sliding set: {}",
        out0.s.norm()
    );
    let x1 = plant.step_wrench(t, &x, 9.81, &out0.torque_b, d);
    let out1 = law.torque(&x1.d_br(), &x1.omega_b, &euler_command(t + d));
    let s_dot = (out1.s - out0.s) / d;
    let expect = -Vector3::from(p.gains.k1).component_mul(&out0.s.map(f64::signum));
    assert_relative_eq!(s_dot, expect, epsilon = 1e-3);
}

#[test]
fn force_command_derivatives_match_finite_differences_along_the_loop() {
    // Given the loop closed at 100 kHz without disturbance, starting with a velocity error
    // during the K3 ramp (t < t_s, where K3' and K3'' act), the f̄' and f̄'' the position law
    // computes match central differences of its own f̄ and f̄' over the run. Tolerance 0.5% of
    // the signal's range: the zero-order hold makes the loop lag the analytic rates by half a
    // step (δ = 10 µs); a missing term of the chain (e.g. the 2 of 2 K3' ṽ') errs by far more.
    let v = Vehicle::quad_x();
    let p = ControlParams::default();
    let dt = 1e-5;
    let mut x = PlantState::at_rest(Vector3::zeros(), 0.0);
    let reference = initial_reference(
        p.gains.h,
        &x,
        v.mass(),
        p.gains.gravity,
        v.mass() * p.gains.gravity,
    );
    x.v_r = Vector3::new(0.5, -0.3, 0.2);
    let filters = ReferenceFilters::new(p.gains.h, 0.15, 0.2, dt).unwrap();
    let plant = Plant::new(
        v.clone(),
        p.gains.gravity,
        Arc::new(ccoguide::model::disturbance::NoDisturbance),
        false,
    );
    let mut c = Controller::new(p, v, dt, 0.0, &x, &reference).unwrap();
    let signals = ReferenceSignals::from_state(&filters, &reference, Vector3::zeros(), 0.0);
    let mut f = Vec::new();
    let mut scratch = Vec::new();
    for k in 0..20_000 {
        let t = k as f64 * dt;
        let out = c.command(t, &x, &signals).unwrap();
        f.push(out.position.force);
        let (next, applied) = plant.step(t, &x, c.rotor_commands(), dt, &mut scratch);
        c.applied(applied.thrust);
        x = next;
    }
    let range = |g: &dyn Fn(&ForceCommand) -> Vector3<f64>| {
        f.iter().map(|c| g(c).norm()).fold(0.0, f64::max)
    };
    let (r1, r2) = (range(&|c| c.f_dot_r), range(&|c| c.f_ddot_r));
    assert!(
        r1 > 1.0 && r2 > 10.0,
        "a real transient: {r1} N/s, {r2} N/s²"
    );
    // f' against the central difference of f at every step.
    for k in 1..f.len() - 1 {
        let fd1 = (f[k + 1].f_r - f[k - 1].f_r) / (2.0 * dt);
        assert!(
            (fd1 - f[k].f_dot_r).norm() < 5e-3 * r1,
            "k={k}: f' {} vs {}",
            f[k].f_dot_r,
            fd1
        );
    }
    // f'' against f' over 1 ms windows (∫ f'' = Δf'): f' carries the observer's step-to-step
    // chatter (ż₁ = w₁ switches; f̂_d'' is taken as 0 for h = 2), which a window averages out.
    let w = 100;
    for k in (w..f.len() - w).step_by(w) {
        let integral: Vector3<f64> = f[k - w..k + w].iter().map(|c| c.f_ddot_r * dt).sum();
        let delta = f[k + w].f_dot_r - f[k - w].f_dot_r;
        let scale = r2 * 2.0 * w as f64 * dt;
        assert!(
            (integral - delta).norm() < 5e-3 * scale,
            "k={k}: ∫f'' {integral} vs Δf' {delta}"
        );
    }
}

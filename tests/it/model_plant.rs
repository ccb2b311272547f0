//! The 6-DOF plant, eqs (1), (4)–(8), against exact solutions.

use std::sync::Arc;

use approx::assert_relative_eq;
use ccoguide::model::disturbance::{NoDisturbance, Sinusoidal};
use ccoguide::model::plant::{Plant, PlantState};
use ccoguide::model::vehicle::{Inertia, Vehicle};
use nalgebra::{UnitQuaternion, Vector3};

const G: f64 = 9.81;

fn asymmetric_vehicle() -> Vehicle {
    let mut p = Vehicle::quad_x_params();
    p.inertia = Inertia::Diagonal([0.01, 0.02, 0.03]);
    Vehicle::new(&p).unwrap()
}

fn plant(vehicle: Vehicle) -> Plant {
    Plant::new(vehicle, G, Arc::new(NoDisturbance), false)
}

#[test]
fn torque_free_rigid_body_conserves_energy_and_angular_momentum() {
    // Given an asymmetric body tumbling near its intermediate axis (the hardest case: the
    // motion is far from a steady spin) with no torque, when integrated for 10 s at 1 kHz, then
    // the kinetic energy ½ωᵀJω and the reference-frame angular momentum D^{r/b} J ω drift by at
    // most 1e-9 relative. RK4's local error is ~(|ω|δ)^5 = (3e-3)^5 ≈ 2e-13 per step.
    let v = asymmetric_vehicle();
    let j = *v.inertia_b();
    let p = plant(v);
    let mut x = PlantState {
        r_r: Vector3::zeros(),
        v_r: Vector3::zeros(),
        q_rb: UnitQuaternion::from_euler_angles(0.3, -0.2, 0.7),
        omega_b: Vector3::new(0.4, 2.5, -0.6),
    };
    let energy = |x: &PlantState| 0.5 * x.omega_b.dot(&(j * x.omega_b));
    let momentum = |x: &PlantState| x.q_rb * (j * x.omega_b);
    let (e0, h0) = (energy(&x), momentum(&x));
    let dt = 1e-3;
    for k in 0..10_000 {
        x = p.step_wrench(k as f64 * dt, &x, 0.0, &Vector3::zeros(), dt);
    }
    assert!(
        ((energy(&x) - e0) / e0).abs() <= 1e-9,
        "energy drift {}",
        (energy(&x) - e0) / e0
    );
    assert!(
        (momentum(&x) - h0).norm() / h0.norm() <= 1e-9,
        "momentum drift {}",
        (momentum(&x) - h0).norm() / h0.norm()
    );
    // And the motion was not trivial: ω changed by more than half its size.
    assert!((x.omega_b - Vector3::new(0.4, 2.5, -0.6)).norm() > 1.0);
    // The quaternion stays unit (renormalized every step).
    assert_relative_eq!(x.q_rb.quaternion().norm(), 1.0, epsilon = 1e-15);
}

#[test]
fn hover_at_mg_without_disturbance_stays_put() {
    // Given level attitude at rest and equal rotor thrusts summing to m g, the state does not
    // change. Tolerance 1e-12 m after 10 s: the velocity integrates a residual of m g − Σ f_i in
    // floating point, ~1e-16 m/s² per step.
    let v = Vehicle::quad_x();
    let mg = v.mass() * G;
    let p = plant(v);
    let x0 = PlantState::at_rest(Vector3::new(1.0, 2.0, 3.0), 0.4);
    let mut x = x0;
    let mut scratch = Vec::new();
    for k in 0..10_000 {
        x = p
            .step(k as f64 * 1e-3, &x, &[mg / 4.0; 4], 1e-3, &mut scratch)
            .0;
    }
    assert_relative_eq!(x.r_r, x0.r_r, epsilon = 1e-12);
    assert_relative_eq!(x.v_r, Vector3::zeros(), epsilon = 1e-12);
    assert_relative_eq!(x.omega_b, Vector3::zeros(), epsilon = 1e-15);
    assert!(x.q_rb.angle_to(&x0.q_rb) < 1e-15);
}

#[test]
fn free_fall_and_constant_thrust_are_integrated_exactly() {
    // Without rotation the translational dynamics are polynomial in t (degree 2), which RK4
    // integrates exactly: z(t) = z0 + ½(f/m − g) t². Tolerance 1e-9 m over 3 s (roundoff of
    // 3000 steps).
    let v = Vehicle::quad_x();
    let p = plant(v);
    let mut x = PlantState::at_rest(Vector3::zeros(), 0.0);
    let thrust = 12.0;
    for k in 0..3000 {
        x = p.step_wrench(k as f64 * 1e-3, &x, thrust, &Vector3::zeros(), 1e-3);
    }
    let t: f64 = 3.0;
    assert_relative_eq!(x.r_r.z, 0.5 * (thrust - G) * t * t, epsilon = 1e-9);
    assert_relative_eq!(x.v_r.z, (thrust - G) * t, epsilon = 1e-9);
}

#[test]
fn constant_yaw_torque_spins_up_as_predicted() {
    // A constant torque about z_b on a level body at rest: ψ(t) = ½ (τ/J_zz) t², the heading of
    // D^{b/r} (eq. 25). Tolerance 1e-10 rad: RK4 is exact for the rate and the quaternion
    // kinematics about a fixed axis to O(δ⁴).
    let v = Vehicle::quad_x();
    let jzz = v.inertia_b()[(2, 2)];
    let p = plant(v);
    let mut x = PlantState::at_rest(Vector3::zeros(), 0.0);
    let tau = 0.003;
    for k in 0..2000 {
        x = p.step_wrench(k as f64 * 1e-3, &x, G, &Vector3::new(0.0, 0.0, tau), 1e-3);
    }
    let psi = ccoguide::math::so3::Euler123::from_dcm(&x.d_br()).psi;
    assert_relative_eq!(psi, 0.5 * tau / jzz * 4.0, epsilon = 1e-10);
}

#[test]
fn saturation_clips_rotor_commands_and_reports_them() {
    let v = Vehicle::quad_x();
    let p = Plant::new(v.clone(), G, Arc::new(Sinusoidal::paper()), true);
    let x = PlantState::at_rest(Vector3::zeros(), 0.0);
    let mut scratch = Vec::new();
    let (_, applied) = p.step(0.0, &x, &[6.0, 2.0, 2.0, 2.0], 1e-3, &mut scratch);
    assert!(!applied.in_bounds);
    assert_relative_eq!(applied.thrust, 4.0 + 6.0, epsilon = 1e-12);
    let free = Plant::new(v, G, Arc::new(Sinusoidal::paper()), false);
    let (_, applied) = free.step(0.0, &x, &[6.0, 2.0, 2.0, 2.0], 1e-3, &mut scratch);
    assert!(!applied.in_bounds);
    assert_relative_eq!(applied.thrust, 12.0, epsilon = 1e-12);
}

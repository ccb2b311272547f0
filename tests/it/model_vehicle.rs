//! Vehicle model and allocation, eqs (8) and (44).

use crate::common;

use approx::assert_relative_eq;
use ccoguide::model::vehicle::{Inertia, PerRotor, Vehicle, VehicleParams};
use nalgebra::{DMatrix, Vector3};

fn hexarotor() -> VehicleParams {
    common::multirotor(6)
}

#[test]
fn quad_x_allocation_follows_the_geometry() {
    // Rotor 1 at 45° from x_b (x = y = l/√2) spins + : column (1, y, −x, c).
    let v = Vehicle::quad_x();
    let g = v.allocation();
    let a = 0.25 / 2f64.sqrt();
    // Tolerance 1e-15: products of cos/sin of 45° with 0.25.
    assert_relative_eq!(g[(0, 0)], 1.0);
    assert_relative_eq!(g[(1, 0)], a, epsilon = 1e-15);
    assert_relative_eq!(g[(2, 0)], -a, epsilon = 1e-15);
    assert_relative_eq!(g[(3, 0)], 0.024);
    assert_relative_eq!(g[(3, 1)], -0.024);
    // Equal thrusts: no torque (the layout is balanced).
    let (f, tau) = v.wrench(&[2.0; 4]);
    assert_relative_eq!(f, 8.0);
    assert_relative_eq!(tau, Vector3::zeros(), epsilon = 1e-15);
}

#[test]
fn allocation_inverse_is_exact() {
    // Γ Γ⁻¹ = I (n_r = 4) and Γ Γ⁺ = I (n_r = 6). Tolerance 1e-12: inverses of matrices with
    // entries between 0.02 and 1 (condition number ≈ 60 for quad-x).
    let quad = Vehicle::quad_x();
    assert_relative_eq!(
        quad.allocation() * quad.allocation_inv(),
        DMatrix::identity(4, 4),
        epsilon = 1e-12
    );
    assert_relative_eq!(
        quad.allocation_inv() * quad.allocation(),
        DMatrix::identity(4, 4),
        epsilon = 1e-12
    );
    let hex = Vehicle::new(&hexarotor()).unwrap();
    assert_relative_eq!(
        hex.allocation() * hex.allocation_inv(),
        DMatrix::identity(4, 4),
        epsilon = 1e-12
    );
}

#[test]
fn allocation_round_trip() {
    // Given random (f, τ), when allocated by (44) and summed back by (8), then (f, τ) returns;
    // for n_r > 4 the least-norm solution is orthogonal to Γ's null space. Tolerance 1e-12.
    let mut rng = common::rng(11);
    for params in [Vehicle::quad_x_params(), hexarotor()] {
        let v = Vehicle::new(&params).unwrap();
        let mut rotor = vec![0.0; v.rotor_count()];
        for _ in 0..500 {
            let f = common::uniform(&mut rng, 0.0, 30.0);
            let tau = common::vector(&mut rng, 1.0);
            v.allocate(f, &tau, &mut rotor);
            let (f2, tau2) = v.wrench(&rotor);
            assert_relative_eq!(f2, f, epsilon = 1e-12);
            assert_relative_eq!(tau2, tau, epsilon = 1e-12);
        }
    }
}

#[test]
fn preset_json_round_trip() {
    for params in [Vehicle::quad_x_params(), hexarotor()] {
        let v = Vehicle::new(&params).unwrap();
        let json = serde_json::to_string(&v).unwrap();
        let back: Vehicle = serde_json::from_str(&json).unwrap();
        assert_eq!(back, v, "{json}");
    }
    let json = serde_json::to_value(Vehicle::quad_x()).unwrap();
    assert_eq!(json["mass"], 1.0);
    assert_eq!(json["inertia"], serde_json::json!([0.015, 0.015, 0.03]));
    assert_eq!(json["rotor_min"], 1.25);
    assert_eq!(json["allocation"].as_array().unwrap().len(), 4);
}

fn error_of(mut edit: impl FnMut(&mut VehicleParams)) -> String {
    let mut p = Vehicle::quad_x_params();
    edit(&mut p);
    Vehicle::new(&p).unwrap_err().to_string()
}

#[test]
fn invalid_parameters_name_the_field_and_the_allowed_range() {
    let e = error_of(|p| p.mass = -1.0);
    assert!(e.contains("mass") && e.contains("allowed"), "{e}");
    let e = error_of(|p| p.mass = f64::NAN);
    assert!(e.contains("mass"), "{e}");
    let e = error_of(|p| p.inertia = Inertia::Diagonal([0.015, -0.015, 0.03]));
    assert!(
        e.contains("inertia") && e.contains("positive definite"),
        "{e}"
    );
    let e = error_of(|p| {
        p.inertia = Inertia::Matrix([[0.1, 0.01, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]])
    });
    assert!(e.contains("symmetric"), "{e}");
    let e = error_of(|p| p.allocation.pop().map(|_| ()).unwrap());
    assert!(e.contains("allocation") && e.contains("expected 4"), "{e}");
    let e = error_of(|p| p.allocation[1] = vec![0.0; 4]);
    assert!(e.contains("allocation") && e.contains("rank"), "{e}");
    let e = error_of(|p| p.rotor_max = PerRotor::All(1.0));
    assert!(e.contains("rotor_max[0]") && e.contains("allowed"), "{e}");
    let e = error_of(|p| p.rotor_min = PerRotor::Each(vec![1.0; 3]));
    assert!(e.contains("rotor_min") && e.contains("expected 4"), "{e}");
    let e = error_of(|p| p.radius = 0.0);
    assert!(e.contains("radius"), "{e}");
    // Unknown JSON fields are rejected with their name.
    let mut json = serde_json::to_value(Vehicle::quad_x()).unwrap();
    json["wingspan"] = serde_json::json!(1.0);
    let e = serde_json::from_value::<Vehicle>(json)
        .unwrap_err()
        .to_string();
    assert!(e.contains("wingspan"), "{e}");
}

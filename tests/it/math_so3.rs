//! Exact fixtures for the attitude representations (paper §3.2, eqs (25)–(27), (39), (75)).

use crate::common;

use approx::assert_relative_eq;
use ccoguide::math::so3::{
    Euler123, body_rates_from_euler_rates, dcm_from_gibbs, euler_rates_from_body_rates,
    gibbs_from_dcm, rotation_angle, skew,
};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Random rotation matrices, seeded, with principal angle below `max_angle` (the Gibbs vector is
/// singular at a half-turn).
fn rotations(seed: u64, count: usize, max_angle: f64) -> Vec<Matrix3<f64>> {
    let mut rng = common::rng(seed);
    (0..count)
        .map(|_| {
            let axis = common::unit_vector(&mut rng);
            let angle = common::uniform(&mut rng, 0.0, max_angle);
            Rotation3::from_scaled_axis(axis * angle).into_inner()
        })
        .collect()
}

#[test]
fn gibbs_round_trip_is_exact_away_from_the_half_turn() {
    // Given 1000 random attitudes with angle < 0.9π, when converted to the Gibbs vector and
    // back, then the matrix is recovered. Tolerance 1e-12 per entry: |g| ≤ tan(0.45π) ≈ 6.3, so
    // the round trip loses about log10(1 + g²) ≈ 1.6 digits of the 1e-16 unit roundoff.
    for d in rotations(1, 1000, 0.9 * std::f64::consts::PI) {
        let g = gibbs_from_dcm(&d);
        assert_relative_eq!(dcm_from_gibbs(&g), d, epsilon = 1e-12);
        // The Gibbs vector is ε tan(ϑ/2) (§3.2).
        assert_relative_eq!(2.0 * g.norm().atan(), rotation_angle(&d), epsilon = 1e-12);
    }
}

#[test]
fn gibbs_matrix_is_a_rotation() {
    let mut rng = common::rng(2);
    for _ in 0..200 {
        let g = common::vector(&mut rng, 3.0);
        let d = dcm_from_gibbs(&g);
        // Tolerance 1e-13: orthonormality of a matrix built from sums of terms of order |g|².
        assert_relative_eq!(d * d.transpose(), Matrix3::identity(), epsilon = 1e-13);
        assert_relative_eq!(d.determinant(), 1.0, epsilon = 1e-13);
        assert_relative_eq!(gibbs_from_dcm(&d), g, epsilon = 1e-12, max_relative = 1e-12);
    }
}

#[test]
fn euler_round_trip_is_exact_away_from_gimbal_lock() {
    // Given random 1-2-3 angles with |θ| ≤ 80° (eq. 39 is singular at ±90°), the matrix of
    // eq. (25) returns them. Tolerance 1e-12 rad: asin/atan2 of entries known to 1e-16, with the
    // 1/cos θ ≤ 5.8 amplification near the limit.
    let mut rng = common::rng(3);
    let lim = 80f64.to_radians();
    for _ in 0..1000 {
        let e = Euler123 {
            phi: common::uniform(&mut rng, -3.1, 3.1),
            theta: common::uniform(&mut rng, -lim, lim),
            psi: common::uniform(&mut rng, -3.1, 3.1),
        };
        let d = e.to_dcm();
        assert_relative_eq!(d * d.transpose(), Matrix3::identity(), epsilon = 1e-14);
        let back = Euler123::from_dcm(&d);
        assert_relative_eq!(back.phi, e.phi, epsilon = 1e-12);
        assert_relative_eq!(back.theta, e.theta, epsilon = 1e-12);
        assert_relative_eq!(back.psi, e.psi, epsilon = 1e-12);
    }
}

#[test]
fn euler_matrix_third_row_is_the_thrust_axis() {
    // n_r = D^{r/b} e3 is the transpose of D's third row (after eq. 12), so (26)–(27) invert it.
    let e = Euler123 {
        phi: 0.2,
        theta: -0.3,
        psi: 0.9,
    };
    let d = e.to_dcm();
    let n = d.transpose() * Vector3::z();
    assert_relative_eq!(-(n.y / n.z).atan(), e.phi, epsilon = 1e-15);
    assert_relative_eq!(n.x.asin(), e.theta, epsilon = 1e-15);
}

#[test]
fn rates_matrices_39_and_75_are_inverse() {
    // Eq. (39)'s A_α times eq. (75)'s W is the identity. Tolerance 1e-12: entries up to
    // 1/cos(80°) ≈ 5.8 times entries of order 1.
    let mut rng = common::rng(4);
    let lim = 80f64.to_radians();
    for _ in 0..1000 {
        let theta = common::uniform(&mut rng, -lim, lim);
        let psi = common::uniform(&mut rng, -3.1, 3.1);
        let a = euler_rates_from_body_rates(theta, psi);
        let w = body_rates_from_euler_rates(theta, psi);
        assert_relative_eq!(a * w, Matrix3::identity(), epsilon = 1e-12);
        assert_relative_eq!(w * a, Matrix3::identity(), epsilon = 1e-12);
    }
}

#[test]
fn body_rates_of_euler_rates_match_the_kinematics_of_eq_1() {
    // ω_b from (75) must satisfy eq. (1), Ḋ = −[ω×] D, with Ḋ from a central difference of
    // eq. (25). Tolerance 1e-8 rad/s: the difference's truncation error (δ²/6)·|d³D/dt³| with
    // δ = 1e-5 s is ~1e-10, and its roundoff ~1e-16/1e-5 = 1e-11.
    let mut rng = common::rng(5);
    for _ in 0..200 {
        let e = Euler123 {
            phi: common::uniform(&mut rng, -1.0, 1.0),
            theta: common::uniform(&mut rng, -1.0, 1.0),
            psi: common::uniform(&mut rng, -3.0, 3.0),
        };
        let rates = common::vector(&mut rng, 2.0);
        let at = |t: f64| {
            Euler123 {
                phi: e.phi + rates.x * t,
                theta: e.theta + rates.y * t,
                psi: e.psi + rates.z * t,
            }
            .to_dcm()
        };
        let dt = 1e-5;
        let d_dot = (at(dt) - at(-dt)) / (2.0 * dt);
        let omega_x = -d_dot * at(0.0).transpose();
        let omega = Vector3::new(omega_x[(2, 1)], omega_x[(0, 2)], omega_x[(1, 0)]);
        assert_relative_eq!(omega_x, skew(&omega), epsilon = 1e-8);
        assert_relative_eq!(
            body_rates_from_euler_rates(e.theta, e.psi) * rates,
            omega,
            epsilon = 1e-8
        );
    }
}

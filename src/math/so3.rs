//! Attitude representations on SO(3) (paper §1.1, §3.2 and the Euler-angle relations (25)–(27),
//! (39), (75)).
//!
//! Conventions, fixed once for the whole crate:
//! - `d_br` is the attitude matrix **D^{b/r}**: it maps reference-frame components to body-frame
//!   components, `a_b = d_br * a_r`. Its kinematics are eq. (1), `Ḋ = −[ω_b×] D`.
//! - Euler angles are the 1-2-3 sequence of eq. (25): `D = R3(ψ) R2(θ) R1(φ)` with the
//!   frame-rotation (passive) elementary matrices `R1`, `R2`, `R3` below.
//! - The Gibbs vector is `g = ε tan(ϑ/2)` of the principal axis/angle of a rotation matrix
//!   (Shuster's convention, as in §3.2).

use nalgebra::{Matrix3, Vector3};

/// 1-2-3 Euler angles (φ, θ, ψ) \[rad\] of an attitude matrix D^{b/r} (eq. 25).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Euler123 {
    /// Roll φ, first rotation about x \[rad\].
    pub phi: f64,
    /// Pitch θ, second rotation about the new y \[rad\].
    pub theta: f64,
    /// Heading ψ, third rotation about the new z \[rad\].
    pub psi: f64,
}

/// The skew-symmetric matrix `[v×]` with `[v×] a = v × a` (§1.1).
#[must_use]
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Elementary frame rotation about x by `a` \[rad\]: `R1(a)`.
#[must_use]
pub fn r1(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}

/// Elementary frame rotation about y by `a` \[rad\]: `R2(a)`.
#[must_use]
pub fn r2(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// Elementary frame rotation about z by `a` \[rad\]: `R3(a)`.
#[must_use]
pub fn r3(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

impl Euler123 {
    /// Eq. (25): the attitude matrix `D^{b/r} = R3(ψ) R2(θ) R1(φ)`.
    #[must_use]
    pub fn to_dcm(&self) -> Matrix3<f64> {
        let (sf, cf) = self.phi.sin_cos();
        let (st, ct) = self.theta.sin_cos();
        let (sp, cp) = self.psi.sin_cos();
        Matrix3::new(
            cp * ct,
            cp * st * sf + sp * cf,
            -cp * st * cf + sp * sf,
            -sp * ct,
            -sp * st * sf + cp * cf,
            sp * st * cf + cp * sf,
            st,
            -ct * sf,
            ct * cf,
        )
    }

    /// Inverse of eq. (25). The third row of D is `n_rᵀ = (sθ, −cθ sφ, cθ cφ)`, which gives
    /// eqs (26)–(27) for φ and θ; ψ follows from the first column. Valid for |θ| < π/2.
    #[must_use]
    pub fn from_dcm(d_br: &Matrix3<f64>) -> Self {
        Self {
            phi: (-d_br[(2, 1)]).atan2(d_br[(2, 2)]),
            theta: d_br[(2, 0)].clamp(-1.0, 1.0).asin(),
            psi: (-d_br[(1, 0)]).atan2(d_br[(0, 0)]),
        }
    }
}

/// Eq. (39): the matrix `A_α(α)` with `α̇ = A_α ω_b` for 1-2-3 Euler angles.
/// Singular at θ = ±π/2.
#[must_use]
pub fn euler_rates_from_body_rates(theta: f64, psi: f64) -> Matrix3<f64> {
    let (sp, cp) = psi.sin_cos();
    let ct = theta.cos();
    let tt = theta.tan();
    Matrix3::new(cp / ct, -sp / ct, 0.0, sp, cp, 0.0, -cp * tt, sp * tt, 1.0)
}

/// Eq. (75): the matrix `W(θ, ψ)` with `ω_b = W α̇`, i.e.
/// `ω_b = R3(ψ)·(cθ φ̇, θ̇, 0) + (0, 0, sθ φ̇ + ψ̇)`; the inverse of eq. (39)'s matrix.
#[must_use]
pub fn body_rates_from_euler_rates(theta: f64, psi: f64) -> Matrix3<f64> {
    let (sp, cp) = psi.sin_cos();
    let (st, ct) = theta.sin_cos();
    Matrix3::new(ct * cp, sp, 0.0, -sp * ct, cp, 0.0, st, 0.0, 1.0)
}

/// Time derivative of eq. (75)'s `W(θ, ψ)` along (θ̇, ψ̇); used for ω̇ = Ẇ α̇ + W α̈.
#[must_use]
pub fn body_rates_from_euler_rates_dot(
    theta: f64,
    psi: f64,
    theta_dot: f64,
    psi_dot: f64,
) -> Matrix3<f64> {
    let (sp, cp) = psi.sin_cos();
    let (st, ct) = theta.sin_cos();
    Matrix3::new(
        -st * theta_dot * cp - ct * sp * psi_dot,
        cp * psi_dot,
        0.0,
        -cp * psi_dot * ct + sp * st * theta_dot,
        -sp * psi_dot,
        0.0,
        ct * theta_dot,
        0.0,
        0.0,
    )
}

/// Gibbs vector of a rotation matrix (§3.2):
/// `g = (D23 − D32, D31 − D13, D12 − D21) / (1 + tr D)`. Singular at a half-turn (tr D = −1).
#[must_use]
pub fn gibbs_from_dcm(d: &Matrix3<f64>) -> Vector3<f64> {
    let den = 1.0 + d.trace();
    Vector3::new(
        d[(1, 2)] - d[(2, 1)],
        d[(2, 0)] - d[(0, 2)],
        d[(0, 1)] - d[(1, 0)],
    ) / den
}

/// Rotation matrix of a Gibbs vector (§3.2):
/// `D = ((1 − gᵀg) I + 2 g gᵀ − 2 [g×]) / (1 + gᵀg)`.
#[must_use]
pub fn dcm_from_gibbs(g: &Vector3<f64>) -> Matrix3<f64> {
    let gg = g.norm_squared();
    ((1.0 - gg) * Matrix3::identity() + 2.0 * g * g.transpose() - 2.0 * skew(g)) / (1.0 + gg)
}

/// Principal rotation angle ϑ ∈ [0, π] \[rad\] of a rotation matrix, computed as
/// `atan2(‖vee(D − Dᵀ)‖/2, (tr D − 1)/2)`, which stays accurate for small angles (where
/// `acos((tr D − 1)/2)` loses half the digits).
#[must_use]
pub fn rotation_angle(d: &Matrix3<f64>) -> f64 {
    let v = Vector3::new(
        d[(1, 2)] - d[(2, 1)],
        d[(2, 0)] - d[(0, 2)],
        d[(0, 1)] - d[(1, 0)],
    );
    (0.5 * v.norm()).atan2(0.5 * (d.trace() - 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn euler_matrix_is_the_product_of_elementary_rotations() {
        let e = Euler123 {
            phi: 0.3,
            theta: -0.4,
            psi: 1.1,
        };
        // Tolerance: 1e-15 per entry, a few roundings of products of sines and cosines.
        assert_relative_eq!(
            e.to_dcm(),
            r3(e.psi) * r2(e.theta) * r1(e.phi),
            epsilon = 1e-15
        );
    }

    #[test]
    fn skew_is_the_cross_product() {
        let a = Vector3::new(1.0, -2.0, 0.5);
        let b = Vector3::new(0.3, 0.7, -1.1);
        assert_relative_eq!(skew(&a) * b, a.cross(&b), epsilon = 1e-15);
    }
}

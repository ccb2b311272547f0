//! Integral sliding-mode attitude control law on the Gibbs vector of the attitude error
//! (paper §3.2, eqs (13)–(24)).
//!
//! With `x1 = g̃` (Gibbs vector of D̃ = D D̄ᵀ, eq. 13) and `x2 = ω̃ = ω − D̃ ω̄` (eq. 14):
//!
//! ```text
//! f1 = M(x1) x2,  M(x1) = ½ (x1 x1ᵀ + [x1×] + I)                      (16), (20)
//! f2 = J⁻¹ [J ω×] ω − D̃ ω̄̇ + [x2×] D̃ ω̄                              (17), (20)
//! s  = f1 + C x1                                                        (21)
//! ∂f1/∂x1 = ½ ((x1ᵀx2) I + x1 x2ᵀ − [x2×]),  ∂f1/∂x2 = M(x1)
//! u  = −Ξ⁻¹ (u0 + K1 sign s),  u0 = C f1 + ∂f1/∂x1 f1 + M f2,  Ξ = M J⁻¹      (23)
//! ```
//!
//! `Ξ⁻¹ = J M⁻¹` with the closed form `M⁻¹ = 2 (I − [x1×]) / (1 + x1ᵀx1)` (from
//! `[x1×]² = x1 x1ᵀ − (x1ᵀx1) I`). The gain condition (24) is checked at construction at the
//! sliding set's nominal point x1 = 0, where Ξ = ½ J⁻¹.

use nalgebra::{Matrix3, Vector3};

use super::command::AttitudeCommand;
use crate::error::ParamError;
use crate::math::so3::{gibbs_from_dcm, skew};

/// The attitude law (23) for one vehicle.
#[derive(Clone, Debug)]
pub struct AttitudeController {
    k1: Vector3<f64>,
    c: Vector3<f64>,
    inertia_b: Matrix3<f64>,
    inertia_inv_b: Matrix3<f64>,
    beta: f64,
}

/// What the attitude law computed at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeOutput {
    /// Torque command τ̄_b^c [N·m].
    pub torque_b: Vector3<f64>,
    /// Sliding variable s (21) [1/s].
    pub s: Vector3<f64>,
    /// Gibbs vector of the attitude error g̃.
    pub gibbs: Vector3<f64>,
    /// Angular velocity error ω̃ (14) [rad/s].
    pub omega_err_b: Vector3<f64>,
}

/// `sign` of the paper's notation (§1.1): 0 at 0.
fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl AttitudeController {
    /// Builds the law with diagonal gains `k1`, `c` for inertia `inertia_b`, checking eq. (24)
    /// `K1 1 ≥ |Ξ| τ^max + 1 β/√2` at x1 = 0 for some β > 0. The largest such β is kept.
    pub fn new(
        k1: Vector3<f64>,
        c: Vector3<f64>,
        tau_max: Vector3<f64>,
        inertia_b: Matrix3<f64>,
        inertia_inv_b: Matrix3<f64>,
    ) -> Result<Self, ParamError> {
        let xi_abs = (inertia_inv_b * 0.5).abs();
        let need = xi_abs * tau_max;
        let slack = k1 - need;
        let beta = std::f64::consts::SQRT_2 * slack.min();
        if beta <= 0.0 {
            let i = slack.imin();
            return Err(ParamError::OutOfRange {
                name: format!("k1[{i}]"),
                value: k1[i],
                allowed: format!(
                    "> {:.6} = (|Ξ| τ_max)[{i}] so that eq. (24) holds with β > 0",
                    need[i]
                ),
            });
        }
        Ok(Self {
            k1,
            c,
            inertia_b,
            inertia_inv_b,
            beta,
        })
    }

    /// The law with the gains of `p` (K1, C, τ^max) for `vehicle`'s inertia; see [`Self::new`].
    pub fn from_params(
        p: &super::params::ControlParams,
        vehicle: &crate::model::vehicle::Vehicle,
    ) -> Result<Self, ParamError> {
        Self::new(
            Vector3::from(p.gains.k1),
            Vector3::from(p.c),
            Vector3::from(p.tau_max),
            *vehicle.inertia_b(),
            *vehicle.inertia_inv_b(),
        )
    }

    /// The reaching-rate β of (24) the gains guarantee at x1 = 0 [1/s²].
    #[must_use]
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// Eq. (23): the torque command for measured attitude `d_br` and rate `omega_b` [rad/s]
    /// against the command `cmd` (with `omega_dot_b` possibly extrapolated by the caller).
    #[must_use]
    pub fn torque(
        &self,
        d_br: &Matrix3<f64>,
        omega_b: &Vector3<f64>,
        cmd: &AttitudeCommand,
    ) -> AttitudeOutput {
        let d_err = d_br * cmd.d_br.transpose(); // (13)
        let x1 = gibbs_from_dcm(&d_err);
        let d_err_wbar = d_err * cmd.omega_b;
        let x2 = omega_b - d_err_wbar; // (14)
        let x1x = skew(&x1);
        let m = 0.5 * (x1 * x1.transpose() + x1x + Matrix3::identity());
        let f1 = m * x2;
        let h_b = self.inertia_b * omega_b;
        let f2 = self.inertia_inv_b * h_b.cross(omega_b) - d_err * cmd.omega_dot_b
            + x2.cross(&d_err_wbar);
        let s = f1 + self.c.component_mul(&x1); // (21)
        let df1_dx1 = 0.5 * (x1.dot(&x2) * Matrix3::identity() + x1 * x2.transpose() - skew(&x2));
        let u0 = self.c.component_mul(&f1) + df1_dx1 * f1 + m * f2;
        let m_inv = (Matrix3::identity() - x1x) * (2.0 / (1.0 + x1.norm_squared()));
        let switching = Vector3::new(
            self.k1.x * sign(s.x),
            self.k1.y * sign(s.y),
            self.k1.z * sign(s.z),
        );
        let torque_b = -(self.inertia_b * (m_inv * (u0 + switching))); // (23)
        AttitudeOutput {
            torque_b,
            s,
            gibbs: x1,
            omega_err_b: x2,
        }
    }
}

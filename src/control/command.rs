//! Attitude command generator (paper §3.2, eqs (25)–(27)) with the command's angular velocity
//! ω̄ and angular acceleration ω̄̇ obtained **analytically**.
//!
//! The integral sliding mode only tracks exactly if ω̄ and ω̄̇ are the true derivatives of the
//! commanded attitude D̄. They are obtained by pushing the first two time derivatives of the
//! force command f̄_c through
//!
//! ```text
//! n̄ = f̄/F, F = ‖f̄‖:    Ḟ = n̄·f̄',  n̄' = (f̄' − n̄ Ḟ)/F,
//!                       F̈ = n̄'·f̄' + n̄·f̄'',  n̄'' = (f̄'' − 2 n̄' Ḟ − n̄ F̈)/F
//! θ̄ = asin n̄₁ (27):     θ̄' = n̄₁'/cθ̄,  θ̄'' = (n̄₁'' + sθ̄ θ̄'²)/cθ̄
//! φ̄ = atan2(−n̄₂, n̄₃) (26): φ̄' = (n̄₂n̄₃' − n̄₃n̄₂')/(n̄₂² + n̄₃²), φ̄'' by the quotient rule
//! ω̄ = W(θ̄, ψ̄) ᾱ' (75),   ω̄̇ = Ẇ ᾱ' + W ᾱ''
//! ```
//!
//! where `W` is eq. (75)'s matrix (with the z-row `ψ̄' + sθ̄ φ̄'`, SPEC §2). The derivatives of f̄_c
//! themselves come from the position law, see [`super::position`]. Finite differences of the
//! commanded angles are not used: they lag by half a step and amplify the steps of the
//! reference's highest derivative.

use nalgebra::{Matrix3, Vector3};

use crate::math::so3::Euler123;

/// A force command f̄_c \[N\] and its first two time derivatives, in the reference frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceCommand {
    /// f̄_c \[N\].
    pub f_r: Vector3<f64>,
    /// d/dt f̄_c [N/s].
    pub f_dot_r: Vector3<f64>,
    /// d²/dt² f̄_c [N/s²].
    pub f_ddot_r: Vector3<f64>,
}

/// The heading command ψ̄ \[rad\] and its first two derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingCommand {
    /// ψ̄ \[rad\].
    pub psi: f64,
    /// ψ̄' [rad/s].
    pub psi_dot: f64,
    /// ψ̄'' [rad/s²].
    pub psi_ddot: f64,
}

/// Output of the attitude command generator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeCommand {
    /// Commanded total thrust f̄ = ‖f̄_c‖ \[N\] (eq. 12).
    pub thrust: f64,
    /// n̄_r = f̄_c/‖f̄_c‖, the commanded body z axis in the reference frame.
    pub n_r: Vector3<f64>,
    /// Commanded Euler angles (φ̄, θ̄, ψ̄) \[rad\].
    pub euler: Euler123,
    /// D̄^{b/r} of eq. (25).
    pub d_br: Matrix3<f64>,
    /// ω̄_b^{b/r} [rad/s].
    pub omega_b: Vector3<f64>,
    /// d/dt ω̄_b^{b/r} [rad/s²].
    pub omega_dot_b: Vector3<f64>,
}

/// The heading-independent part of an attitude command: the thrust axis and the roll and pitch
/// commands of (26)–(27) with their first two derivatives, from a force (or specific force)
/// `f` and its derivatives. Shared by the controller's command generator and the guidance's
/// thrust test (which feeds it the predicted `â + g e3`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tilt {
    /// ‖f‖ (same unit as f).
    pub magnitude: f64,
    /// n = f/‖f‖.
    pub n: Vector3<f64>,
    /// φ of (26) \[rad\].
    pub phi: f64,
    /// θ of (27) \[rad\].
    pub theta: f64,
    /// (φ', θ') [rad/s].
    pub rates: [f64; 2],
    /// (φ'', θ'') [rad/s²].
    pub accels: [f64; 2],
}

/// The part of (75) and its derivative that does not depend on the heading:
/// `ω = R3(ψ)·(q, 0) + (0, 0, z + ψ')` with `q = (cθ φ', θ')`, `z = sθ φ'`, and
/// `ω' = R3(ψ)·(q' + ψ' (q_y, −q_x), 0) + (0, 0, z' + ψ'')` (from `dR3/dt = ψ' R3 S`,
/// `S = [[0, 1], [−1, 0]]` in the x–y block).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateParts {
    /// q = (cθ φ', θ') [rad/s].
    pub q: [f64; 2],
    /// q' [rad/s²].
    pub q_dot: [f64; 2],
    /// z = sθ φ' [rad/s].
    pub z: f64,
    /// z' [rad/s²].
    pub z_dot: f64,
}

impl Tilt {
    /// (26)–(27) and their derivatives from `f`, `f'`, `f''` (module docs). Requires ‖f‖ > 0 and
    /// |θ| < π/2.
    #[must_use]
    #[inline]
    pub fn from_force(f: &Vector3<f64>, fd: &Vector3<f64>, fdd: &Vector3<f64>) -> Self {
        let big_f = f.norm();
        let n = f / big_f;
        let big_f_dot = n.dot(fd);
        let n_dot = (fd - n * big_f_dot) / big_f;
        let big_f_ddot = n_dot.dot(fd) + n.dot(fdd);
        let n_ddot = (fdd - 2.0 * n_dot * big_f_dot - n * big_f_ddot) / big_f;

        // (27) and its derivatives.
        let theta = n.x.clamp(-1.0, 1.0).asin();
        let (st, ct) = theta.sin_cos();
        let theta_dot = n_dot.x / ct;
        let theta_ddot = (n_ddot.x + st * theta_dot * theta_dot) / ct;
        // (26) and its derivatives.
        let phi = (-n.y).atan2(n.z);
        let den = n.y * n.y + n.z * n.z;
        let num = n.y * n_dot.z - n.z * n_dot.y;
        let phi_dot = num / den;
        let num_dot = n.y * n_ddot.z - n.z * n_ddot.y;
        let den_dot = 2.0 * (n.y * n_dot.y + n.z * n_dot.z);
        let phi_ddot = (num_dot - phi_dot * den_dot) / den;
        Self {
            magnitude: big_f,
            n,
            phi,
            theta,
            rates: [phi_dot, theta_dot],
            accels: [phi_ddot, theta_ddot],
        }
    }

    /// The heading-independent parts of ω and ω' (eq. 75).
    #[must_use]
    #[inline]
    pub fn rate_parts(&self) -> RateParts {
        let (st, ct) = self.theta.sin_cos();
        let [phi_dot, theta_dot] = self.rates;
        let [phi_ddot, theta_ddot] = self.accels;
        RateParts {
            q: [ct * phi_dot, theta_dot],
            q_dot: [-st * theta_dot * phi_dot + ct * phi_ddot, theta_ddot],
            z: st * phi_dot,
            z_dot: ct * theta_dot * phi_dot + st * phi_ddot,
        }
    }
}

impl RateParts {
    /// Eq. (75) and its derivative for heading ψ \[rad\] with rates ψ', ψ'':
    /// returns (ω_b [rad/s], ω_b' [rad/s²]).
    #[must_use]
    #[inline]
    pub fn body_rates(
        &self,
        psi: f64,
        psi_dot: f64,
        psi_ddot: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (sp, cp) = psi.sin_cos();
        self.body_rates_cs(cp, sp, psi_dot, psi_ddot)
    }

    /// [`Self::body_rates`] with cos ψ and sin ψ given (the thrust test precomputes them per
    /// heading and grid step).
    #[must_use]
    #[inline]
    pub fn body_rates_cs(
        &self,
        cp: f64,
        sp: f64,
        psi_dot: f64,
        psi_ddot: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let [qx, qy] = self.q;
        let omega = Vector3::new(cp * qx + sp * qy, -sp * qx + cp * qy, self.z + psi_dot);
        let ux = self.q_dot[0] + psi_dot * qy;
        let uy = self.q_dot[1] - psi_dot * qx;
        let omega_dot = Vector3::new(cp * ux + sp * uy, -sp * ux + cp * uy, self.z_dot + psi_ddot);
        (omega, omega_dot)
    }
}

/// Why no attitude command exists for a force command.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// The force command vanishes or points down (‖f̄‖ below 1e-6 N or f̄·e3 ≤ 0): the 1-2-3
    /// command generator (26) is singular there, and an upside-down command is not flyable.
    #[error("force command {f:?} N has no upright thrust axis")]
    NoUprightAxis {
        /// The force command \[N\].
        f: [f64; 3],
    },
    /// The pitch command reaches the 1-2-3 singularity (|θ̄| ≥ 85°).
    #[error("pitch command {theta:.3} rad is at the 1-2-3 Euler singularity (|θ| < 1.48 rad)")]
    GimbalLock {
        /// The pitch command \[rad\].
        theta: f64,
    },
}

/// Largest pitch command accepted \[rad\] (85°): (39) has 1/cos θ terms.
pub const MAX_PITCH: f64 = 85.0 * std::f64::consts::PI / 180.0;

/// sin([`MAX_PITCH`]) (for tests on the thrust axis without an asin).
pub const SIN_MAX_PITCH: f64 = 0.996_194_698_091_745_5;

/// Eqs (25)–(27) and (75): the attitude command and its body rates from the force and heading
/// commands. Fails where the command generator is singular (see [`CommandError`]).
pub fn attitude_command(
    force: &ForceCommand,
    heading: &HeadingCommand,
) -> Result<AttitudeCommand, CommandError> {
    let f = &force.f_r;
    // NaN fails this test too.
    if f.norm().is_nan() || f.norm() <= 1e-6 || f.z.is_nan() || f.z <= 0.0 {
        return Err(CommandError::NoUprightAxis { f: [f.x, f.y, f.z] });
    }
    let tilt = Tilt::from_force(&force.f_r, &force.f_dot_r, &force.f_ddot_r);
    if tilt.theta.is_nan() || tilt.theta.abs() >= MAX_PITCH {
        return Err(CommandError::GimbalLock { theta: tilt.theta });
    }
    let (omega_b, omega_dot_b) =
        tilt.rate_parts()
            .body_rates(heading.psi, heading.psi_dot, heading.psi_ddot);
    let euler = Euler123 {
        phi: tilt.phi,
        theta: tilt.theta,
        psi: heading.psi,
    };
    Ok(AttitudeCommand {
        thrust: tilt.magnitude,
        n_r: tilt.n,
        euler,
        d_br: euler.to_dcm(),
        omega_b,
        omega_dot_b,
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn sin_max_pitch_is_the_sine_of_max_pitch() {
        assert!((super::MAX_PITCH.sin() - super::SIN_MAX_PITCH).abs() < 1e-15);
    }
}

//! Disturbances acting on the plant: the force f_r^d of eq. (6) (reference frame) and the torque
//! τ_b^d of eq. (4) (body frame). Pluggable through the [`Disturbance`] trait, so a scenario or a
//! calibration run can swap them; they may depend on time and on the plant state.

use nalgebra::Vector3;

use super::plant::PlantState;

/// A disturbance force and torque.
pub trait Disturbance: Send + Sync + std::fmt::Debug {
    /// Disturbance force f_r^d [N] in the reference frame at time `t` [s].
    fn force_r(&self, t: f64, state: &PlantState) -> Vector3<f64>;
    /// Disturbance torque τ_b^d [N·m] in the body frame at time `t` [s].
    fn torque_b(&self, t: f64, state: &PlantState) -> Vector3<f64>;
}

/// No disturbance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoDisturbance;

impl Disturbance for NoDisturbance {
    fn force_r(&self, _t: f64, _state: &PlantState) -> Vector3<f64> {
        Vector3::zeros()
    }
    fn torque_b(&self, _t: f64, _state: &PlantState) -> Vector3<f64> {
        Vector3::zeros()
    }
}

/// `f_d = a_f sin(ω t + φ)`, `τ_d = a_τ sin(ω t + φ)`, per axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sinusoidal {
    /// Force amplitude per axis [N].
    pub force_amplitude_r: Vector3<f64>,
    /// Torque amplitude per axis [N·m].
    pub torque_amplitude_b: Vector3<f64>,
    /// Angular frequency ω [rad/s].
    pub omega: f64,
    /// Phase φ [rad].
    pub phase: f64,
}

impl Sinusoidal {
    /// The paper's §5 disturbances (SPEC §4): `f_d = 0.25 [1, −1, −1] sin(0.5 t)` N and
    /// `τ_d = 0.005 [1, −1, −1] sin(0.5 t)` N·m.
    #[must_use]
    pub fn paper() -> Self {
        Self {
            force_amplitude_r: Vector3::new(1.0, -1.0, -1.0) * 0.25,
            torque_amplitude_b: Vector3::new(1.0, -1.0, -1.0) * 0.005,
            omega: 0.5,
            phase: 0.0,
        }
    }
}

impl Disturbance for Sinusoidal {
    fn force_r(&self, t: f64, _state: &PlantState) -> Vector3<f64> {
        self.force_amplitude_r * (self.omega * t + self.phase).sin()
    }
    fn torque_b(&self, t: f64, _state: &PlantState) -> Vector3<f64> {
        self.torque_amplitude_b * (self.omega * t + self.phase).sin()
    }
}

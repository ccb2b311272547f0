//! Disturbances acting on the plant: the force f_r^d of eq. (6) (reference frame) and the torque
//! τ_b^d of eq. (4) (body frame). Pluggable through the [`Disturbance`] trait, so a scenario or a
//! calibration run can swap them; they may depend on time and on the plant state.

use nalgebra::Vector3;

use super::plant::PlantState;

/// A disturbance force and torque.
pub trait Disturbance: Send + Sync + std::fmt::Debug {
    /// Disturbance force f_r^d \[N\] in the reference frame at time `t` \[s\].
    fn force_r(&self, t: f64, state: &PlantState) -> Vector3<f64>;
    /// Disturbance torque τ_b^d [N·m] in the body frame at time `t` \[s\].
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
    /// Force amplitude per axis \[N\].
    pub force_amplitude_r: Vector3<f64>,
    /// Torque amplitude per axis [N·m].
    pub torque_amplitude_b: Vector3<f64>,
    /// Angular frequency ω [rad/s].
    pub omega: f64,
    /// Phase φ \[rad\].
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

/// A sum of sinusoids per axis: `f_d,i(t) = Σ_k a_ik sin(ω_ik t + φ_ik)` (and the same form for
/// the torque), for calibration runs over many disturbance signals inside the bounds of
/// Assumptions 3–4.
#[derive(Clone, Debug, PartialEq)]
pub struct SumOfSines {
    /// Force terms per axis: (amplitude \[N\], ω [rad/s], φ \[rad\]).
    pub force_r: [Vec<(f64, f64, f64)>; 3],
    /// Torque terms per axis: (amplitude [N·m], ω [rad/s], φ \[rad\]).
    pub torque_b: [Vec<(f64, f64, f64)>; 3],
}

fn sum_of_sines(terms: &[Vec<(f64, f64, f64)>; 3], t: f64) -> Vector3<f64> {
    Vector3::from_fn(|i, _| terms[i].iter().map(|(a, w, p)| a * (w * t + p).sin()).sum())
}

impl SumOfSines {
    /// Draws `terms` sinusoids per axis from `rng` with
    /// - force: Σ|a| ≤ `f_max` per axis (Assumption 4's bound) and Σ|a| ω² ≤ `gamma_p` (so f_d'
    ///   has Lipschitz constant γ_p, as the observer (35) with h = 2 assumes);
    /// - torque: Σ|a| ≤ `tau_max` per axis (Assumption 3), ω ≤ `torque_omega_max`.
    pub fn random(
        rng: &mut impl rand::Rng,
        terms: usize,
        f_max: &Vector3<f64>,
        gamma_p: f64,
        tau_max: &Vector3<f64>,
        torque_omega_max: f64,
    ) -> Self {
        use rand::RngExt;
        let mut draw = |bound: f64, omega_max: f64, lipschitz: Option<f64>| {
            let weights: Vec<f64> = (0..terms).map(|_| rng.random_range(0.05..1.0)).collect();
            let total: f64 = weights.iter().sum();
            let scale = bound * rng.random_range(0.5..1.0);
            let mut v: Vec<(f64, f64, f64)> = weights
                .iter()
                .map(|w| {
                    (
                        scale * w / total,
                        rng.random_range(0.05..omega_max),
                        rng.random_range(0.0..std::f64::consts::TAU),
                    )
                })
                .collect();
            if let Some(l) = lipschitz {
                let curv: f64 = v.iter().map(|(a, w, _)| a * w * w).sum();
                if curv > l {
                    let k = (l / curv).sqrt();
                    for t in &mut v {
                        t.1 *= k;
                    }
                }
            }
            v
        };
        let force_r = [0, 1, 2].map(|i| draw(f_max[i], 3.0, Some(gamma_p)));
        let torque_b = [0, 1, 2].map(|i| draw(tau_max[i], torque_omega_max, None));
        Self { force_r, torque_b }
    }
}

impl Disturbance for SumOfSines {
    fn force_r(&self, t: f64, _state: &PlantState) -> Vector3<f64> {
        sum_of_sines(&self.force_r, t)
    }
    fn torque_b(&self, t: f64, _state: &PlantState) -> Vector3<f64> {
        sum_of_sines(&self.torque_b, t)
    }
}

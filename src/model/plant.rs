//! The 6-DOF rigid-body plant, eqs (1) and (4)–(8), integrated by classical RK4 with the rotor
//! thrusts held constant over each step (zero-order hold).
//!
//! Attitude is kept as the unit quaternion `q_rb` that rotates body-frame vectors into the
//! reference frame (the rotation D^{r/b}, as in SPEC §5); `D^{b/r} = R(q_rb)ᵀ`. Eq. (1),
//! `Ḋ^{b/r} = −[ω_b×] D^{b/r}`, is `q̇_rb = ½ q_rb ⊗ (0, ω_b)`. The quaternion is renormalized
//! after every step.

use std::sync::Arc;

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

use super::disturbance::Disturbance;
use super::vehicle::Vehicle;

/// Plant state. Position and velocity of B relative to the reference frame, in the reference
/// frame; attitude q_rb; angular velocity ω_b^{b/r} in the body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantState {
    /// Position r_r^{b/r} \[m\].
    pub r_r: Vector3<f64>,
    /// Velocity v_r^{b/r} [m/s].
    pub v_r: Vector3<f64>,
    /// Attitude: the unit quaternion of D^{r/b} (body → reference).
    pub q_rb: UnitQuaternion<f64>,
    /// Angular velocity ω_b^{b/r} [rad/s].
    pub omega_b: Vector3<f64>,
}

impl PlantState {
    /// At rest at `r_r` with heading `psi` \[rad\] and level attitude.
    #[must_use]
    pub fn at_rest(r_r: Vector3<f64>, psi: f64) -> Self {
        Self {
            r_r,
            v_r: Vector3::zeros(),
            // D^{b/r} = R3(ψ) is a rotation of the frame by ψ about z: q_rb rotates vectors by +ψ.
            q_rb: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi),
            omega_b: Vector3::zeros(),
        }
    }

    /// Attitude matrix D^{b/r} (reference → body components).
    #[must_use]
    pub fn d_br(&self) -> Matrix3<f64> {
        self.q_rb.to_rotation_matrix().into_inner().transpose()
    }

    /// `n_r = D^{r/b} e3`, the body z axis in the reference frame (after eq. 7).
    #[must_use]
    pub fn n_r(&self) -> Vector3<f64> {
        self.q_rb * Vector3::z()
    }

    /// Whether every component is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.r_r.iter().all(|x| x.is_finite())
            && self.v_r.iter().all(|x| x.is_finite())
            && self.q_rb.coords.iter().all(|x| x.is_finite())
            && self.omega_b.iter().all(|x| x.is_finite())
    }
}

/// Time derivative of the state (quaternion part unnormalized).
#[derive(Clone, Copy, Debug)]
struct Rates {
    r: Vector3<f64>,
    v: Vector3<f64>,
    q: Quaternion<f64>,
    omega: Vector3<f64>,
}

/// The plant: vehicle, gravity, disturbance and integration step.
#[derive(Debug)]
pub struct Plant {
    vehicle: Vehicle,
    gravity: f64,
    disturbance: Arc<dyn Disturbance>,
    saturate: bool,
}

/// What the plant applied during one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Applied {
    /// Total thrust f \[N\] actually produced.
    pub thrust: f64,
    /// Control torque τ_b^c [N·m] actually produced.
    pub torque_b: Vector3<f64>,
    /// Whether the commanded rotor thrusts were all inside F.
    pub in_bounds: bool,
}

impl Plant {
    /// A plant for `vehicle` under `gravity` [m/s²] and `disturbance`. With `saturate`, rotor
    /// thrust commands are clipped to F before they act (real rotors); without it the plant
    /// produces whatever is commanded.
    #[must_use]
    pub fn new(
        vehicle: Vehicle,
        gravity: f64,
        disturbance: Arc<dyn Disturbance>,
        saturate: bool,
    ) -> Self {
        Self {
            vehicle,
            gravity,
            disturbance,
            saturate,
        }
    }

    /// The vehicle.
    #[must_use]
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The disturbance model.
    #[must_use]
    pub fn disturbance(&self) -> &dyn Disturbance {
        self.disturbance.as_ref()
    }

    /// Eqs (1), (4)–(7) at time `t` with total thrust `f` \[N\] and control torque `tau_b` [N·m].
    fn rates(&self, t: f64, x: &PlantState, f: f64, tau_b: &Vector3<f64>) -> Rates {
        let m = self.vehicle.mass();
        let j = self.vehicle.inertia_b();
        let f_d = self.disturbance.force_r(t, x);
        let tau_d = self.disturbance.torque_b(t, x);
        // (6) with (7): v̇ = −g e3 + (f n_r + f_d)/m.
        let v_dot = -self.gravity * Vector3::z() + (f * x.n_r() + f_d) / m;
        // (4): ω̇ = J⁻¹ ([J ω×] ω + τ_c + τ_d).
        let h_b = j * x.omega_b;
        let omega_dot = self.vehicle.inertia_inv_b() * (h_b.cross(&x.omega_b) + tau_b + tau_d);
        // (1) as q̇ = ½ q ⊗ (0, ω_b).
        let q_dot = x.q_rb.quaternion() * Quaternion::from_imag(x.omega_b) * 0.5;
        Rates {
            r: x.v_r,
            v: v_dot,
            q: q_dot,
            omega: omega_dot,
        }
    }

    fn advanced(x: &PlantState, k: &Rates, h: f64) -> PlantState {
        PlantState {
            r_r: x.r_r + k.r * h,
            v_r: x.v_r + k.v * h,
            // Stages use the unnormalized quaternion; `new_unchecked` keeps RK4 exact.
            q_rb: UnitQuaternion::new_unchecked(x.q_rb.quaternion() + k.q * h),
            omega_b: x.omega_b + k.omega * h,
        }
    }

    /// One RK4 step of `dt` \[s\] from `t` with total thrust and torque held constant.
    #[must_use]
    pub fn step_wrench(
        &self,
        t: f64,
        x: &PlantState,
        thrust: f64,
        torque_b: &Vector3<f64>,
        dt: f64,
    ) -> PlantState {
        let k1 = self.rates(t, x, thrust, torque_b);
        let k2 = self.rates(
            t + 0.5 * dt,
            &Self::advanced(x, &k1, 0.5 * dt),
            thrust,
            torque_b,
        );
        let k3 = self.rates(
            t + 0.5 * dt,
            &Self::advanced(x, &k2, 0.5 * dt),
            thrust,
            torque_b,
        );
        let k4 = self.rates(t + dt, &Self::advanced(x, &k3, dt), thrust, torque_b);
        let w = dt / 6.0;
        PlantState {
            r_r: x.r_r + (k1.r + 2.0 * k2.r + 2.0 * k3.r + k4.r) * w,
            v_r: x.v_r + (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v) * w,
            q_rb: UnitQuaternion::new_normalize(
                x.q_rb.quaternion() + (k1.q + k2.q * 2.0 + k3.q * 2.0 + k4.q) * w,
            ),
            omega_b: x.omega_b + (k1.omega + 2.0 * k2.omega + 2.0 * k3.omega + k4.omega) * w,
        }
    }

    /// One step with rotor thrust commands `rotor` \[N\] held over `dt` (zero-order hold): the
    /// commands pass through eq. (8) (after clipping to F when the plant saturates).
    pub fn step(
        &self,
        t: f64,
        x: &PlantState,
        rotor: &[f64],
        dt: f64,
        scratch: &mut Vec<f64>,
    ) -> (PlantState, Applied) {
        let in_bounds = self.vehicle.thrusts_in_bounds(rotor);
        let (thrust, torque_b) = if self.saturate && !in_bounds {
            scratch.clear();
            scratch.extend(
                rotor
                    .iter()
                    .zip(
                        self.vehicle
                            .rotor_min()
                            .iter()
                            .zip(self.vehicle.rotor_max()),
                    )
                    .map(|(f, (lo, hi))| f.clamp(*lo, *hi)),
            );
            self.vehicle.wrench(scratch)
        } else {
            self.vehicle.wrench(rotor)
        };
        let next = self.step_wrench(t, x, thrust, &torque_b, dt);
        (
            next,
            Applied {
                thrust,
                torque_b,
                in_bounds,
            },
        )
    }
}

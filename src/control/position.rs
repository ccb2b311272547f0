//! Position control law (paper §3.3): PD law (32) with the sliding-mode disturbance observer
//! (33)–(36), the K3 schedule (43), and the first two time derivatives of the force command that
//! the attitude command generator needs.
//!
//! # Force command and its derivatives
//!
//! ```text
//! f̄   = m (g e3 + ā − K2 r̃ − K3 ṽ) − f̂_d                                       (32)
//! f̄'  = m (j̄ − K2 ṽ − K3 ṽ' − K3' ṽ) − f̂_d'
//! f̄'' = m (s̄ − K2 ṽ' − K3 ṽ'' − 2 K3' ṽ' − K3'' ṽ) − f̂_d''
//! ```
//!
//! with ā, j̄, s̄ the reference acceleration, jerk and snap (exact, from the filter state).
//! The error rates are taken from the **measured** attitude and the observer, not from the
//! closed-loop model (37) with the estimation error dropped (which makes the attitude command
//! drift away from the true derivative of D̄):
//!
//! ```text
//! ṽ'  = (F n + f̂_d)/m − g e3 − ā,                  F = ‖f̄‖, n = D^{r/b} e3 measured
//! ṽ'' = (Ḟ n + F n' + f̂_d')/m − j̄,                 Ḟ = n̄·f̄', n' = D^{r/b} (ω_b × e3)
//! ```
//!
//! f̂_d = z₁ and f̂_d' = w₁ (the observer's own ż₁, not z₂, which lags it); f̂_d'' is taken as
//! `w₂` for h ≥ 3 and as 0 for h = 2. For h = 2 the discrete z₁ chatters from step to step
//! (its second difference is of order Λ₂γ and more, far above the true |f_d''| ≤ 0.0625 N/s²
//! of the paper's disturbance), so the ω̄̇ fed forward misses a zero-mean term that alternates
//! every step; using ż₂ = −Λ₂γ sign(η₂) for it instead measured worse on `track --mode direct`
//! (attitude error 1.60e-4 against 1.22e-4 rad). `tests/it/control.rs` checks f̄'' against 1 ms windows of
//! f̄' for this reason.
//!
//! # Observer (33)–(36)
//!
//! `σ = m ṽ + β`, `β̇ = −f_applied + m g e3 + m ā` with the force **actually applied**
//! (f n with the plant's thrust and measured axis), so that `σ' = f_d` exactly and the
//! differentiator (35) on σ gives `z_i → f_d^(i−1)`. β is integrated by the trapezoidal rule
//! over each control step (the thrust is held, n and ā vary smoothly).

use nalgebra::{UnitQuaternion, Vector3};

use super::command::ForceCommand;
use super::params::ControlParams;
use crate::error::ParamError;
use crate::math::differentiator::Differentiator;
use crate::model::plant::PlantState;

/// The reference signals the position law reads at one instant, all in the reference frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionReference {
    /// r̄ \[m\].
    pub r: Vector3<f64>,
    /// r̄' [m/s].
    pub v: Vector3<f64>,
    /// r̄'' [m/s²].
    pub a: Vector3<f64>,
    /// r̄''' [m/s³].
    pub j: Vector3<f64>,
    /// r̄'''' [m/s⁴].
    pub s: Vector3<f64>,
}

/// Eq. (43) and its first two derivatives: `K3(t) = K̄3 − K̄3/t_sʰ (t_s − t)ʰ` on [0, t_s).
#[must_use]
pub fn k3_schedule(
    k3_final: &Vector3<f64>,
    t_s: f64,
    h: usize,
    t: f64,
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    if t >= t_s {
        return (*k3_final, Vector3::zeros(), Vector3::zeros());
    }
    let r = t_s - t;
    let hf = h as f64;
    let scale = t_s.powi(-(h as i32));
    let p0 = r.powi(h as i32) * scale;
    let p1 = hf * r.powi(h as i32 - 1) * scale;
    let p2 = -hf * (hf - 1.0) * r.powi(h as i32 - 2) * scale;
    (k3_final * (1.0 - p0), k3_final * p1, k3_final * p2)
}

/// The position law with its disturbance observer.
#[derive(Clone, Debug)]
pub struct PositionController {
    mass: f64,
    gravity: f64,
    k2: Vector3<f64>,
    k3: Vector3<f64>,
    t_s: f64,
    h: usize,
    observer: Differentiator,
    beta: Vector3<f64>,
    /// What the trapezoidal β update needs from the previous instant: the applied thrust \[N\]
    /// (set after the plant step), that instant's measured axis and reference acceleration.
    pending: Option<(f64, Vector3<f64>, Vector3<f64>)>,
    last_axis_r: Vector3<f64>,
    last_a_ref: Vector3<f64>,
    last_t: f64,
}

/// What the position law computed at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionOutput {
    /// f̄_c and its derivatives.
    pub force: ForceCommand,
    /// Disturbance force estimate f̂_d \[N\].
    pub fd_hat_r: Vector3<f64>,
    /// Position error r̃ = r − r̄ \[m\].
    pub r_err: Vector3<f64>,
    /// Velocity error ṽ = v − v̄ [m/s].
    pub v_err: Vector3<f64>,
}

impl PositionController {
    /// A position law for mass `mass` \[kg\] started at t = 0 with velocity error `v_err0`
    /// (β(0) = −m ṽ(0) so σ(0) = 0, eq. 33; z₀(0) = σ(0), z_i(0) = 0).
    pub fn new(p: &ControlParams, mass: f64, v_err0: Vector3<f64>) -> Result<Self, ParamError> {
        p.validate()?;
        let beta = -mass * v_err0;
        let observer = Differentiator::new(&p.observer, Vector3::zeros())?;
        Ok(Self {
            mass,
            gravity: p.gains.gravity,
            k2: Vector3::from(p.gains.k2),
            k3: Vector3::from(p.gains.k3),
            t_s: p.t_s,
            h: p.gains.h,
            observer,
            beta,
            pending: None,
            last_axis_r: Vector3::z(),
            last_a_ref: Vector3::zeros(),
            last_t: 0.0,
        })
    }

    /// Records the thrust \[N\] the plant actually produced over the step that followed the last
    /// [`Self::command`]; used by the next β update.
    pub fn applied(&mut self, thrust: f64) {
        self.pending = Some((thrust, self.last_axis_r, self.last_a_ref));
    }

    /// Eq. (32) with its derivatives at time `t` \[s\] since the law started (the clock of (43)),
    /// for the measured state `x` and the reference `reference`.
    pub fn command(
        &mut self,
        t: f64,
        x: &PlantState,
        reference: &PositionReference,
    ) -> PositionOutput {
        let m = self.mass;
        let g_e3 = Vector3::z() * self.gravity;
        let n_r = x.n_r();
        // Finish the observer's step from the last instant to this one.
        if let Some((thrust, n_prev, a_prev)) = self.pending.take() {
            let dt = t - self.last_t;
            let rate = |n: Vector3<f64>, a: Vector3<f64>| -thrust * n + m * g_e3 + m * a;
            self.beta += (rate(n_prev, a_prev) + rate(n_r, reference.a)) * (0.5 * dt); // (34)
            self.observer.advance(dt);
        }
        self.last_t = t;
        self.last_axis_r = n_r;
        self.last_a_ref = reference.a;

        let r_err = x.r_r - reference.r; // (28)
        let v_err = x.v_r - reference.v; // (29)
        let sigma = m * v_err + self.beta; // (33)
        self.observer.evaluate(&sigma);
        let fd_hat = self.observer.z(1); // (36)
        let fd_hat_dot = self.observer.z_dot(1);
        let fd_hat_ddot = if self.h >= 3 {
            self.observer.z_dot(2)
        } else {
            Vector3::zeros()
        };

        let (k3, k3_dot, k3_ddot) = k3_schedule(&self.k3, self.t_s, self.h, t.max(0.0));
        let f = m * (g_e3 + reference.a - self.k2.component_mul(&r_err) - k3.component_mul(&v_err))
            - fd_hat; // (32)
        let big_f = f.norm();
        let v_err_dot = (big_f * n_r + fd_hat) / m - g_e3 - reference.a;
        let f_dot = m
            * (reference.j
                - self.k2.component_mul(&v_err)
                - k3.component_mul(&v_err_dot)
                - k3_dot.component_mul(&v_err))
            - fd_hat_dot;
        let big_f_dot = f.dot(&f_dot) / big_f;
        let n_dot_r = body_z_rate_r(&x.q_rb, &x.omega_b);
        let v_err_ddot = (big_f_dot * n_r + big_f * n_dot_r + fd_hat_dot) / m - reference.j;
        let f_ddot = m
            * (reference.s
                - self.k2.component_mul(&v_err_dot)
                - k3.component_mul(&v_err_ddot)
                - 2.0 * k3_dot.component_mul(&v_err_dot)
                - k3_ddot.component_mul(&v_err))
            - fd_hat_ddot;
        PositionOutput {
            force: ForceCommand {
                f_r: f,
                f_dot_r: f_dot,
                f_ddot_r: f_ddot,
            },
            fd_hat_r: fd_hat,
            r_err,
            v_err,
        }
    }

    /// The observer (for diagnostics).
    #[must_use]
    pub fn observer(&self) -> &Differentiator {
        &self.observer
    }
}

/// `n' = D^{r/b} (ω_b × e3)`: rate of the body z axis in the reference frame.
#[must_use]
pub fn body_z_rate_r(q_rb: &UnitQuaternion<f64>, omega_b: &Vector3<f64>) -> Vector3<f64> {
    q_rb * omega_b.cross(&Vector3::z())
}

//! Obstacle acceleration-bound estimation (paper eqs (56)–(58)): one high-order sliding-mode
//! differentiator per obstacle on its observed velocity, the convergence test (58), and the
//! bound estimate â_max of (57).
//!
//! Observations arrive at the guidance rate; the differentiator is integrated at the control
//! rate in between. Between observations the measurement is **held by linear extrapolation**
//! from the last two observations, `v_k + (v_k − v_{k−1})(t − t_k)/(t_k − t_{k−1})`: no delay,
//! and the held signal jumps at an observation only by the extrapolation error (≈ |v̈|Δt²/2,
//! 1e-3 m/s at 50 Hz for the `paper-mc` obstacles). A zero-order hold would feed the
//! differentiator a staircase with steps a·Δt (0.08 m/s), which keeps the measure (58) above
//! any useful α, so the differentiator never counts as converged (see the tests).
//!
//! Convergence (58): the measure `‖z₀ − v‖ + Σ‖η_k‖` is zero at the initial condition itself,
//! so the differentiator counts as converged at t_c once the measure has stayed below α for
//! `settle_time`. Before t_c, â = ‖z₁(t)‖; from t_c on, â = max_{t_c ≤ δ ≤ t} ‖z₁(δ)‖.

use nalgebra::Vector3;

use super::params::ObstacleTracking;
use crate::error::ParamError;
use crate::math::differentiator::Differentiator;

/// Tracks one obstacle's acceleration bound.
#[derive(Clone, Debug)]
pub struct ObstacleTracker {
    diff: Differentiator,
    alpha: f64,
    settle_time: f64,
    /// Last observation [m/s] and its time \[s\].
    last_v: Vector3<f64>,
    last_t: f64,
    /// Slope of the extrapolating hold [m/s²].
    slope: Vector3<f64>,
    /// Time of the differentiator state \[s\].
    t: f64,
    /// Since when the measure has been below α \[s\].
    below_since: Option<f64>,
    /// Convergence time t_c \[s\].
    converged_at: Option<f64>,
    a_max: f64,
}

impl ObstacleTracker {
    /// Starts tracking at time `t0` \[s\] with the first observed velocity `v0` [m/s]
    /// (z₀(0) = v(0), z_k(0) = 0).
    pub fn new(config: &ObstacleTracking, t0: f64, v0: Vector3<f64>) -> Result<Self, ParamError> {
        ParamError::check_positive("alpha", config.alpha)?;
        ParamError::check_range("settle_time", config.settle_time, 0.0, f64::INFINITY)?;
        let mut diff = Differentiator::new(&config.gains, v0)?;
        diff.evaluate(&v0);
        Ok(Self {
            diff,
            alpha: config.alpha,
            settle_time: config.settle_time,
            last_v: v0,
            last_t: t0,
            slope: Vector3::zeros(),
            t: t0,
            below_since: None,
            converged_at: None,
            a_max: 0.0,
        })
    }

    /// Integrates the differentiator from its time to `t` \[s\] in steps of at most `dt` \[s\]
    /// with the held (extrapolated) measurement, updating (57) and (58) after every step; then
    /// takes the new observation `v` [m/s].
    pub fn observe(&mut self, t: f64, v: Vector3<f64>, dt: f64) {
        let span = t - self.t;
        if span > 0.0 {
            let n = (span / dt).ceil().max(1.0) as usize;
            let h = span / n as f64;
            for _ in 1..n {
                self.diff.advance(h);
                self.t += h;
                let held = self.last_v + self.slope * (self.t - self.last_t);
                self.diff.evaluate(&held);
                self.update_bound();
            }
            self.diff.advance(h);
        }
        if t > self.last_t {
            self.slope = (v - self.last_v) / (t - self.last_t);
        }
        self.t = t;
        self.last_v = v;
        self.last_t = t;
        self.diff.evaluate(&v);
        self.update_bound();
    }

    /// Eqs (57), (58) at the current evaluation.
    fn update_bound(&mut self) {
        let a = self.diff.z(1).norm();
        if self.converged_at.is_none() {
            if self.diff.convergence_measure() < self.alpha {
                let since = *self.below_since.get_or_insert(self.t);
                if self.t - since >= self.settle_time {
                    self.converged_at = Some(self.t);
                    self.a_max = a;
                    return;
                }
            } else {
                self.below_since = None;
            }
            self.a_max = a;
        } else {
            self.a_max = self.a_max.max(a);
        }
    }

    /// â_max of (57) [m/s²].
    #[must_use]
    pub fn accel_bound(&self) -> f64 {
        self.a_max
    }

    /// Whether (58) has held for the settle time.
    #[must_use]
    pub fn converged(&self) -> bool {
        self.converged_at.is_some()
    }

    /// Eq. (58)'s measure at the last evaluation.
    #[must_use]
    pub fn convergence_measure(&self) -> f64 {
        self.diff.convergence_measure()
    }

    /// The acceleration estimate z₁ [m/s²].
    #[must_use]
    pub fn accel_estimate(&self) -> Vector3<f64> {
        self.diff.z(1)
    }
}

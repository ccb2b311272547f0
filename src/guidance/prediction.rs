//! Prediction of the reference over the guidance time grid (paper eqs (53), (54), (73), (74);
//! SPEC §2), computed once per tick in closed form and shared by every sample.
//!
//! The grid is `δ_k = k Δ`, k = 0 … K, `K = round(τ/Δ)`; `δ_0 = 0⁺` is the instant right after
//! the switch to the new target. With the target held, every predicted quantity is affine in
//! it: for the position filter, row j of the state is
//!
//! ```text
//! r̄^(j)(δ) = [Φ(δ) y_p(t₀)]_j + γ_j(δ) v*          (j ≤ h + 1, eq. 53)
//! r̄^(h+2)(δ) = Σ_k A_k r̄^(k)(δ) + τ_p^{−(h+1)} v*     (the row the input drives)
//! ```
//!
//! so the prediction stores, per k, the **free** part (3-vector) and the scalar **gain** of the
//! position, velocity, acceleration, jerk and snap; and of the heading and its first two
//! derivatives (74). G1(δ) = g0(δ)·I3 (SPEC §2).

use nalgebra::Vector3;

use super::params::GuidanceParams;
use crate::control::ControlGains;
use crate::error::ParamError;
use crate::math::filter::{ChainFilter, ChainKind, ReferenceState, Transition};

/// Most grid steps K a horizon may have.
pub const MAX_GRID_STEPS: usize = 10_000;

/// A quantity affine in the target: `free + gain · target`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine<T> {
    /// Free response (target zero).
    pub free: T,
    /// Response to a unit target.
    pub gain: f64,
}

/// The derivative after a chain's last state row at one grid point, `y^(n)(δ) = c·y(t₀) + g u`
/// (the last-row equation applied to `Φ(δ) y + γ(δ) u`), precomputed so that a tick reads it like
/// any other row.
#[derive(Clone, Debug)]
struct TopRow {
    coeff: Vec<f64>,
    gain: f64,
}

impl TopRow {
    fn of(chain: &ChainFilter, tr: &Transition) -> Self {
        let n = tr.n;
        let coeff = (0..n)
            .map(|c| {
                let column: Vec<f64> = (0..n).map(|r| tr.phi[r * n + c]).collect();
                chain.top_derivative(&column, 0.0)
            })
            .collect();
        Self {
            coeff,
            gain: chain.top_derivative(&tr.gamma, 1.0),
        }
    }
}

/// Filter transitions over the grid: depend on the parameters only, so they are built once
/// (per session or parameter set) and reused every tick.
#[derive(Clone, Debug)]
pub struct GridTables {
    /// Grid step Δ \[s\].
    pub step: f64,
    /// δ_k = k Δ, k = 0 … K \[s\].
    pub delta: Vec<f64>,
    position: ChainFilter,
    position_tr: Vec<Transition>,
    heading_tr: Vec<Transition>,
    /// The input-driven derivative after each chain's state on the grid (snap for h = 2, ψ̈).
    position_top: Vec<TopRow>,
    heading_top: Vec<TopRow>,
    /// For each position state j: sup over [0, τ] of |Φ_{2j}(δ)| (free acceleration from state
    /// j), used to bound the free acceleration in the CCO soundness bound.
    accel_sup_coeff: Vec<f64>,
}

impl GridTables {
    /// Tables for `params` with the filters of order h of the controller's `gains` and grid step
    /// `step` \[s\] (K = round(τ/Δ) ≤ [`MAX_GRID_STEPS`]).
    pub fn new(
        params: &GuidanceParams,
        gains: &ControlGains,
        step: f64,
    ) -> Result<Self, ParamError> {
        let k_max = Self::steps_for(params, step)?;
        gains.validate()?;
        let position = ChainFilter::new(ChainKind::Position, gains.h, params.tau_p)?;
        let heading = ChainFilter::new(ChainKind::Heading, gains.h, params.tau_psi)?;
        let delta: Vec<f64> = (0..=k_max).map(|k| k as f64 * step).collect();
        let position_tr: Vec<Transition> = delta.iter().map(|&d| position.transition(d)).collect();
        let heading_tr: Vec<Transition> = delta.iter().map(|&d| heading.transition(d)).collect();
        let accel_sup_coeff = accel_sup_coefficients(&position, params.horizon);
        let position_top = position_tr
            .iter()
            .map(|tr| TopRow::of(&position, tr))
            .collect();
        let heading_top = heading_tr
            .iter()
            .map(|tr| TopRow::of(&heading, tr))
            .collect();
        Ok(Self {
            step,
            delta,
            position,
            position_tr,
            heading_tr,
            position_top,
            heading_top,
            accel_sup_coeff,
        })
    }

    /// Validates `params` and the grid step `step` \[s\] (a divisor of the horizon giving at
    /// most [`MAX_GRID_STEPS`] steps) and returns the number of steps K, without building the
    /// tables.
    pub fn steps_for(params: &GuidanceParams, step: f64) -> Result<usize, ParamError> {
        params.validate()?;
        ParamError::check_positive_at_most("samples.time_step", step, params.horizon)?;
        let k_max = (params.horizon / step).round() as usize;
        // The grid must end at τ: with δ_K ≠ τ the last stretch of the horizon (or the end of
        // the free-acceleration bound) would go unchecked.
        if k_max == 0 || ((k_max as f64) * step - params.horizon).abs() > 1e-9 * params.horizon {
            return Err(ParamError::OutOfRange {
                name: "samples.time_step".into(),
                value: step,
                allowed: format!(
                    "a divisor of the horizon {} s (horizon / time_step an integer)",
                    params.horizon
                ),
            });
        }
        if k_max > MAX_GRID_STEPS {
            return Err(ParamError::OutOfRange {
                name: "samples.time_step".into(),
                value: step,
                allowed: format!(
                    ">= horizon / {MAX_GRID_STEPS} = {} s",
                    params.horizon / MAX_GRID_STEPS as f64
                ),
            });
        }
        Ok(k_max)
    }

    /// Number of grid steps K (the grid has K + 1 points).
    #[must_use]
    pub fn steps(&self) -> usize {
        self.delta.len() - 1
    }

    /// Smoothness parameter h.
    #[must_use]
    pub fn h(&self) -> usize {
        self.position.h()
    }
}

/// sup_{δ ∈ [0, τ]} |Φ_{2j}(δ)| for each state j, on a grid of 1 ms plus a margin of one grid
/// step times the sup of the next row (|d/dδ Φ_{2j}| = |Φ_{3j}|, bounded likewise on the grid
/// and doubled): a bound, not an estimate, because these functions are sums of δ^m e^{−δ/τ}.
fn accel_sup_coefficients(position: &ChainFilter, horizon: f64) -> Vec<f64> {
    let n = position.len();
    let fine = 1e-3;
    let steps = (horizon / fine).ceil() as usize;
    let mut sup2 = vec![0.0_f64; n];
    let mut sup3 = vec![0.0_f64; n];
    // Φ(i δ) = Φ(δ)^i: one n×n product per step instead of a closed form per step.
    let step = position.transition(fine).phi;
    let mut phi: Vec<f64> = (0..n * n)
        .map(|i| f64::from(u8::from(i % (n + 1) == 0)))
        .collect();
    let mut next = vec![0.0; n * n];
    for _ in 0..=steps {
        for j in 0..n {
            sup2[j] = sup2[j].max(phi[2 * n + j].abs());
            // Row 3 exists for h ≥ 1 (n = h + 2 ≥ 4).
            sup3[j] = sup3[j].max(phi[3 * n + j].abs());
        }
        for r in 0..n {
            for c in 0..n {
                next[r * n + c] = (0..n).map(|k| step[r * n + k] * phi[k * n + c]).sum();
            }
        }
        std::mem::swap(&mut phi, &mut next);
    }
    sup2.iter()
        .zip(&sup3)
        .map(|(s2, s3)| s2 + 2.0 * s3 * fine)
        .collect()
}

/// The per-tick prediction: free parts and gains on the grid.
#[derive(Clone, Debug, Default)]
pub struct Prediction {
    /// r̂(δ_k) \[m\].
    pub position: Vec<Affine<Vector3<f64>>>,
    /// Velocity r̂'(δ_k) [m/s].
    pub velocity: Vec<Affine<Vector3<f64>>>,
    /// Acceleration â(δ_k) [m/s²] (73).
    pub accel: Vec<Affine<Vector3<f64>>>,
    /// Jerk [m/s³].
    pub jerk: Vec<Affine<Vector3<f64>>>,
    /// Snap [m/s⁴] (at k = 0 its gain is the input gain: it jumps at the switch).
    pub snap: Vec<Affine<Vector3<f64>>>,
    /// ψ̂(δ_k) \[rad\] (74).
    pub heading: Vec<Affine<f64>>,
    /// ψ̂'(δ_k) [rad/s].
    pub heading_rate: Vec<Affine<f64>>,
    /// ψ̂''(δ_k) [rad/s²] (jumps at k = 0).
    pub heading_accel: Vec<Affine<f64>>,
    /// Bound on ‖free acceleration‖ over the whole horizon [m/s²].
    pub free_accel_sup: f64,
}

/// `coeff · y0`.
fn dot<T>(coeff: &[f64], y0: &[T]) -> T
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let mut acc = y0[0] * coeff[0];
    for (y, c) in y0.iter().zip(coeff).skip(1) {
        acc = acc + *y * *c;
    }
    acc
}

/// Row `j` of a chain's state after a transition (j < n), or the derivative after the last
/// row (j = n, from the precomputed [`TopRow`]).
fn row<T>(tr: &Transition, top: &TopRow, y0: &[T], j: usize) -> Affine<T>
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let n = tr.n;
    if j < n {
        return Affine {
            free: dot(&tr.phi[j * n..(j + 1) * n], y0),
            gain: tr.gamma[j],
        };
    }
    debug_assert_eq!(j, n, "only one derivative past the state");
    Affine {
        free: dot(&top.coeff, y0),
        gain: top.gain,
    }
}

impl Prediction {
    /// Fills the prediction from the filter state `y` at the tick (eqs 53, 73, 74).
    pub fn compute(&mut self, tables: &GridTables, y: &ReferenceState) {
        let k1 = tables.delta.len();
        let fill3 = |dst: &mut Vec<Affine<Vector3<f64>>>, j: usize| {
            dst.clear();
            dst.extend(
                tables
                    .position_tr
                    .iter()
                    .zip(&tables.position_top)
                    .map(|(tr, top)| row(tr, top, &y.position, j)),
            );
        };
        fill3(&mut self.position, 0);
        fill3(&mut self.velocity, 1);
        fill3(&mut self.accel, 2);
        fill3(&mut self.jerk, 3);
        fill3(&mut self.snap, 4);
        let fill1 = |dst: &mut Vec<Affine<f64>>, j: usize| {
            dst.clear();
            dst.extend(
                tables
                    .heading_tr
                    .iter()
                    .zip(&tables.heading_top)
                    .map(|(tr, top)| row(tr, top, &y.heading, j)),
            );
        };
        fill1(&mut self.heading, 0);
        fill1(&mut self.heading_rate, 1);
        fill1(&mut self.heading_accel, 2);
        debug_assert_eq!(self.position.len(), k1);
        self.free_accel_sup = tables
            .accel_sup_coeff
            .iter()
            .zip(&y.position)
            .map(|(c, r)| c * r.norm())
            .sum();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_acceleration_coefficients_bound_the_closed_form() {
        // The products Φ(δ)^i track the closed form, so the coefficients bound |Φ_{2j}(δ)| at
        // off-grid δ too (checked at 3 001 points not on the 1 ms grid, for h = 2, 3 and two
        // time constants).
        for (h, tau) in [(2, 0.15), (3, 0.15), (2, 0.6)] {
            let chain = ChainFilter::new(ChainKind::Position, h, tau).unwrap();
            let coeff = accel_sup_coefficients(&chain, 5.0);
            let n = chain.len();
            for i in 0..=3000 {
                let d = 5.0 * (i as f64 + 0.37) / 3001.0;
                let phi = chain.transition(d).phi;
                for j in 0..n {
                    assert!(
                        phi[2 * n + j].abs() <= coeff[j],
                        "h={h} τ={tau} δ={d} j={j}"
                    );
                }
            }
        }
    }
}

//! Rotor-thrust feasibility of a (target velocity, target heading) pair over the horizon
//! (paper eqs (64)–(72)), with the exact tightening U ⊖ ΔU of SPEC §2.
//!
//! On the grid δ_k, k = 0 … K (δ_0 = 0⁺, where the snap and ψ̈ jump), the predicted command is
//!
//! ```text
//! w(δ) = [ m ‖â(δ) + g e3‖ ;  J ω̂̇ − (J ω̂) × ω̂ ]  = H⁻¹ Û(δ)         (72), H = diag(m⁻¹, J⁻¹)
//! ```
//!
//! with ω̂, ω̂̇ of (75) from n̂ = (â + g e3)/‖·‖ and the predicted heading (74), and the pair is
//! feasible when `Û(δ_k) ∈ HU ⊖ ΔU` for every k. For n_r = 4, Γ is invertible and
//! `u ∈ HU ⊖ ΔU ⟺ f_i⁻ + m_i ≤ (Γ⁻¹ H⁻¹ Û)_i ≤ f_i⁺ − m_i` with
//! `m_i = Σ_j |(Γ⁻¹H⁻¹)_{ij}| Δ_j`, `Δ = (ΔF, 2K1 1 + ΔW̄ half-widths)` and
//! `ΔF = ‖K2‖ ε^r + ‖K3‖ ε^v + ‖f^max‖/m` (66): exact, since U = ΓF is a parallelepiped and ΔU
//! a box. For n_r > 4 the controller allocates with the pseudo-inverse Γ⁺ (44), so the rotor
//! commands it will produce are exactly Γ⁺H⁻¹(Û + ΔÛ): the same test with Γ⁺ keeps them in F.
//! It is conservative with respect to U ⊖ ΔU (another allocation might fit where Γ⁺'s does not),
//! and exact for what this controller does.
//!
//! The heading enters only through ψ̂ and its rates: n̂, φ̂, θ̂ and their rates are computed once
//! per (velocity, δ_k) ([`VelocitySteps`], lazily: most pairs fail within the first steps) and
//! each heading sample only rotates them ([`pair_feasible`]); a pair's scan stops at its first
//! violated step.

use nalgebra::{Matrix3, Vector3};

use super::params::GuidanceParams;
use super::prediction::Prediction;
use crate::compute::layout::RotorRow;
use crate::control::ControlGains;
use crate::control::command::{RateParts, SIN_MAX_PITCH, Tilt};
use crate::model::vehicle::Vehicle;

/// Tightened rotor bounds and the matrices of the test.
#[derive(Clone, Debug)]
pub struct ThrustTables {
    mass: f64,
    gravity: f64,
    inertia_b: Matrix3<f64>,
    /// Γ⁻¹ (or Γ⁺), n_r rows of 4.
    alloc: Vec<[f64; 4]>,
    /// f_i⁻ + m_i \[N\].
    lower: Vec<f64>,
    /// f_i⁺ − m_i \[N\].
    upper: Vec<f64>,
    /// The part of m_i from ΔF, |(Γ⁻¹)_{i0} m| ΔF \[N\].
    margin_force: Vec<f64>,
    /// The part of m_i from 2K1 + ΔW̄, Σ_c |(Γ⁻¹_{i,1..3} J)_c| (2K1 + ΔW̄)_c \[N\].
    margin_torque: Vec<f64>,
    /// ΔF of (66) [m/s²] and 2K1 + ΔW̄ per axis [rad/s²]: the half-widths Δ of ΔU.
    delta: [f64; 4],
}

impl ThrustTables {
    /// The test for `vehicle` under `params` and the controller's `gains` (ΔF of (66) from K2,
    /// K̄3, ε^r, ε^v, f^max; 2K1; ΔW̄).
    #[must_use]
    pub fn new(vehicle: &Vehicle, params: &GuidanceParams, gains: &ControlGains) -> Self {
        let m = vehicle.mass();
        let j = *vehicle.inertia_b();
        let max = |v: &[f64; 3]| v.iter().copied().fold(0.0, f64::max);
        let delta_f = max(&gains.k2) * params.epsilon_r
            + max(&gains.k3) * params.epsilon_v
            + Vector3::from(params.f_max).norm() / m;
        let delta = [
            delta_f,
            2.0 * gains.k1[0] + params.delta_w[0],
            2.0 * gains.k1[1] + params.delta_w[1],
            2.0 * gains.k1[2] + params.delta_w[2],
        ];
        let gi = vehicle.allocation_inv();
        let n_r = vehicle.rotor_count();
        let mut alloc = Vec::with_capacity(n_r);
        let mut lower = Vec::with_capacity(n_r);
        let mut upper = Vec::with_capacity(n_r);
        let mut margin_force = Vec::with_capacity(n_r);
        let mut margin_torque = Vec::with_capacity(n_r);
        for i in 0..n_r {
            let row = [gi[(i, 0)], gi[(i, 1)], gi[(i, 2)], gi[(i, 3)]];
            // Row i of Γ⁻¹ H⁻¹ = (Γ⁻¹_{i0} m, Γ⁻¹_{i,1..3} J).
            let torque_row = Vector3::new(row[1], row[2], row[3]).transpose() * j;
            let force_part = (row[0] * m).abs() * delta[0];
            let torque_part = (0..3)
                .map(|c| torque_row[c].abs() * delta[c + 1])
                .sum::<f64>();
            let margin = force_part + torque_part;
            alloc.push(row);
            lower.push(vehicle.rotor_min()[i] + margin);
            upper.push(vehicle.rotor_max()[i] - margin);
            margin_force.push(force_part);
            margin_torque.push(torque_part);
        }
        Self {
            mass: m,
            gravity: gains.gravity,
            inertia_b: j,
            alloc,
            lower,
            upper,
            margin_force,
            margin_torque,
            delta,
        }
    }

    /// Tightened bounds (f_i⁻ + m_i, f_i⁺ − m_i) \[N\]; empty intervals mean no pair is feasible.
    #[must_use]
    pub fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.lower, &self.upper)
    }

    /// The rotor rows, mass, gravity and inertia rows in the GPU kernels' f32 layout.
    #[must_use]
    pub fn gpu_rows(&self) -> (Vec<RotorRow>, f32, f32, [[f32; 4]; 3]) {
        let f = |x: f64| x as f32;
        let rotors = self
            .alloc
            .iter()
            .zip(self.lower.iter().zip(&self.upper))
            .map(|(a, (lo, hi))| RotorRow {
                alloc: [f(a[0]), f(a[1]), f(a[2]), f(a[3])],
                bounds: [f(*lo), f(*hi), 0.0, 0.0],
            })
            .collect();
        let j = &self.inertia_b;
        let rows = [0, 1, 2].map(|r| [f(j[(r, 0)]), f(j[(r, 1)]), f(j[(r, 2)]), 0.0]);
        (rotors, f(self.mass), f(self.gravity), rows)
    }

    /// Rotors n_r.
    #[must_use]
    pub fn rotor_count(&self) -> usize {
        self.alloc.len()
    }

    /// Whether the tightened set is empty for some rotor (then no pair can be feasible).
    #[must_use]
    pub fn impossible(&self) -> bool {
        self.lower.iter().zip(&self.upper).any(|(l, u)| l > u)
    }

    /// The first rotor whose tightened band [f_i⁻ + m_i, f_i⁺ − m_i] is empty, with the bounds
    /// and margins that emptied it (None when every rotor's band holds a thrust): exactly when
    /// [`Self::impossible`] holds.
    #[must_use]
    pub fn empty_band(&self) -> Option<EmptyRotorBand> {
        let empty: Vec<usize> = (0..self.lower.len())
            .filter(|&i| self.lower[i] > self.upper[i])
            .collect();
        let &i = empty.first()?;
        let margin = self.margin_force[i] + self.margin_torque[i];
        Some(EmptyRotorBand {
            rotor: i + 1,
            rotors: self.lower.len(),
            empty_rotors: empty.len(),
            band_n: [self.lower[i], self.upper[i]],
            rotor_limits_n: [self.lower[i] - margin, self.upper[i] + margin],
            margin_n: margin,
            margin_force_n: self.margin_force[i],
            margin_torque_n: self.margin_torque[i],
            delta_f_mps2: self.delta[0],
            delta_w_radps2: [self.delta[1], self.delta[2], self.delta[3]],
        })
    }
}

/// A rotor whose tightened band is empty: the margin m_i = Σ_j |(Γ⁻¹H⁻¹)_{ij}| Δ_j of U ⊖ ΔU
/// (module header; ΔF of eq. (66), 2K1 + ΔW̄ of eq. (70)) exceeds half of the rotor's thrust
/// range, so no (velocity, heading) pair can pass the thrust test (72) and a robust guidance
/// could only hold its target. Sessions, `sim` and Monte Carlo runs of the robust mode are
/// refused with it up front (`empty_rotor_band`).
#[derive(Clone, Debug, PartialEq, thiserror::Error, serde::Serialize)]
#[error(
    "rotor {rotor} of {rotors} ({empty_rotors} of {rotors} empty): the tightened band [f⁻ + m, f⁺ − m] = [{:.3}, {:.3}] N is empty, its thrust range [{:.3}, {:.3}] N less a margin m = {:.3} N on each side: {:.3} N from ΔF = {:.3} m/s² (k2·epsilon_r + k3·epsilon_v + ‖f_max‖/mass, eq. (66)) and {:.3} N from 2·k1 + delta_w = [{:.3}, {:.3}, {:.3}] rad/s² (eq. (70)); no target passes the robust thrust test (72): lower those bounds or fly a vehicle with a wider thrust range",
    .band_n[0], .band_n[1], .rotor_limits_n[0], .rotor_limits_n[1],
    .margin_n, .margin_force_n, .delta_f_mps2, .margin_torque_n,
    .delta_w_radps2[0], .delta_w_radps2[1], .delta_w_radps2[2]
)]
pub struct EmptyRotorBand {
    /// The rotor, from 1.
    pub rotor: usize,
    /// Rotors n_r.
    pub rotors: usize,
    /// Rotors whose band is empty.
    pub empty_rotors: usize,
    /// Its tightened band [f⁻ + m, f⁺ − m] \[N\] (lower above upper).
    pub band_n: [f64; 2],
    /// Its thrust range F = [f⁻, f⁺] \[N\].
    pub rotor_limits_n: [f64; 2],
    /// The margin m = Σ_j |(Γ⁻¹H⁻¹)_{ij}| Δ_j taken off each end of F \[N\].
    pub margin_n: f64,
    /// The margin's part from ΔF \[N\].
    pub margin_force_n: f64,
    /// The margin's part from 2K1 + ΔW̄ \[N\].
    pub margin_torque_n: f64,
    /// ΔF = ‖K2‖ ε^r + ‖K̄3‖ ε^v + ‖f^max‖/m of (66) [m/s²].
    pub delta_f_mps2: f64,
    /// 2K1 + ΔW̄ per axis [rad/s²].
    pub delta_w_radps2: [f64; 3],
}

/// The heading-independent predicted command at one grid step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityStep {
    /// m ‖â + g e3‖ \[N\].
    pub thrust: f64,
    /// Rate parts of (75) from n̂.
    pub parts: RateParts,
}

/// The predicted heading and its rates at one grid step for one target heading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingStep {
    /// ψ̂ \[rad\].
    pub psi: f64,
    /// cos ψ̂.
    pub cos: f64,
    /// sin ψ̂.
    pub sin: f64,
    /// ψ̂' [rad/s].
    pub rate: f64,
    /// ψ̂'' [rad/s²].
    pub accel: f64,
}

/// The heading-independent part of the prediction for one target velocity, computed lazily
/// step by step (most pairs fail within the first steps, where the snap and ψ̈ jump).
#[derive(Clone, Debug, Default)]
pub struct VelocitySteps {
    v: Vector3<f64>,
    steps: Vec<VelocityStep>,
    /// First step with no attitude command (vanishing specific force or pitch ±90°).
    singular_at: Option<usize>,
}

impl VelocitySteps {
    /// Starts the steps of target velocity `v` [m/s] (reusing the allocation).
    pub fn reset(&mut self, v: &Vector3<f64>) {
        self.v = *v;
        self.steps.clear();
        self.singular_at = None;
    }

    /// Step `k` (computing the steps up to it), or None where no attitude command exists
    /// (infeasible for every heading).
    pub fn get(
        &mut self,
        tables: &ThrustTables,
        pred: &Prediction,
        k: usize,
    ) -> Option<VelocityStep> {
        while self.steps.len() <= k {
            let i = self.steps.len();
            if self.singular_at.is_some_and(|s| s <= i) {
                return None;
            }
            match velocity_step(tables, pred, &self.v, i) {
                Some(step) => self.steps.push(step),
                None => {
                    self.singular_at = Some(i);
                    return None;
                }
            }
        }
        Some(self.steps[k])
    }
}

/// The heading-independent predicted command of target velocity `v` at grid step `k`; None where
/// the controller could not fly it (the predicted specific force is not upright, or the pitch
/// command reaches 85°).
#[must_use]
pub fn velocity_step(
    tables: &ThrustTables,
    pred: &Prediction,
    v: &Vector3<f64>,
    k: usize,
) -> Option<VelocityStep> {
    let a = pred.accel[k].free + pred.accel[k].gain * v + Vector3::new(0.0, 0.0, tables.gravity);
    let j = pred.jerk[k].free + pred.jerk[k].gain * v;
    let s = pred.snap[k].free + pred.snap[k].gain * v;
    // The controller's own validity test (`control::command::attitude_command`): an upright
    // specific force, and a pitch command below 85°.
    let a_norm = a.norm();
    if a_norm <= 1e-6 || a.z <= 0.0 || a.x.abs() >= a_norm * SIN_MAX_PITCH {
        return None;
    }
    let tilt = Tilt::from_force(&a, &j, &s);
    Some(VelocityStep {
        thrust: tables.mass * tilt.magnitude,
        parts: tilt.rate_parts(),
    })
}

/// Fills `out` with ψ̂, ψ̂', ψ̂'' (and cos ψ̂, sin ψ̂) on the grid for the (unwrapped) target
/// heading `psi_star`. (Computed in full once per tick and heading: measured faster than a lazy
/// table on the paper-size tick, 1.00 against 1.68 ms.)
pub fn heading_steps(pred: &Prediction, psi_star: f64, out: &mut Vec<HeadingStep>) {
    out.clear();
    out.extend((0..pred.heading.len()).map(|k| heading_step(pred, psi_star, k)));
}

/// ψ̂, ψ̂', ψ̂'' at grid step `k` for the (unwrapped) target heading `psi_star` (eq. 74).
#[must_use]
pub fn heading_step(pred: &Prediction, psi_star: f64, k: usize) -> HeadingStep {
    let psi = pred.heading[k].free + pred.heading[k].gain * psi_star;
    let (sin, cos) = psi.sin_cos();
    HeadingStep {
        psi,
        cos,
        sin,
        rate: pred.heading_rate[k].free + pred.heading_rate[k].gain * psi_star,
        accel: pred.heading_accel[k].free + pred.heading_accel[k].gain * psi_star,
    }
}

/// The torque of eq. (72), τ = J ω̂̇ − (J ω̂) × ω̂, for the body rates of (75) from the rate
/// parts and the heading's cos ψ̂, sin ψ̂, ψ̂', ψ̂'' (written out in scalars: the per-pair test
/// and the per-heading columns run exactly this arithmetic, so they decide identically).
#[inline(always)]
fn torque(
    j: &Matrix3<f64>,
    parts: &RateParts,
    cp: f64,
    sp: f64,
    rate: f64,
    accel: f64,
) -> [f64; 3] {
    let (w, wd) = parts.body_rates_cs(cp, sp, rate, accel);
    let j: &[f64; 9] = j.as_slice().try_into().expect("3x3");
    // Column-major: J_rc = j[r + 3c].
    let row = |r: usize, x: &Vector3<f64>| j[r] * x.x + j[r + 3] * x.y + j[r + 6] * x.z;
    let hb = [row(0, &w), row(1, &w), row(2, &w)];
    let cross = [
        hb[1] * w.z - hb[2] * w.y,
        hb[2] * w.x - hb[0] * w.z,
        hb[0] * w.y - hb[1] * w.x,
    ];
    [
        row(0, &wd) - cross[0],
        row(1, &wd) - cross[1],
        row(2, &wd) - cross[2],
    ]
}

/// Eq. (72) at one grid step: whether every predicted rotor thrust lies in the tightened
/// bounds.
#[must_use]
#[inline]
pub fn step_feasible(tables: &ThrustTables, s: &VelocityStep, h: &HeadingStep) -> bool {
    let tau = torque(&tables.inertia_b, &s.parts, h.cos, h.sin, h.rate, h.accel);
    tables
        .alloc
        .iter()
        .zip(tables.lower.iter().zip(&tables.upper))
        .all(|(row, (lo, hi))| {
            let f = row[0] * s.thrust + row[1] * tau[0] + row[2] * tau[1] + row[3] * tau[2];
            f >= *lo && f <= *hi
        })
}

/// The heading samples at one grid step as columns (structure of arrays, in cost order), for
/// [`step_feasible_columns`].
#[derive(Clone, Debug, Default)]
pub struct HeadingColumns {
    cos: Vec<f64>,
    sin: Vec<f64>,
    rate: Vec<f64>,
    accel: Vec<f64>,
}

impl HeadingColumns {
    /// Grid step `k` of the heading tables `tables` (indexed by heading sample) taken in
    /// `order`.
    #[must_use]
    pub fn at_step(tables: &[Vec<HeadingStep>], order: &[usize], k: usize) -> Self {
        let col = |f: fn(&HeadingStep) -> f64| order.iter().map(|&j| f(&tables[j][k])).collect();
        Self {
            cos: col(|h| h.cos),
            sin: col(|h| h.sin),
            rate: col(|h| h.rate),
            accel: col(|h| h.accel),
        }
    }

    /// Heading samples.
    #[must_use]
    pub fn len(&self) -> usize {
        self.cos.len()
    }

    /// Whether there are none.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.cos.is_empty()
    }
}

/// Scratch space of [`step_feasible_columns`].
#[derive(Clone, Debug, Default)]
pub struct ColumnScratch {
    tau: [Vec<f64>; 3],
    ok: Vec<bool>,
}

/// Eq. (72) at one grid step for one velocity sample and every heading column at once: entry
/// i is [`step_feasible`] of heading column i. Written as straight loops over the columns (first
/// the torques, then one pass per rotor) so that the compiler vectorizes them across headings
/// (SPEC §2's factoring: the heading-independent part `s` is computed once per velocity).
pub fn step_feasible_columns<'a>(
    tables: &ThrustTables,
    s: &VelocityStep,
    h: &HeadingColumns,
    scratch: &'a mut ColumnScratch,
) -> &'a [bool] {
    let n = h.len();
    let [tx, ty, tz] = &mut scratch.tau;
    for t in [&mut *tx, &mut *ty, &mut *tz] {
        t.resize(n, 0.0);
    }
    // Equal-length slices: the loops carry no bounds checks and vectorize.
    let (cos, sin, rate, accel) = (&h.cos[..n], &h.sin[..n], &h.rate[..n], &h.accel[..n]);
    let (tx, ty, tz) = (&mut tx[..n], &mut ty[..n], &mut tz[..n]);
    let j = &tables.inertia_b;
    for i in 0..n {
        let t = torque(j, &s.parts, cos[i], sin[i], rate[i], accel[i]);
        tx[i] = t[0];
        ty[i] = t[1];
        tz[i] = t[2];
    }
    let ok = &mut scratch.ok;
    ok.clear();
    ok.resize(n, true);
    let ok = &mut ok[..n];
    for (row, (&lo, &hi)) in tables
        .alloc
        .iter()
        .zip(tables.lower.iter().zip(&tables.upper))
    {
        let base = row[0] * s.thrust;
        for i in 0..n {
            let f = base + row[1] * tx[i] + row[2] * ty[i] + row[3] * tz[i];
            ok[i] &= (f >= lo) & (f <= hi);
        }
    }
    ok
}

/// The signed rotor slack of one pair at every grid step, without early exit: entry k is
/// `min_i min(f_i − lo_i, hi_i − f_i)` \[N\] (negative where a rotor leaves its tightened bounds;
/// −∞ where no attitude command exists). For judging how near a decision lies to its boundary.
#[must_use]
pub fn pair_margins(
    tables: &ThrustTables,
    pred: &Prediction,
    v: &Vector3<f64>,
    heading: &[HeadingStep],
) -> Vec<f64> {
    heading
        .iter()
        .enumerate()
        .map(|(k, h)| {
            let Some(s) = velocity_step(tables, pred, v, k) else {
                return f64::NEG_INFINITY;
            };
            let tau = torque(&tables.inertia_b, &s.parts, h.cos, h.sin, h.rate, h.accel);
            tables
                .alloc
                .iter()
                .zip(tables.lower.iter().zip(&tables.upper))
                .map(|(row, (lo, hi))| {
                    let f = row[0] * s.thrust + row[1] * tau[0] + row[2] * tau[1] + row[3] * tau[2];
                    (f - lo).min(hi - f)
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

/// Eq. (72) over the grid for one pair, stopping at the first violated step.
pub fn pair_feasible(
    tables: &ThrustTables,
    pred: &Prediction,
    steps: &mut VelocitySteps,
    heading: &[HeadingStep],
) -> bool {
    pair_feasible_from(tables, pred, steps, heading, 0)
}

/// [`pair_feasible`] over the grid steps from `from` on (the steps before passed elsewhere).
pub fn pair_feasible_from(
    tables: &ThrustTables,
    pred: &Prediction,
    steps: &mut VelocitySteps,
    heading: &[HeadingStep],
    from: usize,
) -> bool {
    pair_feasible_counted(tables, pred, steps, heading, from).0
}

/// [`pair_feasible_from`], with the grid steps it evaluated (the failing one included): the
/// `pair_steps` work counter of `guidance::solver::Work`.
pub fn pair_feasible_counted(
    tables: &ThrustTables,
    pred: &Prediction,
    steps: &mut VelocitySteps,
    heading: &[HeadingStep],
    from: usize,
) -> (bool, u64) {
    let mut evaluated = 0;
    let ok = heading.iter().enumerate().skip(from).all(|(k, h)| {
        evaluated += 1;
        steps
            .get(tables, pred, k)
            .is_some_and(|s| step_feasible(tables, &s, h))
    });
    (ok, evaluated)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quad_x_tightened_band_is_the_margin_sum() {
        // Margin per rotor with the defaults: ΔF = 2.5·0.06 + 10·0.1 + 0.25√3 = 1.583 m/s² times
        // m|Γ⁻¹₀| = 0.25 → 0.396 N; roll, pitch: J 1/(4·0.25/√2) (2K1 + ΔW̄) = 0.0212·(1 + 3.00)
        // and 0.0212·(1 + 3.05); yaw: J_zz/(4c)(2K1_z + ΔW̄_z) = 0.3125·1.14. Total 0.923 N, so
        // F = [1.25, 4] N tightens to [2.173, 3.077] N (the README's figure). Tolerance 1e-3 N.
        let t = ThrustTables::new(
            &Vehicle::quad_x(),
            &GuidanceParams::default(),
            &ControlGains::default(),
        );
        let (lo, hi) = t.bounds();
        let a = 0.015 * std::f64::consts::SQRT_2;
        let margin = 0.25 * (0.15 + 1.0 + 0.25 * 3f64.sqrt())
            + a * (1.0 + 3.00)
            + a * (1.0 + 3.05)
            + 0.03 / (4.0 * 0.024) * (0.5 + 0.64);
        for i in 0..4 {
            assert!((lo[i] - (1.25 + margin)).abs() < 1e-3, "{}", lo[i]);
            assert!((hi[i] - (4.0 - margin)).abs() < 1e-3, "{}", hi[i]);
        }
        assert!((lo[0] - 2.173).abs() < 1e-3 && (hi[0] - 3.077).abs() < 1e-3);
    }
}

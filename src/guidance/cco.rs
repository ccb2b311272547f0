//! Continuous control obstacles (paper eqs (59)–(63)) with a **sound** time discretization, and
//! the time to collision t_col of (77).
//!
//! For obstacle i and look-ahead δ, the target velocity v may lead to a collision when (60)
//!
//! ```text
//! ‖g0(δ) v − c_i(δ)‖ ≤ ρ⁺_i(δ),   c_i(δ) = −r̂_free(δ) + r_i + δ v_i,   ρ⁺_i = ρ_bi + ε^r + â_i δ²/2
//! ```
//!
//! i.e. the margin `m(δ) = ‖p(δ)‖ − ρ⁺_i(δ)` with `p = g0 v − c_i = r̂(δ; v) − r_i − δ v_i` is ≤ 0.
//! v ∈ CCO_b^τ when this holds for some δ ∈ (0, τ] and some i.
//!
//! # Soundness bound
//!
//! `dm/dδ = p̂·p'/‖p‖ − â_i δ` with `p' = v̂(δ; v) − v_i`, so `|dm/dδ| ≤ ‖v̂(δ) − v_i‖ + â_i δ`.
//! On the grid interval I_k = [δ_{k−1}, δ_k] (length Δ), with the predicted velocity
//! `v̂ = v̂_free + g1 v`, `0 ≤ g1 ≤ g1(δ_k)` (the filter's step response rises monotonically,
//! tested in `tests/it/math_filter.rs`) and `‖v̂_free'‖ ≤ A` (the bound
//! [`super::prediction::Prediction::free_accel_sup`]):
//!
//! ```text
//! L_k = max(‖v̂_free(δ_{k−1}) − v_i‖, ‖v̂_free(δ_k) − v_i‖) + A Δ/2 + g1(δ_k) ‖v‖ + â_i δ_k
//! ```
//!
//! bounds |dm/dδ| on I_k. A function with endpoint values m_{k−1}, m_k and slope at most L_k
//! has `min_{I_k} m ≥ (m_{k−1} + m_k)/2 − L_k Δ/2`; the interval is declared a possible
//! collision when that lower bound is ≤ 0. No collision can hide between grid points. The
//! first interval starts at δ_0 = 0 with `m_0 = ‖r̄(t₀) − r_i‖ − ρ_bi − ε^r`.
//!
//! # Time to collision
//!
//! t_col(v), which the fallback (77) maximizes, is a lower bound on the first instant of
//! membership, resolved inside the first flagged interval I_k (`fallback: "continuous"`, the
//! default). On I_k the margin is at least `m_{k−1} − L_k (δ − δ_{k−1})`, so no membership
//! comes before `δ_{k−1} + max(m_{k−1}, 0)/L_k`, the earliest time the sound bound lets the
//! margin reach zero. t_col takes that time for each obstacle whose first flagged interval is
//! I_k, the smallest of them, rounded **down** to one of S = [`TCOL_SUBSTEPS`](super::params::TCOL_SUBSTEPS) sub-steps of
//! the interval:
//!
//! ```text
//! t_col = Δ (k − 1 + j/S),   j = min(⌊S m_{k−1} / (L_k Δ)⌋, S − 1)   (j = 0 when m_{k−1} ≤ 0)
//! ```
//!
//! It is **sound** (never later than the first membership, nor than a finer grid's first
//! point inside, `tests/it/guidance_select.rs`) and **monotone** in the grid's rule: it lies
//! in [δ_{k−1}, δ_k), so ordering by it refines ordering by the first flagged interval, and the
//! GPU's fallback key (k·S + j, then the rank) keeps its interval histogram and its skips.
//! `fallback: "grid"` (S = 1) reports δ_{k−1}, the paper's grid value: whole sets of
//! candidates then tie and "ties: lower cost" flies toward v_pref, at full speed exactly while
//! an obstacle closes.

use nalgebra::Vector3;

use super::prediction::{GridTables, Prediction};
use crate::compute::layout::ObstacleRow;

/// An obstacle as the guidance sees it at a tick (reference frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// Position r_i \[m\].
    pub position_r: Vector3<f64>,
    /// Velocity v_i [m/s].
    pub velocity_r: Vector3<f64>,
    /// Radius ρ_i \[m\].
    pub radius: f64,
    /// Acceleration bound â_i^max [m/s²] (0 for a constant-velocity prediction).
    pub accel_bound: f64,
}

/// Per-obstacle tables on the grid, independent of the velocity sample.
#[derive(Clone, Debug, Default)]
pub struct CcoTables {
    /// Grid step Δ \[s\].
    step: f64,
    /// g0(δ_k) (G1 = g0·I3), k = 0 … K.
    g0: Vec<f64>,
    /// g1(δ_k): velocity gain, k = 0 … K.
    g1: Vec<f64>,
    /// Per obstacle, per k: d = r̂_free(δ_k) − r_i − δ_k v_i \[m\] (so p = g0 v + d).
    offset: Vec<Vec<Vector3<f64>>>,
    /// Per obstacle, per k: ρ⁺_i(δ_k) \[m\].
    radius: Vec<Vec<f64>>,
    /// Per obstacle, per interval k = 1 … K (index k): L_k without the g1‖v‖ term [m/s].
    slope: Vec<Vec<f64>>,
    /// Per obstacle: the first interval that any sample with ‖v‖ ≤ the speed bound can flag
    /// (earlier ones are safe for all: `m ≥ ‖d‖ − g0 V − ρ⁺` there, bounded as for one sample).
    start: Vec<usize>,
    /// The largest sample speed of the tick [m/s] (bounds ‖v‖ in the GPU's skip bound).
    speed_max: f64,
    /// Sub-steps S of a grid interval that t_col resolves ([`TCOL_SUBSTEPS`](super::params::TCOL_SUBSTEPS), or 1: the grid).
    substeps: u32,
    /// The obstacles by ascending `start` (ties by index): the scan order of the membership
    /// test. The near ones first flag early and cut every later obstacle's scan short; the
    /// first flagged interval, a minimum over the obstacles, does not depend on the order.
    order: Vec<usize>,
}

impl CcoTables {
    /// Builds the tables for `obstacles` seen at the tick, vehicle radius `rho_b` \[m\],
    /// tracking bound `epsilon_r` \[m\] (0 when the mode does not tighten), whether the
    /// acceleration bounds are used (else â = 0), the largest sample speed `speed_max` [m/s]
    /// (which only lets every sample skip the intervals no sample can flag) and the sub-steps
    /// `substeps` of t_col ([`crate::guidance::Fallback::substeps`]).
    #[allow(clippy::too_many_arguments, reason = "the tick's inputs")]
    pub fn build(
        &mut self,
        tables: &GridTables,
        pred: &Prediction,
        obstacles: &[Obstacle],
        rho_b: f64,
        epsilon_r: f64,
        use_accel: bool,
        speed_max: f64,
        substeps: u32,
    ) {
        let k1 = tables.delta.len();
        self.step = tables.step;
        self.speed_max = speed_max;
        self.substeps = substeps.max(1);
        self.g0.clear();
        self.g0.extend(pred.position.iter().map(|a| a.gain));
        self.g1.clear();
        self.g1.extend(pred.velocity.iter().map(|a| a.gain));
        self.offset.resize(obstacles.len(), Vec::new());
        self.radius.resize(obstacles.len(), Vec::new());
        self.slope.resize(obstacles.len(), Vec::new());
        self.offset.truncate(obstacles.len());
        self.radius.truncate(obstacles.len());
        self.slope.truncate(obstacles.len());
        self.start.clear();
        for (i, ob) in obstacles.iter().enumerate() {
            let a = if use_accel { ob.accel_bound } else { 0.0 };
            let rho = rho_b + ob.radius + epsilon_r;
            let (off, rad, slope) = (&mut self.offset[i], &mut self.radius[i], &mut self.slope[i]);
            off.clear();
            rad.clear();
            slope.clear();
            for k in 0..k1 {
                let d = tables.delta[k];
                off.push(pred.position[k].free - ob.position_r - d * ob.velocity_r);
                rad.push(rho + 0.5 * a * d * d);
                let rel = (pred.velocity[k].free - ob.velocity_r).norm();
                let prev = if k == 0 {
                    rel
                } else {
                    (pred.velocity[k - 1].free - ob.velocity_r).norm()
                };
                slope.push(rel.max(prev) + 0.5 * pred.free_accel_sup * tables.step + a * d);
            }
            // The same interval test on the sample-independent lower bound of the margin.
            let lower = |k: usize| off[k].norm() - self.g0[k] * speed_max - rad[k];
            let start = (1..k1)
                .find(|&k| {
                    let reach = (slope[k] + self.g1[k] * speed_max) * tables.step;
                    0.5 * (lower(k - 1) + lower(k)) - 0.5 * reach <= 0.0
                })
                .unwrap_or(k1);
            self.start.push(start);
        }
        self.order.clear();
        self.order.extend(0..obstacles.len());
        self.order.sort_by_key(|&i| self.start[i]);
    }

    /// The skip bound of obstacle i for samples with ‖v‖ ≤ `speed_max`: per grid point k,
    /// (C_k, E_k) with
    ///
    /// ```text
    /// C_k = Σ_{l=1..k} (|g0_l − g0_{l−1}| V + ‖d_l − d_{l−1}‖ + |ρ⁺_l − ρ⁺_{l−1}|),  C_0 = 0
    /// E_j = max_{l ≤ j} (C_{l−1} + C_l + (L_l⁰ + max(g1_l, 0) V) Δ)/2,              E_0 = 0
    /// ```
    ///
    /// (L_l⁰ the slope without its g1‖v‖ term). By the triangle inequality
    /// `|m_l − m_{l−1}| ≤ ‖p_l − p_{l−1}‖ + |ρ⁺_l − ρ⁺_{l−1}|` is at most C_l − C_{l−1}, so for
    /// j > k the decisive quantity of interval j, (m_{j−1} + m_j)/2 − L_j Δ/2, is at least
    /// (m_k + C_k) − E_j: no interval j with E_j < m_k + C_k can be flagged, and E is
    /// nondecreasing, so the GPU's membership test jumps from grid point k to the first j
    /// with E_j ≥ m_k + C_k (less a slack for f32; `shaders/cco.wgsl`, `CCO_SKIP_SLACK`). The
    /// CPU's test takes every interval (it rules most out without a square root instead).
    fn skip_bound(&self, i: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let (off, rad, slope) = (&self.offset[i], &self.radius[i], &self.slope[i]);
        let v = self.speed_max;
        let mut c_prev = 0.0;
        let mut e = 0.0_f64;
        (0..self.g0.len()).map(move |k| {
            if k == 0 {
                return (0.0, 0.0);
            }
            let c = c_prev
                + (self.g0[k] - self.g0[k - 1]).abs() * v
                + (off[k] - off[k - 1]).norm()
                + (rad[k] - rad[k - 1]).abs();
            let reach = (slope[k] + self.g1[k].max(0.0) * v) * self.step;
            e = e.max(0.5 * (c_prev + c + reach));
            c_prev = c;
            (c, e)
        })
    }

    /// The tables in the GPU kernels' f32 layout, into the given vectors (their allocations
    /// kept): (g0, g1, 0, 0) per grid point, obstacle rows obstacle-major in the scan order
    /// (with their skip bound, [`Self::skip_bound`]), and each obstacle's first interval (same
    /// order).
    pub fn gpu_rows(
        &self,
        grid: &mut Vec<[f32; 4]>,
        rows: &mut Vec<ObstacleRow>,
        start: &mut Vec<u32>,
    ) {
        let f = |x: f64| x as f32;
        grid.clear();
        grid.extend(
            self.g0
                .iter()
                .zip(&self.g1)
                .map(|(a, b)| [f(*a), f(*b), 0.0, 0.0]),
        );
        rows.clear();
        for &i in &self.order {
            for (k, (c, e)) in self.skip_bound(i).enumerate() {
                let d = &self.offset[i][k];
                rows.push(ObstacleRow {
                    offset_radius: [f(d.x), f(d.y), f(d.z), f(self.radius[i][k])],
                    slope: [f(self.slope[i][k]), f(c), f(e), 0.0],
                });
            }
        }
        start.clear();
        start.extend(self.order.iter().map(|&i| self.start[i] as u32));
    }

    /// Number of obstacles.
    #[must_use]
    pub fn obstacles(&self) -> usize {
        self.offset.len()
    }

    /// The sound membership test for velocity `v` [m/s]: `Some(t_col)` \[s\] when v ∈ CCO_b^τ
    /// (t_col as the module's doc defines it, from [`Self::collision_key`]), `None` when
    /// outside. Eq. (60) with the soundness bound; t_col of (77).
    #[must_use]
    pub fn time_to_collision(&self, v: &Vector3<f64>) -> Option<f64> {
        self.collision_key(v)
            .map(|key| t_col_seconds(key, self.step, self.substeps))
    }

    /// Where velocity `v` [m/s] may first meet an obstacle, as the key `k·S + j` (k the first
    /// flagged interval, 1 … K; j its sub-step, [`substep`]; S the sub-steps): None outside the
    /// CCO. The key orders as t_col does ([`t_col_seconds`]); the GPU computes the same key
    /// in f32.
    #[must_use]
    pub fn collision_key(&self, v: &Vector3<f64>) -> Option<u32> {
        let speed = v.norm();
        let k1 = self.g0.len();
        let s = self.substeps;
        let mut best: Option<u32> = None;
        for &i in &self.order {
            let (off, rad, slope) = (&self.offset[i], &self.radius[i], &self.slope[i]);
            // Intervals past the best one cannot lower the key; the best one itself can (a
            // smaller sub-step) unless its sub-step is 0.
            let limit = best.map_or(k1, |b| (b / s) as usize + usize::from(b % s != 0));
            let start = self.start[i];
            if start >= limit {
                continue;
            }
            let mut d2_prev = (self.g0[start - 1] * v + off[start - 1]).norm_squared();
            for k in start..limit {
                let d2 = (self.g0[k] * v + off[k]).norm_squared();
                let reach = (slope[k] + self.g1[k] * speed) * self.step;
                // Both margins above L_k Δ cannot flag the interval: decided without a sqrt.
                let (far_prev, far) = (rad[k - 1] + reach, rad[k] + reach);
                if d2_prev > far_prev * far_prev && d2 > far * far {
                    d2_prev = d2;
                    continue;
                }
                let (m_prev, m) = (d2_prev.sqrt() - rad[k - 1], d2.sqrt() - rad[k]);
                if 0.5 * (m_prev + m) - 0.5 * reach <= 0.0 {
                    let key = k as u32 * s + substep(m_prev, reach, s);
                    best = Some(best.map_or(key, |b| b.min(key)));
                    break;
                }
                d2_prev = d2;
            }
        }
        best
    }

    /// Sub-steps S of t_col ([`TCOL_SUBSTEPS`](super::params::TCOL_SUBSTEPS), or 1 for the grid value).
    #[must_use]
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// The sound test's decisive quantity per interval, without early exit: entry k (k ≥ 1) is
    /// `min_i [(m_{k−1} + m_k)/2 − L_k Δ/2]` over the obstacles (entry 0 is +∞); the sample's
    /// first flagged interval is the first k where it is ≤ 0. For judging how near a decision
    /// lies to its boundary (CPU–GPU comparisons); `+∞` everywhere without obstacles.
    #[must_use]
    pub fn interval_margins(&self, v: &Vector3<f64>) -> Vec<f64> {
        let speed = v.norm();
        let k1 = self.g0.len();
        let mut q = vec![f64::INFINITY; k1];
        for i in 0..self.offset.len() {
            let m = |k: usize| (self.g0[k] * v + self.offset[i][k]).norm() - self.radius[i][k];
            for (k, qk) in q.iter_mut().enumerate().skip(1) {
                let reach = (self.slope[i][k] + self.g1[k] * speed) * self.step;
                *qk = qk.min(0.5 * (m(k - 1) + m(k)) - 0.5 * reach);
            }
        }
        q
    }

    /// How near the sub-step of velocity `v`'s t_col lies to a sub-step boundary: over the
    /// obstacles that flag its first flagged interval k, the smallest distance \[m\] of the
    /// margin m_{k−1} to a boundary i·L_k Δ/S (i = 1 … S − 1) of [`substep`]; None outside the CCO
    /// or with the grid value (S = 1). For judging CPU–GPU comparisons, as
    /// [`Self::interval_margins`].
    #[must_use]
    pub fn substep_margin(&self, v: &Vector3<f64>) -> Option<f64> {
        let key = self.collision_key(v)?;
        if self.substeps <= 1 {
            return None;
        }
        let k = (key / self.substeps) as usize;
        let speed = v.norm();
        let s = f64::from(self.substeps);
        (0..self.offset.len())
            .filter_map(|i| {
                let m = |k: usize| (self.g0[k] * v + self.offset[i][k]).norm() - self.radius[i][k];
                let reach = (self.slope[i][k] + self.g1[k] * speed) * self.step;
                let flags = 0.5 * (m(k - 1) + m(k)) - 0.5 * reach <= 0.0;
                let first = (1..k).all(|l| {
                    let r = (self.slope[i][l] + self.g1[l] * speed) * self.step;
                    0.5 * (m(l - 1) + m(l)) - 0.5 * r > 0.0
                });
                (flags && first && reach > 0.0).then(|| {
                    // The boundaries between sub-steps j − 1 and j, j = 1 … S − 1 (at 0 and at
                    // L_k Δ the sub-step does not change).
                    let x = m(k - 1) * s / reach;
                    (x - x.round().clamp(1.0, s - 1.0)).abs() * reach / s
                })
            })
            .min_by(f64::total_cmp)
    }

    /// The plain grid test (membership only at δ_k, k = 1 … K), without the soundness bound;
    /// for measuring how many extra memberships the sound test declares.
    #[must_use]
    pub fn grid_only(&self, v: &Vector3<f64>) -> bool {
        self.first_grid_membership(v).is_some()
    }

    /// The first grid point δ_k (k = 1 … K) at which the plain point test puts `v` inside, over
    /// every obstacle \[s\] (no soundness bound): what a finer grid checks t_col against.
    #[must_use]
    pub fn first_grid_membership(&self, v: &Vector3<f64>) -> Option<f64> {
        (1..self.g0.len())
            .find(|&k| {
                (0..self.offset.len())
                    .any(|i| (self.g0[k] * v + self.offset[i][k]).norm() <= self.radius[i][k])
            })
            .map(|k| k as f64 * self.step)
    }
}

/// The sub-step j ∈ [0, S − 1] of a flagged interval at which the sound bound may first reach
/// the obstacle: the margin is at least `m_prev − L_k s` at time s into the interval, so none
/// is reached before `s = m_prev / L_k`; j = ⌊S s/Δ⌋ = ⌊S m_prev/(L_k Δ)⌋ (`reach` = L_k Δ \[m\]),
/// capped at S − 1, and 0 when `m_prev` ≤ 0 or S = 1. Rounded down, so t_col stays a lower
/// bound. The GPU's twin is `substep` in `shaders/cco.wgsl` (f32).
#[must_use]
pub fn substep(m_prev: f64, reach: f64, substeps: u32) -> u32 {
    if substeps <= 1 || m_prev <= 0.0 {
        0
    } else if m_prev >= reach {
        substeps - 1
    } else {
        // In [0, S): the cast truncates (floor of a nonnegative number).
        ((f64::from(substeps) * m_prev / reach) as u32).min(substeps - 1)
    }
}

/// t_col \[s\] of a collision key `k·S + j` on a grid of step `step` \[s\] with S = `substeps`:
/// Δ (k − 1 + j/S) = Δ (key − S)/S, strictly increasing in the key (keys are integers below
/// 2³², so distinct keys stay distinct through the product; the division by S, a power of
/// two, is exact).
#[must_use]
pub fn t_col_seconds(key: u32, step: f64, substeps: u32) -> f64 {
    step * f64::from(key - substeps) / f64::from(substeps)
}

#[cfg(test)]
mod tests {
    use crate::control::ControlGains;
    use crate::guidance::backend::SyntheticTick;
    use crate::guidance::samples::velocity_ball;
    use crate::guidance::{Guidance, GuidanceParams, Mode};
    use crate::model::vehicle::Vehicle;

    #[test]
    fn the_skip_bound_never_passes_over_an_interval_that_can_be_flagged() {
        // Every interval j > k has decisive quantity (m_{j−1} + m_j)/2 − L_j Δ/2 at least
        // (m_k + C_k) − E_j, for 200 samples within the speed bound, every obstacle and every
        // pair k < j of the paper's grid (5 and 16 obstacles). Tolerance 1e-9 m: f64 rounding
        // of sums of a hundred terms of at most tens of metres.
        for n_obs in [5, 16] {
            let tick = SyntheticTick::new(801, 50, n_obs);
            let mut g = Guidance::new(
                Mode::Robust,
                GuidanceParams::paper(),
                &ControlGains::default(),
                &Vehicle::quad_x(),
                0.05,
            )
            .unwrap();
            g.solve(&tick.problem(), false);
            let t = g.cco_tables();
            let samples = velocity_ball(200, t.speed_max, 3);
            let mut skipped = 0usize;
            for i in 0..t.obstacles() {
                let bound: Vec<(f64, f64)> = t.skip_bound(i).collect();
                for v in &samples {
                    let speed = v.norm();
                    let m = |k: usize| (t.g0[k] * v + t.offset[i][k]).norm() - t.radius[i][k];
                    for k in 0..t.g0.len() {
                        let reach = m(k) + bound[k].0;
                        for (j, &(_, e)) in bound.iter().enumerate().skip(k + 1) {
                            let q = 0.5 * (m(j - 1) + m(j))
                                - 0.5 * (t.slope[i][j] + t.g1[j] * speed) * t.step;
                            assert!(
                                q >= reach - e - 1e-9,
                                "{n_obs} obstacles, obstacle {i}, k {k}, j {j}: {q} < {} − {e}",
                                reach
                            );
                            skipped += usize::from(e < reach);
                        }
                    }
                }
            }
            // The bound does skip (else the test would pass on any table).
            assert!(skipped > 0, "{n_obs} obstacles: no interval skipped");
        }
    }
}

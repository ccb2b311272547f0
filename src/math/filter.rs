//! Reference filters (paper §4, eqs (45)–(48)) and their exact propagation (eqs (53), (54), (74)
//! and Appendix A).
//!
//! Both filters act on each axis alike (SPEC §2), so they are written once as a **scalar chain**:
//! `m` equal first-order lags `(τ d/dt + 1)^m w = u`, optionally preceded by an integrator.
//!
//! - Heading filter (45): `m = h`, no integrator, state `(ψ̄, ψ̄', …, ψ̄^(h−1))`.
//! - Position filter (47): `m = h + 1` on the velocity, plus the integrator to the position,
//!   state `(r̄, r̄', …, r̄^(h+1))`; the 3-D filter is `A = A_s ⊗ I3`, `B = b ⊗ I3`.
//!
//! The last row of the lag part is `w^(m) = Σ_{k<m} −C(m,k) τ^{−(m−k)} w^(k) + τ^{−m} u`, which
//! is `E_{k+1}` of (45) for `m = h` and `A_{k+1}` of (47) for `m = h + 1`.
//!
//! # Exact propagation over δt with a constant input (derivation)
//!
//! Let `A_w` be the `m × m` companion matrix of the lags and `λ = 1/τ`. Its characteristic
//! polynomial is `(s + λ)^m`, so by Cayley–Hamilton `N = A_w + λ I` is nilpotent (`N^m = 0`) and
//!
//! ```text
//! e^{A_w t} = e^{−λt} Σ_{k<m} t^k/k! · N^k                                   (E)
//! S(t)      = ∫₀ᵗ e^{A_w s} ds = Σ_{k<m} N^k ∫₀ᵗ s^k/k! e^{−λs} ds
//!           = Σ_{k<m} N^k · λ^{−(k+1)} · P(k+1, λt)                           (S)
//! ```
//!
//! with `P(k+1, x) = 1 − e^{−x} Σ_{j≤k} x^j/j! = e^{−x} Σ_{j>k} x^j/j!` (the regularized lower
//! incomplete gamma function; the series form is used for small `x` to avoid cancellation).
//! A constant input `u` has the equilibrium `w∞ = u·e₁` (`w = u`, derivatives zero), so
//!
//! ```text
//! w(t) = e^{A_w t} w(0) + (I − e^{A_w t}) e₁ u
//! p(t) = p(0) + u t + e₁ᵀ S(t) (w(0) − e₁ u)            (integrator: p' = w₀)
//! ```
//!
//! which is eq. (53) `y(t) = Φ(δt) y(0) + γ(δt) u` with the blocks written out in
//! [`ChainFilter::transition`]. `G1(δt)` of eq. (54) is `γ₀(δt)·I3` (named `g0` in SPEC §2).
//! The tests check Φ and γ against nalgebra's `Matrix::exp` of Appendix A's augmented matrix and
//! against a fine RK4 integration of (45)/(47).

use nalgebra::{DMatrix, DVector, Vector3};

use crate::error::ParamError;

/// Which of the two reference filters a chain is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChainKind {
    /// Heading filter (45): `h` lags, state `(ψ̄, …, ψ̄^(h−1))`.
    Heading,
    /// Position filter (47): `h + 1` lags on the velocity and an integrator, state
    /// `(r̄, r̄', …, r̄^(h+1))`.
    Position,
}

/// One scalar chain of a reference filter; see the module documentation.
#[derive(Clone, Debug)]
pub struct ChainFilter {
    kind: ChainKind,
    /// Smoothness parameter h of Assumption 2 (≥ 2).
    h: usize,
    /// Time constant τ_ψ or τ_p \[s\].
    tau: f64,
    /// Number of equal lags m.
    lags: usize,
    /// Last row of the state matrix over the lag states: `−C(m,k) τ^{−(m−k)}`, k = 0…m−1.
    lag_row: Vec<f64>,
}

/// Exact transition of a scalar chain over one δt: `y(t₀ + δt) = Φ y(t₀) + γ u` (eq. 53).
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// Free response e^{A_s δt}, row-major, `n × n`.
    pub phi: Vec<f64>,
    /// Forced response to a unit constant input, length `n`.
    pub gamma: Vec<f64>,
    /// State length n.
    pub n: usize,
}

/// Binomial coefficient C(n, k) as f64.
fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// Regularized lower incomplete gamma `P(k+1, x) = 1 − e^{−x} Σ_{j≤k} x^j/j!` for x ≥ 0.
fn lower_gamma_regularized(k: usize, x: f64) -> f64 {
    if x < 1.0 + k as f64 {
        // Series e^{−x} Σ_{j>k} x^j/j!: every term positive, no cancellation.
        let mut term = (1..=k + 1).fold(1.0, |t, j| t * x / j as f64);
        let mut sum: f64 = 0.0;
        let mut j = k + 1;
        while term > 1e-18 * sum.max(f64::MIN_POSITIVE) {
            sum += term;
            j += 1;
            term *= x / j as f64;
        }
        (-x).exp() * sum
    } else {
        let mut term = 1.0;
        let mut partial = 1.0;
        for j in 1..=k {
            term *= x / j as f64;
            partial += term;
        }
        1.0 - (-x).exp() * partial
    }
}

/// `∫₀ˣ P(m, u) du = x P(m, x) − m P(m+1, x) = e^{−x} Σ_{i>m} (i − m) x^i/i!` for x ≥ 0 (the
/// series, all terms positive, for small x; the difference, free of cancellation there, for
/// large x). `λ⁻¹` times this is the position filter's forced gain g0 (with m = h + 1 lags).
fn lower_gamma_integral(m: usize, x: f64) -> f64 {
    if x < 1.0 + m as f64 {
        let mut term = (1..=m + 1).fold(1.0, |t, j| t * x / j as f64); // x^{m+1}/(m+1)!
        let mut sum: f64 = 0.0;
        let mut i = m + 1;
        loop {
            let add = (i - m) as f64 * term;
            sum += add;
            if add <= 1e-18 * sum {
                break;
            }
            i += 1;
            term *= x / i as f64;
        }
        (-x).exp() * sum
    } else {
        x * lower_gamma_regularized(m - 1, x) - m as f64 * lower_gamma_regularized(m, x)
    }
}

impl ChainFilter {
    /// Builds the chain of filter `kind` for smoothness `h ≥ 2` and time constant `tau` \[s\].
    pub fn new(kind: ChainKind, h: usize, tau: f64) -> Result<Self, ParamError> {
        ParamError::check_range("h", h as f64, 2.0, 8.0)?;
        ParamError::check_positive(
            match kind {
                ChainKind::Heading => "tau_psi",
                ChainKind::Position => "tau_p",
            },
            tau,
        )?;
        let lags = match kind {
            ChainKind::Heading => h,
            ChainKind::Position => h + 1,
        };
        let lag_row = (0..lags)
            .map(|k| -binomial(lags, k) * tau.powi(-((lags - k) as i32)))
            .collect();
        Ok(Self {
            kind,
            h,
            tau,
            lags,
            lag_row,
        })
    }

    /// The filter kind.
    #[must_use]
    pub fn kind(&self) -> ChainKind {
        self.kind
    }

    /// Smoothness parameter h.
    #[must_use]
    pub fn h(&self) -> usize {
        self.h
    }

    /// Time constant \[s\].
    #[must_use]
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// State length: `h` for the heading filter, `h + 2` for the position filter.
    #[must_use]
    pub fn len(&self) -> usize {
        self.lags + self.offset()
    }

    /// A chain always has states; provided for API completeness with [`Self::len`].
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Index of the first lag state (1 when an integrator precedes the lags).
    fn offset(&self) -> usize {
        match self.kind {
            ChainKind::Heading => 0,
            ChainKind::Position => 1,
        }
    }

    /// Input gain `τ^{−m}` (the nonzero entry of F in (45) or B in (47)).
    #[must_use]
    pub fn input_gain(&self) -> f64 {
        self.tau.powi(-(self.lags as i32))
    }

    /// The scalar state matrix `A_s` of (45) (`E`) or (47), `n × n`.
    #[must_use]
    pub fn state_matrix(&self) -> DMatrix<f64> {
        let n = self.len();
        let mut a = DMatrix::zeros(n, n);
        for i in 0..n - 1 {
            a[(i, i + 1)] = 1.0;
        }
        let off = self.offset();
        for (k, &c) in self.lag_row.iter().enumerate() {
            a[(n - 1, off + k)] = c;
        }
        a
    }

    /// The scalar input vector `b` of (45) (`F`) or (47), length n.
    #[must_use]
    pub fn input_vector(&self) -> DVector<f64> {
        let mut b = DVector::zeros(self.len());
        b[self.len() - 1] = self.input_gain();
        b
    }

    /// The highest derivative, which the input drives directly and which jumps when the input
    /// steps: `y^(n) = (A_s y + b u)_{n−1}` — the snap `r̄⁽⁴⁾` (h = 2) of (47) or `ψ̄^(h)` of (45).
    #[must_use]
    pub fn top_derivative<T>(&self, state: &[T], u: T) -> T
    where
        T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
    {
        let off = self.offset();
        let mut acc = u * self.input_gain();
        for (k, &c) in self.lag_row.iter().enumerate() {
            acc = acc + state[off + k] * c;
        }
        acc
    }

    /// Exact transition over `dt ≥ 0` with a constant input; see the module derivation (E), (S).
    #[must_use]
    pub fn transition(&self, dt: f64) -> Transition {
        let m = self.lags;
        let lambda = 1.0 / self.tau;
        // Nilpotent N = A_w + λI and its powers N^k, k < m.
        let mut nil = DMatrix::<f64>::zeros(m, m);
        for i in 0..m - 1 {
            nil[(i, i + 1)] = 1.0;
        }
        for (k, &c) in self.lag_row.iter().enumerate() {
            nil[(m - 1, k)] += c;
        }
        for i in 0..m {
            nil[(i, i)] += lambda;
        }
        let mut e = DMatrix::<f64>::zeros(m, m);
        let mut s = DMatrix::<f64>::zeros(m, m);
        let mut nk = DMatrix::<f64>::identity(m, m);
        let mut tk_over_kfact = 1.0;
        let decay = (-lambda * dt).exp();
        for k in 0..m {
            e += &nk * (decay * tk_over_kfact);
            s += &nk * (lambda.powi(-(k as i32 + 1)) * lower_gamma_regularized(k, lambda * dt));
            nk = &nk * &nil;
            tk_over_kfact *= dt / (k + 1) as f64;
        }
        let n = self.len();
        let off = self.offset();
        let mut phi = vec![0.0; n * n];
        let mut gamma = vec![0.0; n];
        let x = lambda * dt;
        for i in 0..m {
            for j in 0..m {
                phi[(off + i) * n + off + j] = e[(i, j)];
            }
            // (I − E) e₁; its first entry 1 − E₀₀ = P(m, λδt) without the cancellation of the
            // subtraction at small δt.
            gamma[off + i] = if i == 0 {
                lower_gamma_regularized(m - 1, x)
            } else {
                -e[(i, 0)]
            };
        }
        if self.kind == ChainKind::Position {
            phi[0] = 1.0;
            for j in 0..m {
                phi[1 + j] = s[(0, j)];
            }
            // g0 = δt − S₀₀ = ∫₀^δt (1 − E₀₀(s)) ds = λ⁻¹ ∫₀ˣ P(m, u) du.
            gamma[0] = lower_gamma_integral(m, x) / lambda;
        }
        Transition { phi, gamma, n }
    }
}

impl Transition {
    /// Applies `y ← Φ y + γ u` to a state of any vector type (f64 for the heading, `Vector3`
    /// for the position, where it acts on each axis alike). `scratch` must hold `n` entries.
    pub fn apply<T>(&self, state: &mut [T], u: T, scratch: &mut [T])
    where
        T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
    {
        let n = self.n;
        for ((out, row), &g) in scratch[..n]
            .iter_mut()
            .zip(self.phi.chunks_exact(n))
            .zip(&self.gamma)
        {
            *out = row
                .iter()
                .zip(&state[..n])
                .fold(u * g, |acc, (&p, &y)| acc + y * p);
        }
        state[..n].copy_from_slice(&scratch[..n]);
    }

    /// `G1(δt)` of eq. (54) as the scalar `g0` with `G1 = g0·I3`.
    #[must_use]
    pub fn g0(&self) -> f64 {
        self.gamma[0]
    }
}

/// Reference filter state: the position filter rows `(r̄, r̄', …, r̄^(h+1))` [m, m/s, …] and
/// the heading filter rows `(ψ̄, …, ψ̄^(h−1))` [rad, rad/s, …], all in the reference frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceState {
    /// Position filter rows, length h + 2.
    pub position: Vec<Vector3<f64>>,
    /// Heading filter rows, length h.
    pub heading: Vec<f64>,
}

impl ReferenceState {
    /// Eqs (46) and (48): `y_ψ(0) = (ψ(0), ψ̇(0), 0, …)`, `y_p(0) = (r(0), v(0), 0, …)`.
    /// The acceleration and jerk rows stay zero here; the controller's initial-command rule
    /// ((38) and the corrected (42), see `control::initial_reference`) may set them.
    ///
    /// # Panics
    /// If `h < 2` (Assumption 2 needs h ≥ 2; the filters reject it too).
    #[must_use]
    pub fn initial(
        h: usize,
        r0_r: Vector3<f64>,
        v0_r: Vector3<f64>,
        psi0: f64,
        psi_dot0: f64,
    ) -> Self {
        assert!(h >= 2, "the reference filters need h >= 2, got {h}");
        let mut position = vec![Vector3::zeros(); h + 2];
        position[0] = r0_r;
        position[1] = v0_r;
        let mut heading = vec![0.0; h];
        heading[0] = psi0;
        heading[1] = psi_dot0;
        Self { position, heading }
    }

    /// Smoothness parameter h of this state.
    #[must_use]
    pub fn h(&self) -> usize {
        self.heading.len()
    }
}

/// The pair of reference filters with their exact one-step transitions, propagated at a fixed
/// step (the control rate) with the target held constant over each step.
#[derive(Clone, Debug)]
pub struct ReferenceFilters {
    /// Position chain (47).
    pub position: ChainFilter,
    /// Heading chain (45).
    pub heading: ChainFilter,
    step_position: Transition,
    step_heading: Transition,
    dt: f64,
    scratch_position: Vec<Vector3<f64>>,
    scratch_heading: Vec<f64>,
}

impl ReferenceFilters {
    /// Filters for smoothness `h`, time constants `tau_p`, `tau_psi` \[s\], stepped every `dt` \[s\].
    pub fn new(h: usize, tau_p: f64, tau_psi: f64, dt: f64) -> Result<Self, ParamError> {
        ParamError::check_positive("dt", dt)?;
        let position = ChainFilter::new(ChainKind::Position, h, tau_p)?;
        let heading = ChainFilter::new(ChainKind::Heading, h, tau_psi)?;
        Ok(Self {
            step_position: position.transition(dt),
            step_heading: heading.transition(dt),
            scratch_position: vec![Vector3::zeros(); position.len()],
            scratch_heading: vec![0.0; heading.len()],
            position,
            heading,
            dt,
        })
    }

    /// The fixed step \[s\].
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Advances `state` by one step with target velocity `v_star_r` [m/s] and target heading
    /// `psi_star` \[rad\] held constant (eq. 53 for both filters).
    pub fn step(&mut self, state: &mut ReferenceState, v_star_r: Vector3<f64>, psi_star: f64) {
        self.step_position
            .apply(&mut state.position, v_star_r, &mut self.scratch_position);
        self.step_heading
            .apply(&mut state.heading, psi_star, &mut self.scratch_heading);
    }

    /// The reference snap (or the derivative after the last row) `r̄^(h+2)` [m/s^(h+2)].
    #[must_use]
    pub fn position_top(&self, state: &ReferenceState, v_star_r: Vector3<f64>) -> Vector3<f64> {
        self.position.top_derivative(&state.position, v_star_r)
    }

    /// The heading's highest derivative `ψ̄^(h)` [rad/s^h].
    #[must_use]
    pub fn heading_top(&self, state: &ReferenceState, psi_star: f64) -> f64 {
        self.heading.top_derivative(&state.heading, psi_star)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn incomplete_gamma_branches_agree() {
        // Both evaluations of P(k+1, x) agree where they meet; tolerance 1e-14 (a few ulps of
        // sums of order one).
        for k in 0..4 {
            let x = 1.0 + k as f64;
            let series = {
                let mut term = (1..=k + 1).fold(1.0, |t, j| t * x / j as f64);
                let mut sum = 0.0;
                for j in k + 2..80 {
                    sum += term;
                    term *= x / j as f64;
                }
                (-x).exp() * sum
            };
            assert!((lower_gamma_regularized(k, x) - series).abs() < 1e-14);
        }
    }

    #[test]
    fn forced_gains_keep_their_digits_at_small_steps() {
        // g0(δt) ≈ λ⁻¹ e^{−x} [x^{m+1}/(m+1)! + 2 x^{m+2}/(m+2)!] for x = λ δt → 0: the closed form
        // keeps its relative precision (1e-9, the truncation of the three-term series at
        // δt = 0.1 ms) down to δt = 1 µs, where the subtraction
        // δt − S₀₀ lost all of it.
        let chain = ChainFilter::new(ChainKind::Position, 2, 0.15).unwrap();
        let lambda = 1.0 / 0.15;
        for &dt in &[1e-6, 1e-5, 1e-4] {
            let x: f64 = lambda * dt;
            let lead = (-x).exp()
                * (x.powi(4) / 24.0 + 2.0 * x.powi(5) / 120.0 + 3.0 * x.powi(6) / 720.0)
                / lambda;
            let g0 = chain.transition(dt).g0();
            assert!(((g0 - lead) / lead).abs() < 1e-9, "dt={dt}: {g0} vs {lead}");
            let v_gain = chain.transition(dt).gamma[1];
            let v_lead = (-x).exp() * (x.powi(3) / 6.0 + x.powi(4) / 24.0 + x.powi(5) / 120.0);
            assert!(((v_gain - v_lead) / v_lead).abs() < 1e-9, "dt={dt}");
        }
        // Both branches of the integral agree where they meet (x = m + 1).
        let m = 3;
        let x = 1.0 + m as f64;
        let diff = x * lower_gamma_regularized(m - 1, x) - m as f64 * lower_gamma_regularized(m, x);
        assert!((lower_gamma_integral(m, x - 1e-12) - diff).abs() < 1e-11);
    }

    #[test]
    fn binomials() {
        assert_eq!(binomial(3, 0), 1.0);
        assert_eq!(binomial(3, 1), 3.0);
        assert_eq!(binomial(3, 2), 3.0);
        assert_eq!(binomial(4, 2), 6.0);
    }
}

//! Multi-input high-order sliding-mode differentiator (Levant's recursive form), paper eqs (35)
//! and (56), with the convergence measure of eq. (58).
//!
//! For an input `f(t) ∈ R³` whose n-th derivative has Lipschitz constant below `γ` (per axis),
//!
//! ```text
//! ż₀ = w₀,  w₀ = −Λ₀ γ^{1/(n+1)} |z₀ − f|^{n/(n+1)} sign(z₀ − f) + z₁
//! ż_k = w_k, w_k = −Λ_k γ^{1/(n+1−k)} |η_k|^{(n−k)/(n+1−k)} sign(η_k) + z_{k+1},  η_k = z_k − w_{k−1}
//! ż_n = −Λ_n γ sign(η_n)
//! ```
//!
//! all per axis. `z_k` converges in finite time to `f^(k)`. The differentiator is integrated at a
//! fixed step δ (the control rate) by explicit Euler plus the Taylor terms of Livne & Levant
//! (2014, "Proper discretization of homogeneous differentiators"):
//! `z_k ← z_k + δ w_k + Σ_{j=2}^{n−k} δ^j/j! z_{k+j}`. Plain Euler makes `z₁` estimate the forward
//! difference, i.e. `f'(t + δ/2)`, a bias of `f''δ/2` (1.1e-3 for f'' = 2.2 at 1 kHz); with the
//! Taylor terms the bias is gone (measured 1.9e-5, see `tests/it/math_differentiator.rs`).

use nalgebra::Vector3;

use crate::error::ParamError;

/// Gains of a differentiator of order n: `Λ₀ … Λ_n` (diagonals) and the Lipschitz bound `γ`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DifferentiatorGains {
    /// Diagonals of Λ₀ … Λ_n (n + 1 entries).
    pub lambda: Vec<[f64; 3]>,
    /// Lipschitz constant vector γ of the input's n-th derivative.
    pub gamma: [f64; 3],
}

impl DifferentiatorGains {
    /// The same scalar gains on every axis.
    #[must_use]
    pub fn uniform(lambda: &[f64], gamma: f64) -> Self {
        Self {
            lambda: lambda.iter().map(|&l| [l; 3]).collect(),
            gamma: [gamma; 3],
        }
    }

    /// Order n = number of gains − 1.
    #[must_use]
    pub fn order(&self) -> usize {
        self.lambda.len().saturating_sub(1)
    }

    /// Checks the gains: order 1…8, every gain and γ positive and finite, `Λ_n > 1` (Lemmas 2
    /// and 4 ask `Λ_n 1 > 1`; the paper's Table 1 uses `Λ₂^p = 1`, so equality is accepted).
    pub fn validate(&self, name: &str) -> Result<(), ParamError> {
        ParamError::check_range(&format!("{name}.order"), self.order() as f64, 1.0, 8.0)?;
        for (k, l) in self.lambda.iter().enumerate() {
            for &x in l {
                ParamError::check_positive(&format!("{name}.lambda[{k}]"), x)?;
            }
        }
        for &x in &self.gamma {
            ParamError::check_positive(&format!("{name}.gamma"), x)?;
        }
        for &x in &self.lambda[self.order()] {
            ParamError::check_range(&format!("{name}.lambda[n]"), x, 1.0, f64::INFINITY)?;
        }
        Ok(())
    }
}

/// State of one differentiator (eqs 35/56).
#[derive(Clone, Debug)]
pub struct Differentiator {
    n: usize,
    /// Per-stage gain `Λ_k γ^{1/(n+1−k)}`, per axis.
    gain: Vec<Vector3<f64>>,
    /// Per-stage exponent `(n−k)/(n+1−k)`.
    exponent: Vec<f64>,
    z: Vec<Vector3<f64>>,
    w: Vec<Vector3<f64>>,
    /// `η_k`, k = 1…n (index 0 holds `z₀ − f`).
    eta: Vec<Vector3<f64>>,
    /// `ż_n` of the last evaluation.
    zn_dot: Vector3<f64>,
}

/// `|x|^p sign(x)`, with the common exponents computed without `powf`.
#[inline]
fn signed_power(x: f64, p: f64) -> f64 {
    let a = x.abs();
    let m = if p == 0.5 {
        a.sqrt()
    } else if p == 2.0 / 3.0 {
        (a * a).cbrt()
    } else if p == 0.0 {
        1.0
    } else {
        a.powf(p)
    };
    if x > 0.0 {
        m
    } else if x < 0.0 {
        -m
    } else {
        0.0
    }
}

impl Differentiator {
    /// A differentiator with `gains`, started at `z₀ = f0`, `z_k = 0` (k ≥ 1) as the paper sets.
    pub fn new(gains: &DifferentiatorGains, f0: Vector3<f64>) -> Result<Self, ParamError> {
        gains.validate("differentiator")?;
        let n = gains.order();
        let gamma = Vector3::from(gains.gamma);
        let gain = (0..=n)
            .map(|k| {
                let root = 1.0 / (n + 1 - k) as f64;
                Vector3::from(gains.lambda[k]).component_mul(&gamma.map(|g| g.powf(root)))
            })
            .collect();
        let exponent = (0..=n)
            .map(|k| (n - k) as f64 / (n + 1 - k) as f64)
            .collect();
        let mut z = vec![Vector3::zeros(); n + 1];
        z[0] = f0;
        Ok(Self {
            n,
            gain,
            exponent,
            z,
            w: vec![Vector3::zeros(); n],
            eta: vec![Vector3::zeros(); n + 1],
            zn_dot: Vector3::zeros(),
        })
    }

    /// Order n.
    #[must_use]
    pub fn order(&self) -> usize {
        self.n
    }

    /// Evaluates the right-hand side for the current sample `f` (eqs 35/56): sets `w_k`, `η_k`
    /// and `ż_n`, without advancing the state.
    pub fn evaluate(&mut self, f: &Vector3<f64>) {
        let mut err = self.z[0] - f;
        self.eta[0] = err;
        for k in 0..self.n {
            let g = &self.gain[k];
            let p = self.exponent[k];
            let corr = Vector3::new(
                g.x * signed_power(err.x, p),
                g.y * signed_power(err.y, p),
                g.z * signed_power(err.z, p),
            );
            self.w[k] = self.z[k + 1] - corr;
            err = self.z[k + 1] - self.w[k];
            self.eta[k + 1] = err;
        }
        let g = &self.gain[self.n];
        self.zn_dot = -Vector3::new(
            g.x * signed_power(err.x, 0.0),
            g.y * signed_power(err.y, 0.0),
            g.z * signed_power(err.z, 0.0),
        );
    }

    /// Advances the state by one explicit-Euler step of `dt` \[s\] with the last evaluation.
    pub fn advance(&mut self, dt: f64) {
        for k in 0..self.n {
            // Livne–Levant Taylor terms Σ_{j≥2} dt^j/j! z_{k+j} (computed from the state before
            // this update, since k increases and z_{k+j} with j ≥ 2 is updated later).
            let mut taylor = Vector3::zeros();
            let mut c = dt;
            for j in 2..=self.n - k {
                c *= dt / j as f64;
                taylor += self.z[k + j] * c;
            }
            self.z[k] += self.w[k] * dt + taylor;
        }
        self.z[self.n] += self.zn_dot * dt;
    }

    /// Evaluates at sample `f` and advances by `dt`.
    pub fn update(&mut self, f: &Vector3<f64>, dt: f64) {
        self.evaluate(f);
        self.advance(dt);
    }

    /// `z_k`, the estimate of `f^(k)`.
    #[must_use]
    pub fn z(&self, k: usize) -> Vector3<f64> {
        self.z[k]
    }

    /// `w_k = ż_k` of the last evaluation (k < n), or `ż_n` for k = n.
    #[must_use]
    pub fn z_dot(&self, k: usize) -> Vector3<f64> {
        if k < self.n { self.w[k] } else { self.zn_dot }
    }

    /// Eq. (58)'s left side: `‖z₀ − f‖ + ‖η₁‖ + … + ‖η_n‖` of the last evaluation.
    #[must_use]
    pub fn convergence_measure(&self) -> f64 {
        self.eta.iter().map(|e| e.norm()).sum()
    }
}

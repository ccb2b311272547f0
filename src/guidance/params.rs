//! Guidance parameters (paper Table 1, SPEC §4) and modes (SPEC §3). The controller gains the
//! guidance must assume are [`crate::control::ControlGains`], taken from the controller.

use serde::{Deserialize, Serialize};

use crate::error::ParamError;
use crate::math::differentiator::DifferentiatorGains;

/// Guidance modes of SPEC §3.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// The paper's method: estimated obstacle accelerations, ε^r tightening, V ⊖ B(0, ε^v),
    /// thrust test (72).
    Robust,
    /// As `robust` without the thrust test.
    RobustNoThrust,
    /// Constant-velocity obstacles, no ε^r tightening, samples in V, no thrust test.
    OriginalCco,
}

impl Mode {
    /// All modes, in the order of the paper's comparison.
    pub const ALL: [Mode; 3] = [Mode::Robust, Mode::RobustNoThrust, Mode::OriginalCco];

    /// The name used in JSON and on the command line.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Robust => "robust",
            Self::RobustNoThrust => "robust-no-thrust",
            Self::OriginalCco => "original-cco",
        }
    }

    /// Whether obstacle accelerations are bounded by their estimates (else taken as 0).
    #[must_use]
    pub fn uses_acceleration_bounds(self) -> bool {
        !matches!(self, Self::OriginalCco)
    }

    /// Whether the tracking bounds ε^r, ε^v tighten the sets.
    #[must_use]
    pub fn tightens(self) -> bool {
        !matches!(self, Self::OriginalCco)
    }

    /// Whether the rotor-thrust test (72) is applied.
    #[must_use]
    pub fn checks_thrust(self) -> bool {
        matches!(self, Self::Robust)
    }

    /// Whether the plant saturates the rotors in simulations of this mode (SPEC §3: the
    /// comparison modes get the force they ask for).
    #[must_use]
    pub fn saturates_rotors(self) -> bool {
        matches!(self, Self::Robust)
    }
}

/// How the fallback of (77) ranks candidates that are all inside the CCO: by which time to
/// collision t_col (`params.fallback`, `--fallback`).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Fallback {
    /// t_col resolved inside the first flagged grid interval: the earliest time the sound
    /// bound lets the margin reach zero, on [`TCOL_SUBSTEPS`] sub-steps of the interval
    /// (`guidance::cco`). The product's default.
    #[default]
    Continuous,
    /// t_col as the start of the first flagged grid interval (a multiple of Δ), ties to the
    /// lower cost: the rule of the earlier tables, kept for reproducing them.
    Grid,
}

/// Sub-steps of a grid interval on which the continuous t_col is resolved (2⁸: Δ/256, 0.2 ms
/// with Δ = 0.05 s). The GPU's fallback key packs the sub-step beside the interval and the
/// rank in 32 bits; 8 bits keep the 65 537 samples of the service's largest request (17 rank
/// bits) on the device with the paper's grid (K = 100, 7 bits).
pub const TCOL_SUBSTEPS: u32 = 256;

impl Fallback {
    /// The JSON and command-line name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Continuous => "continuous",
            Self::Grid => "grid",
        }
    }

    /// Sub-steps per grid interval of this rule's t_col: [`TCOL_SUBSTEPS`], or 1 (the grid).
    #[must_use]
    pub fn substeps(self) -> u32 {
        match self {
            Self::Continuous => TCOL_SUBSTEPS,
            Self::Grid => 1,
        }
    }
}

/// Guidance parameters. The names are those of the solve request's `params` (SPEC §5), which
/// also carries the [`ControlGains`](crate::control::ControlGains) (`h`, `gravity`, `k1`–`k3`): those are the controller's,
/// and the guidance takes them from the controller parameters it flies with
/// (`GuidanceTables::new`), never a copy of its own.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuidanceParams {
    /// Position filter time constant τ_p \[s\].
    pub tau_p: f64,
    /// Heading filter time constant τ_ψ \[s\].
    pub tau_psi: f64,
    /// Horizon τ \[s\].
    pub horizon: f64,
    /// Position tracking bound ε^r \[m\] (49).
    pub epsilon_r: f64,
    /// Velocity tracking bound ε^v [m/s] (50).
    pub epsilon_v: f64,
    /// Speed limit of V [m/s].
    pub v_max: f64,
    /// f^max of Assumption 4 \[N\] (ΔF of (66)).
    pub f_max: [f64; 3],
    /// Half-widths of the box ΔW̄ of (71) [rad/s²], estimated by `ccoguide calibrate`.
    pub delta_w: [f64; 3],
    /// Gain k of v_pref's magnitude min(speed limit, k·distance) [1/s] (SPEC §4).
    pub k_pref: f64,
    /// How the fallback of (77) ranks candidates inside the CCO ([`Fallback`]).
    pub fallback: Fallback,
}

/// Half-widths of ΔW̄ shipped as the default [rad/s²]: the recommendation of
/// `ccoguide calibrate --runs 64 --iterations 6 --seed 1`: margin 1.5 over the largest |δω̄|
/// measured in the 5 × 64 twenty-second robust flights after the first iteration (README,
/// "Calibration": [2.9993, 3.0417, 0.6392]), rounded up.
pub const DEFAULT_DELTA_W: [f64; 3] = [3.00, 3.05, 0.64];

/// The paper's horizon τ \[s\] (`--params '{"horizon": 5}'` with `--samples paper` is the
/// paper's Algorithm 1 set-up).
pub const PAPER_HORIZON: f64 = 5.0;

/// The product's horizon τ \[s\], set from the Monte Carlo of the scenario suite (docs/fallback.md,
/// "Goal reach"). With the grid t_col, τ = 2.5 s was the choice (`paper-mc`: robust CR 1 %,
/// 2 %, 2 % and goal reach 92 %, 72 %, 39 % at τ = 2.5, 3.5, 5 s): a longer horizon puts
/// every sample inside the CCO more often, and (77) flees rather than approaches. With the
/// continuous t_col every robust collision of the suite but one went away at τ = 2.5 s, and
/// τ = 2 s (with the `default` preset's 400 local samples and escalation) reached the goal in
/// 97–100 % of each scenario's runs with no collision (`ccoguide montecarlo --suite --runs 100
/// --modes robust`; over 1 000 runs each: CR 0.13 %, goal reach 93.6 % on `crowd` and
/// 98.0–99.8 % elsewhere).
pub const DEFAULT_HORIZON: f64 = 2.0;

impl Default for GuidanceParams {
    /// Paper Table 1 and SPEC §4: τ_p = 0.15 s, τ_ψ = 0.2 s, ε^r = 0.06 m, ε^v = 0.1 m/s,
    /// v_max = 5 m/s, f^max = 0.25·1 N; the horizon τ = [`DEFAULT_HORIZON`] (the paper's is
    /// [`PAPER_HORIZON`]).
    fn default() -> Self {
        Self {
            tau_p: 0.15,
            tau_psi: 0.2,
            horizon: DEFAULT_HORIZON,
            epsilon_r: 0.06,
            epsilon_v: 0.1,
            v_max: 5.0,
            f_max: [0.25; 3],
            delta_w: DEFAULT_DELTA_W,
            k_pref: 0.5,
            fallback: Fallback::Continuous,
        }
    }
}

impl GuidanceParams {
    /// Checks every field. Allowed: τ_p, τ_ψ in (0, 10] s; horizon in (0, 60] s; ε^r, ε^v,
    /// f_max, delta_w ≥ 0 and finite; v_max > ε^v; k_pref > 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check_positive_at_most("tau_p", self.tau_p, 10.0)?;
        ParamError::check_positive_at_most("tau_psi", self.tau_psi, 10.0)?;
        ParamError::check_positive_at_most("horizon", self.horizon, 60.0)?;
        ParamError::check_range("epsilon_r", self.epsilon_r, 0.0, f64::INFINITY)?;
        ParamError::check_range("epsilon_v", self.epsilon_v, 0.0, f64::INFINITY)?;
        ParamError::check_positive("v_max", self.v_max)?;
        if self.v_max <= self.epsilon_v {
            return Err(ParamError::OutOfRange {
                name: "v_max".into(),
                value: self.v_max,
                allowed: format!("> epsilon_v = {}", self.epsilon_v),
            });
        }
        for (name, v) in [("f_max", &self.f_max), ("delta_w", &self.delta_w)] {
            for &x in v {
                ParamError::check_range(name, x, 0.0, f64::INFINITY)?;
            }
        }
        ParamError::check_positive("k_pref", self.k_pref)?;
        Ok(())
    }

    /// The paper's parameters: the defaults with the paper's horizon τ = [`PAPER_HORIZON`]
    /// (K = 100 grid steps of 0.05 s: the "paper size" of the benches).
    #[must_use]
    pub fn paper() -> Self {
        Self {
            horizon: PAPER_HORIZON,
            ..Self::default()
        }
    }

    /// Radius of the velocity sample ball: `v_max − ε^v` when the mode tightens, else `v_max`.
    #[must_use]
    pub fn speed_limit(&self, mode: Mode) -> f64 {
        if mode.tightens() {
            self.v_max - self.epsilon_v
        } else {
            self.v_max
        }
    }
}

/// The obstacle differentiator (56) and its convergence test (58): Table 1's n = 2,
/// Λ = (4, 3, 2) I, γ = 1.5·1, and the neighbourhood α of (58).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObstacleTracking {
    /// Gains Λ₀ … Λ_n and γ.
    pub gains: DifferentiatorGains,
    /// α of (58) [m/s, m/s², …: the sum mixes the orders' units as the paper does]. With the
    /// observations at 50 Hz held by extrapolation (see `guidance::obstacles`), the measure
    /// settles at 0.6–0.8 on the `paper-mc` obstacles once z₁ is accurate to 0.01 m/s² (the
    /// fractional powers of (56) amplify the hold's 1e-3 m/s jumps), and exceeds 2 during the
    /// first second of convergence: α = 1 separates the two.
    pub alpha: f64,
    /// Time the measure (58) must stay below α before the differentiator counts as converged
    /// \[s\] (the measure is zero at the initial condition itself, see `math::differentiator`).
    pub settle_time: f64,
}

impl Default for ObstacleTracking {
    fn default() -> Self {
        Self {
            gains: DifferentiatorGains::uniform(&[4.0, 3.0, 2.0], 1.5),
            alpha: 1.0,
            settle_time: 0.5,
        }
    }
}

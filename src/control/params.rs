//! Controller parameters (paper Table 1) with their validation, and the gains the guidance shares
//! ([`ControlGains`]).

use serde::{Deserialize, Serialize};

use crate::error::ParamError;
use crate::math::differentiator::DifferentiatorGains;

/// What the controller flies with that the guidance must assume too: the smoothness parameter h
/// (the reference filters' order, the observer's order, the K3 schedule's exponent), gravity,
/// and the gains K1, K2, K̄3 that the thrust test's tightening ΔU of (66) is built from.
///
/// One struct for both: [`ControlParams`] holds it for the controller, and the guidance
/// (`GuidanceTables::new`, `Session::new`) takes the *same* value, so a thrust test for gains
/// the controller does not use cannot be built. The names are those of the solve request's
/// `params` (SPEC §5): `h`, `gravity`, `k1`, `k2`, `k3`. Diagonal matrices are given by their
/// diagonals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlGains {
    /// Smoothness parameter h of Assumption 2 (≥ 2): order of the reference filters and the
    /// disturbance observer, exponent of the K3 schedule (43).
    pub h: usize,
    /// Gravity g [m/s²].
    pub gravity: f64,
    /// K1, switching gain of the attitude law (23) [1/s²] (margin 2K1 of (66)).
    pub k1: [f64; 3],
    /// K2, position gain of (32) [1/s²] (ΔF of (66)).
    pub k2: [f64; 3],
    /// K̄3, final velocity gain of (32)/(43) [1/s] (ΔF of (66)).
    pub k3: [f64; 3],
}

/// The names of [`ControlGains`]' fields, as the solve request's `params` spells them.
pub const GAIN_NAMES: [&str; 5] = ["h", "gravity", "k1", "k2", "k3"];

impl Default for ControlGains {
    /// Table 1 of the paper: h = 2, K1 = diag(0.5, 0.5, 0.25), K2 = 2.5 I, K̄3 = 10 I;
    /// g = 9.81 m/s².
    fn default() -> Self {
        Self {
            h: 2,
            gravity: 9.81,
            k1: [0.5, 0.5, 0.25],
            k2: [2.5; 3],
            k3: [10.0; 3],
        }
    }
}

impl ControlGains {
    /// Checks every field: h in [2, 8]; gravity and every gain finite and > 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check_range("h", self.h as f64, 2.0, 8.0)?;
        ParamError::check_positive("gravity", self.gravity)?;
        for (name, v) in [("k1", &self.k1), ("k2", &self.k2), ("k3", &self.k3)] {
            for &x in v {
                ParamError::check_positive(name, x)?;
            }
        }
        Ok(())
    }
}

/// Parameters of the hierarchical sliding-mode controller (paper §3, Table 1): the
/// [`ControlGains`] the guidance shares, and the controller's own.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlParams {
    /// h, g, K1, K2, K̄3 (shared with the guidance).
    pub gains: ControlGains,
    /// C, sliding-surface gain of (21) [1/s].
    pub c: [f64; 3],
    /// τ^max, bound of Assumption 3 on the disturbance torque [N·m], used to check (24).
    pub tau_max: [f64; 3],
    /// t_s, ramp time of the K3 schedule (43) \[s\].
    pub t_s: f64,
    /// Gains Λ₀^p … Λ_h^p and Lipschitz bound γ_p of the disturbance observer (35).
    pub observer: DifferentiatorGains,
    /// Fraction of a control step by which ω̄̇ is extrapolated to offset the zero-order hold of
    /// the torque (0 disables; 0.5 puts the held torque at the middle of the step).
    pub omega_dot_lead: f64,
}

impl Default for ControlParams {
    /// Table 1 of the paper: K1 = diag(0.5, 0.5, 0.25), C = 5 I, h = 2, K2 = 2.5 I, K̄3 = 10 I,
    /// t_s = 0.2 s, Λ^p = (4, 2, 1) I, γ_p = 1; τ^max = 0.005·1 (SPEC §4); g = 9.81 m/s².
    fn default() -> Self {
        Self {
            gains: ControlGains::default(),
            c: [5.0; 3],
            tau_max: [0.005; 3],
            t_s: 0.2,
            observer: DifferentiatorGains::uniform(&[4.0, 2.0, 1.0], 1.0),
            omega_dot_lead: 0.5,
        }
    }
}

impl ControlParams {
    /// Checks every field's range (the gain condition (24) needs the vehicle and is checked by
    /// [`super::attitude::AttitudeController::new`]).
    pub fn validate(&self) -> Result<(), ParamError> {
        self.gains.validate()?;
        for &x in &self.c {
            ParamError::check_positive("c", x)?;
        }
        for &x in &self.tau_max {
            ParamError::check_range("tau_max", x, 0.0, f64::INFINITY)?;
        }
        ParamError::check_positive("t_s", self.t_s)?;
        ParamError::check_range("omega_dot_lead", self.omega_dot_lead, 0.0, 1.0)?;
        self.observer.validate("observer")?;
        if self.observer.order() != self.gains.h {
            return Err(ParamError::invalid(
                "observer",
                format!(
                    "has order {} but h = {}: eq. (35) needs h + 1 gains",
                    self.observer.order(),
                    self.gains.h
                ),
            ));
        }
        Ok(())
    }
}

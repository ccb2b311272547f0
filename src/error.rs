//! Typed errors of the library. The binary turns them into one-line messages.

use thiserror::Error;

/// A parameter outside its allowed range, found when a model, controller or filter is built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ParamError {
    /// A number outside its range; `allowed` says which values are accepted.
    #[error("{name} = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        /// Parameter name as the user spells it (JSON field or CLI option).
        name: String,
        /// The rejected value.
        value: f64,
        /// Human-readable allowed range.
        allowed: String,
    },
    /// A list of the wrong length.
    #[error("{name} has {got} entries, expected {expected}")]
    Length {
        /// Parameter name.
        name: String,
        /// Expected length (or description).
        expected: String,
        /// Actual length.
        got: usize,
    },
    /// Any other invalid parameter, with the reason.
    #[error("{name} is invalid: {reason}")]
    Invalid {
        /// Parameter name.
        name: String,
        /// Why it was rejected.
        reason: String,
    },
}

impl ParamError {
    /// Accepts finite `value` in `[lo, hi]` (either bound may be infinite).
    pub fn check_range(name: &str, value: f64, lo: f64, hi: f64) -> Result<(), Self> {
        if value.is_finite() && value >= lo && value <= hi {
            Ok(())
        } else {
            Err(Self::OutOfRange {
                name: name.to_owned(),
                value,
                allowed: match (lo.is_finite(), hi.is_finite()) {
                    (true, true) => format!("[{lo}, {hi}]"),
                    (true, false) => format!("finite, >= {lo}"),
                    (false, true) => format!("finite, <= {hi}"),
                    (false, false) => "finite".to_owned(),
                },
            })
        }
    }

    /// Accepts finite `value` in `(0, hi]`.
    pub fn check_positive_at_most(name: &str, value: f64, hi: f64) -> Result<(), Self> {
        if value.is_finite() && value > 0.0 && value <= hi {
            Ok(())
        } else {
            Err(Self::OutOfRange {
                name: name.to_owned(),
                value,
                allowed: format!("(0, {hi}]"),
            })
        }
    }

    /// Accepts finite `value > 0`.
    pub fn check_positive(name: &str, value: f64) -> Result<(), Self> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(Self::OutOfRange {
                name: name.to_owned(),
                value,
                allowed: "finite, > 0".to_owned(),
            })
        }
    }

    /// Accepts a list of `expected` entries.
    pub fn check_len(name: &str, got: usize, expected: usize) -> Result<(), Self> {
        if got == expected {
            Ok(())
        } else {
            Err(Self::Length {
                name: name.to_owned(),
                expected: expected.to_string(),
                got,
            })
        }
    }

    /// An [`ParamError::Invalid`] error.
    pub fn invalid(name: &str, reason: impl Into<String>) -> Self {
        Self::Invalid {
            name: name.to_owned(),
            reason: reason.into(),
        }
    }
}

/// Errors of a simulation run or its outputs.
#[derive(Debug, Error)]
pub enum SimError {
    /// A parameter of the scenario, vehicle or controller is invalid.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The requested sampler backend is unavailable.
    #[error("backend: {0}")]
    Backend(String),
    /// The guidance service refused a request or could not be reached.
    #[error("guidance: {0}")]
    Guidance(String),
    /// A robust run whose tightened rotor band is empty: no target can pass the thrust test
    /// (72), so the run is refused before it flies.
    #[error("empty rotor band: {0}")]
    EmptyRotorBand(#[from] crate::guidance::thrust::EmptyRotorBand),
    /// Writing an output failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The run's MCAP recording could not be written.
    #[error("{0}")]
    Recording(String),
    /// Rendering a plot failed.
    #[error("cannot draw {path}: {reason}")]
    Plot {
        /// The file.
        path: String,
        /// The cause.
        reason: String,
    },
}

//! The one error type of the linear-systems toolkit, and the checks every
//! module starts with.

use thiserror::Error;

/// What went wrong in a linear-systems computation; the message says which
/// matrix or step and why, so that a CLI can print it as is.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LtiError {
    #[error("dimension mismatch in {context}: {detail}")]
    DimensionMismatch { context: String, detail: String },
    #[error("{what} contains a NaN or infinite entry")]
    NonFinite { what: String },
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    #[error("sample times differ: {0}")]
    SampleTimeMismatch(String),
    #[error("{what} is singular (or numerically singular): {detail}")]
    Singular { what: String, detail: String },
    #[error("Riccati equation has no stabilising solution: {0}")]
    NoStabilizingSolution(String),
    #[error(
        "Riccati solution inaccurate: relative residual {residual:.3e} exceeds {tolerance:.1e}"
    )]
    RiccatiInaccurate { residual: f64, tolerance: f64 },
    #[error("{what} is not stable: pole with real part {max_real:.6e}")]
    Unstable { what: String, max_real: f64 },
    #[error("gamma {gamma} must exceed gamma_min {gamma_min}")]
    GammaTooSmall { gamma: f64, gamma_min: f64 },
    #[error("{what} did not converge after {iterations} iterations")]
    NoConvergence { what: String, iterations: usize },
    #[error("operation not supported: {0}")]
    Unsupported(String),
}

pub type Result<T> = std::result::Result<T, LtiError>;

pub(crate) fn dim_err(context: &str, detail: impl Into<String>) -> LtiError {
    LtiError::DimensionMismatch {
        context: context.to_string(),
        detail: detail.into(),
    }
}

/// Refuses a matrix with NaN or infinite entries (user input reaches every
/// public function, and NaN would silently poison the eigenvalue loops).
pub(crate) fn check_finite(what: &str, m: &nalgebra::DMatrix<f64>) -> Result<()> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(LtiError::NonFinite {
            what: what.to_string(),
        })
    }
}

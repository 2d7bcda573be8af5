//! Linear-systems toolkit: state-space models, interconnection, frequency
//! response, Riccati and Lyapunov equations, H∞ norm, discretisation,
//! balanced truncation and loop-shaping design.
//!
//! Everything is plain `f64` linear algebra on `nalgebra` matrices; no I/O.
//! The eigenvalue work (poles, Hamiltonians, Schur vectors) runs through one
//! complex Schur decomposition in [`linalg`], written here because the
//! Riccati solver needs an *ordered* Schur form that `nalgebra` lacks.
//!
//! Feedback convention: the thesis (seed 002) closes every loop with
//! positive feedback, `u = K y`; functions say which convention they use in
//! their name ([`feedback_positive`], [`feedback_negative`]).

pub mod analysis;
pub mod discretize;
pub mod doubling;
pub mod hadamard;
pub mod hinf;
pub mod linalg;
pub mod loopshape;
pub mod lyap;
pub mod reduce;
pub mod riccati;
pub mod ss;

pub use analysis::{
    rga, rga_number, sensitivity_peaks, Iso14839Zone, SensitivityPeak, SensitivityPoint,
};
pub use discretize::{c2d_tustin, c2d_zoh};
pub use hadamard::{hadamard_loop_shaping, HadamardSettings, HadamardSynthesis};
pub use hinf::{hinf_norm, HinfNorm};
pub use loopshape::{
    central_controller, closed_loop_poles_positive, four_block_positive, lsdp_design,
    lsdp_design_from_plant, lsdp_margin, ncf_margin, ncf_riccati, shape_plant, Gamma, LeadLagHz,
    LsdpChannel, LsdpChannelSpec, LsdpDesign, LsdpSpec, NcfRiccati,
};
pub use lyap::{lyapunov, lyapunov_doubling, sylvester};
pub use reduce::{balanced_truncation, gramians, hankel_singular_values, BalancedTruncation};
pub use riccati::{care, care_general, CareSolution};
pub use ss::{
    block_diag, feedback_negative, feedback_positive, parallel, series, FreqEvaluator, StateSpace,
};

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

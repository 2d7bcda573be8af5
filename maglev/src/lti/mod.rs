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

pub mod discretize;
pub mod doubling;
pub mod error;
pub mod grid;
pub mod hadamard;
pub mod hinf;
pub mod linalg;
pub mod loopshape;
pub mod lyap;
pub mod place;
pub mod reduce;
pub mod riccati;
pub mod robustness;
pub mod sampled;
pub mod ss;

pub use discretize::{c2d_tustin, c2d_zoh};
pub use error::{LtiError, Result};
pub use grid::log_grid;
pub use hadamard::{hadamard_loop_shaping, HadamardSettings, HadamardSynthesis};
pub use hinf::{hinf_norm, HinfNorm};
pub use loopshape::{
    central_controller, closed_loop_poles_positive, four_block_positive, lsdp_design,
    lsdp_design_from_plant, lsdp_margin, ncf_margin, ncf_riccati, shape_plant, Gamma, LeadLagHz,
    LsdpChannel, LsdpChannelSpec, LsdpDesign, LsdpSpec, NcfRiccati,
};
pub use lyap::{lyapunov, lyapunov_doubling, sylvester};
pub use place::{acker, acker_observer};
pub use reduce::{balanced_truncation, gramians, hankel_singular_values, BalancedTruncation};
pub use riccati::{care, care_general, CareSolution};
pub use robustness::{
    rga, rga_number, sensitivity_peaks, Iso14839Zone, SensitivityPeak, SensitivityPoint,
};
pub use ss::{
    block_diag, feedback_negative, feedback_positive, parallel, series, FreqEvaluator, StateSpace,
};

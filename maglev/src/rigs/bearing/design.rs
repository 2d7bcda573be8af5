//! The thesis's reference controller `K_LSDP` (appendix B) for a bearing
//! rig, and the closed loops it is judged by: continuous (plant and
//! controller as designed) and sampled (the plant held by a zero-order hold
//! at the control rate, the discrete controller, and the timing of the
//! stack).
//!
//! Fixed choice: the design is always appendix B's, [`LsdpSpec::thesis`]
//! (`Cpost = 10000 I`, `c1`, `c2`, `γv = 7.0796`, `γh = 4.4222`), on the
//! rig's own 12-state model at p = 0, built from its physical values. A rig
//! file cannot change the weights or γ (it has no section for them); a
//! changed rotor gets its own `K` with the thesis's weights, or a clear
//! refusal if γ falls below that rotor's γmin.

use super::closed_loop::{DiscreteController, Timing};
use super::linear::linear_model;
use super::{rpm_to_rad_s, BearingParams, BearingRig};
use crate::lti::linalg::{self, C64};
use crate::lti::StateSpace;
use crate::lti::{c2d_tustin, lsdp_design_from_plant, LsdpDesign, LsdpSpec, LtiError};
use nalgebra::DMatrix;

/// The rig's linear model at `spin_rpm` as a continuous state-space system
/// (4 coil voltage deviations in, 4 gap deviations out).
pub fn plant(params: &BearingParams, spin_rpm: f64) -> Result<StateSpace, LtiError> {
    let m = linear_model(params, rpm_to_rad_s(spin_rpm));
    StateSpace::new(m.a, m.b, m.c, m.d)
}

/// `K_LSDP` of appendix B for this rig (see the module's fixed choice).
pub fn k_lsdp(rig: &BearingRig) -> Result<LsdpDesign, LtiError> {
    lsdp_design_from_plant(&plant(&rig.params(), 0.0)?, &LsdpSpec::thesis())
}

/// A continuous controller discretised by Tustin (no pre-warping) at `ts`,
/// as the checked 4×4 controller the runner takes. Tustin, not ZOH: a
/// ZOH-discretised `K_LSDP` does not stabilise the sampled bearing (its
/// poles reach 8300 rad/s, ωT ≈ 1.7 at 5 kHz; `maglev/tests/loopshape.rs`).
pub fn tustin(controller: &StateSpace, ts: f64) -> Result<DiscreteController, LtiError> {
    let (a, b, c, d) = c2d_tustin(controller, ts, None)?.into_parts();
    DiscreteController::new(a, b, c, d).map_err(|e| LtiError::InvalidParameter(e.to_string()))
}

/// Eigenvalues of a sampled closed loop and the one nearest instability.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledLoop {
    pub spin_rpm: f64,
    pub sample_time_s: f64,
    pub timing: Timing,
    pub eigenvalues: Vec<C64>,
    /// The eigenvalue of largest modulus.
    pub worst: C64,
}

impl SampledLoop {
    pub fn spectral_radius(&self) -> f64 {
        self.worst.norm()
    }

    pub fn is_stable(&self) -> bool {
        self.spectral_radius() < 1.0
    }

    /// Eigenvalues outside the unit circle (or on it).
    pub fn unstable_count(&self) -> usize {
        self.eigenvalues.iter().filter(|z| z.norm() >= 1.0).count()
    }

    /// `ln(z) / T` of the worst eigenvalue: its continuous-time equivalent, rad/s.
    pub fn worst_as_continuous(&self) -> C64 {
        self.worst.ln() / self.sample_time_s
    }
}

/// The closed loop of the bearing at `spin_rpm`, sampled with a zero-order
/// hold at `ts`, with the discrete controller `k` (positive feedback
/// `u = K y`) and the given timing. States: plant (12), controller (n), and
/// for [`Timing::OneStepDelay`] the 4 voltages waiting for the next period.
pub fn sampled_closed_loop_matrix(
    params: &BearingParams,
    spin_rpm: f64,
    k: &DiscreteController,
    ts: f64,
    timing: Timing,
) -> Result<DMatrix<f64>, LtiError> {
    crate::lti::sampled::sampled_loop_matrix(
        &plant(params, spin_rpm)?,
        (&k.ac, &k.bc, &k.cc, &k.dc),
        ts,
        timing,
    )
}

/// Eigenvalues of [`sampled_closed_loop_matrix`].
pub fn sampled_closed_loop(
    params: &BearingParams,
    spin_rpm: f64,
    k: &DiscreteController,
    ts: f64,
    timing: Timing,
) -> Result<SampledLoop, LtiError> {
    let a = sampled_closed_loop_matrix(params, spin_rpm, k, ts, timing)?;
    let eigenvalues = linalg::eigenvalues(&a)?;
    let worst = eigenvalues
        .iter()
        .copied()
        .max_by(|x, y| x.norm().total_cmp(&y.norm()))
        .unwrap_or(C64::new(0.0, 0.0));
    Ok(SampledLoop {
        spin_rpm,
        sample_time_s: ts,
        timing,
        eigenvalues,
        worst,
    })
}

/// The spins, rpm, a rig runs at: its constant spin, or every point of its
/// profile (the loop is judged frozen at each).
pub fn rig_spins_rpm(rig: &BearingRig) -> Vec<f64> {
    match (&rig.spin.rpm, &rig.spin.profile) {
        (Some(rpm), _) => vec![*rpm],
        (None, Some(profile)) => {
            let mut v: Vec<f64> = profile.iter().map(|p| p[1]).collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            v
        }
        (None, None) => vec![0.0],
    }
}

/// How a timing is named in messages and files.
pub fn timing_name(t: Timing) -> &'static str {
    t.name()
}

//! The bearing's Hadamard-weighted design (thesis §4.1–4.2): the weight
//! (4.8–4.9), the plant and compensators the generic synthesis
//! [`hadamard_loop_shaping`] runs on, and the linear response to a step
//! force at one bearing end by which the designs are compared.

use std::ops::Deref;
use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use super::linear::linear_model;
use super::{rpm_to_rad_s, BearingParams, BearingRig};
use crate::lti::hadamard::{
    disturbance_loop_positive, hadamard_loop_shaping, step_response_zoh, HadamardSettings,
    HadamardSynthesis, DEFAULT_GAMMA_FACTOR,
};
use crate::lti::{block_diag, LsdpSpec, LtiError, Result, StateSpace};

/// (4.8–4.9): ones on the 8×8 closed-loop map of the bearing, plus `α` on
/// the vertical↔horizontal cross terms (axes {0, 1} vs {2, 3}) of the
/// `d2 → y1` block (rows 4–7, columns 4–7).
pub fn bearing_hadamard_weight(alpha: f64) -> Result<DMatrix<f64>> {
    if !(alpha.is_finite() && alpha >= 0.0) {
        return Err(LtiError::InvalidParameter(format!(
            "Hadamard weight alpha must be finite and non-negative, got {alpha}"
        )));
    }
    let mut w = DMatrix::from_element(8, 8, 1.0);
    for i in 0..4 {
        for j in 0..4 {
            if (i < 2) != (j < 2) {
                w[(4 + i, 4 + j)] += alpha;
            }
        }
    }
    Ok(w)
}

/// Settings of a design; [`HadamardOptions::thesis`] gives the defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct HadamardOptions {
    pub alpha: f64,
    /// States kept in `K_h` by balanced truncation (thesis: 24).
    pub reduced_order: usize,
    /// Design spin, rpm (thesis: 10000).
    pub spin_rpm: f64,
    /// `γ = gamma_factor · γopt` (> 1: at `γopt` itself the central
    /// controller degenerates).
    pub gamma_factor: f64,
    /// Relative tolerance of the γ-iteration (width of the final bracket).
    pub gamma_rtol: f64,
    /// First `γ` of the iteration (doubled until feasible). The secant model
    /// is linear only near the optimum: from 100 the first extrapolation at
    /// α = 100 overshoots to γ = 4.2 and costs 5 more Riccati equations;
    /// from 25 (≈ 2.2 γopt for α = 0…100) α = 0 needs 5, α = 100 10.
    pub gamma_start: f64,
    /// Hankel singular values of `q` below this times σ₁ are dropped to get
    /// the numerically minimal `q_m` (see [`crate::lti::hadamard`]).
    pub q_hsv_tolerance: f64,
    /// Compute the regularity checks A.1–A.7 (about a second).
    pub regularity: bool,
}

impl HadamardOptions {
    pub fn thesis(alpha: f64, reduced_order: usize) -> Self {
        HadamardOptions {
            alpha,
            reduced_order,
            spin_rpm: 10000.0,
            gamma_factor: DEFAULT_GAMMA_FACTOR,
            gamma_rtol: 1e-3,
            gamma_start: 25.0,
            q_hsv_tolerance: 1e-8,
            regularity: true,
        }
    }

    /// What the synthesis itself takes of these options.
    pub fn settings(&self) -> HadamardSettings {
        HadamardSettings {
            reduced_order: self.reduced_order,
            gamma_factor: self.gamma_factor,
            gamma_rtol: self.gamma_rtol,
            gamma_start: self.gamma_start,
            q_hsv_tolerance: self.q_hsv_tolerance,
            regularity: self.regularity,
        }
    }
}

/// One Hadamard-weighted loop-shaping design of the bearing: the weight's
/// `α` and the synthesis, whose fields (`gamma_opt`, `controller`, …) read
/// through the design itself.
#[derive(Debug, Clone)]
pub struct HadamardDesign {
    pub alpha: f64,
    pub synthesis: HadamardSynthesis,
}

impl Deref for HadamardDesign {
    type Target = HadamardSynthesis;

    fn deref(&self) -> &HadamardSynthesis {
        &self.synthesis
    }
}

/// The thesis's design (α, 24-state `K_h` for order 24) with the default
/// options: see [`hadamard_design_with`].
pub fn hadamard_design(alpha: f64, order: usize) -> Result<HadamardDesign> {
    hadamard_design_with(&HadamardOptions::thesis(alpha, order))
}

/// [`hadamard_design_on`] the built-in bearing.
pub fn hadamard_design_with(opts: &HadamardOptions) -> Result<HadamardDesign> {
    let rig = BearingRig::built_in()
        .map_err(|e| LtiError::InvalidParameter(format!("built-in bearing rig: {e}")))?;
    hadamard_design_on(&rig.params(), opts)
}

/// Hadamard-weighted H∞-Frobenius loop shaping of the bearing with
/// `params` at `opts.spin_rpm`: the plant at that spin, the thesis's
/// compensators (`Cpre = diag(c1, c1, c2, c2)`, `Cpost` the vertical
/// channel's gain on all four axes) and the weight (4.8–4.9), given to
/// [`hadamard_loop_shaping`].
pub fn hadamard_design_on(
    params: &BearingParams,
    opts: &HadamardOptions,
) -> Result<HadamardDesign> {
    let t0 = Instant::now();
    let settings = opts.settings();
    settings.validate()?;
    if !opts.spin_rpm.is_finite() {
        return Err(LtiError::InvalidParameter("spin must be finite".into()));
    }
    let w = bearing_hadamard_weight(opts.alpha)?;
    let lm = linear_model(params, rpm_to_rad_s(opts.spin_rpm));
    let plant = StateSpace::new(lm.a, lm.b, lm.c, lm.d)?;
    let spec = LsdpSpec::thesis();
    let cv = spec.vertical.cpre.to_state_space()?;
    let ch = spec.horizontal.cpre.to_state_space()?;
    let cpre = block_diag(&[&cv, &cv, &ch, &ch])?;
    let cpost = StateSpace::scalar_gain(spec.vertical.cpost_gain, 4)?;
    let setup = t0.elapsed().as_secs_f64();
    let mut synthesis = hadamard_loop_shaping(&plant, &cpre, &cpost, &w, &settings)?;
    // The timings cover the bearing's setup too.
    synthesis.timings.setup += setup;
    synthesis.timings.total += setup;
    Ok(HadamardDesign {
        alpha: opts.alpha,
        synthesis,
    })
}

/// Peaks of the linear response to a step force at one bearing end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbancePeaks {
    pub spin_rpm: f64,
    /// `max_t max(|g_l1|, |g_r1|)`, m.
    pub vertical_peak: f64,
    /// `max_t max(|g_l3|, |g_r3|)`, m.
    pub horizontal_peak: f64,
}

/// The linear response to a step force at one bearing end: the four gap
/// deviations every [`DISTURBANCE_STEP_S`] for [`DISTURBANCE_DURATION_S`].
#[derive(Debug, Clone, PartialEq)]
pub struct DisturbanceResponse {
    pub spin_rpm: f64,
    pub step_s: f64,
    /// `g_l1, g_r1, g_l3, g_r3` (m) at `t = (k + 1) · step_s`.
    pub gaps_m: Vec<[f64; 4]>,
}

impl DisturbanceResponse {
    pub fn peaks(&self) -> DisturbancePeaks {
        let (mut pv, mut ph) = (0.0f64, 0.0f64);
        for g in &self.gaps_m {
            pv = pv.max(g[0].abs()).max(g[1].abs());
            ph = ph.max(g[2].abs()).max(g[3].abs());
        }
        DisturbancePeaks {
            spin_rpm: self.spin_rpm,
            vertical_peak: pv,
            horizontal_peak: ph,
        }
    }

    pub fn t_s(&self) -> Vec<f64> {
        (1..=self.gaps_m.len())
            .map(|k| k as f64 * self.step_s)
            .collect()
    }
}

/// Duration and step of the disturbance simulation, s.
pub const DISTURBANCE_DURATION_S: f64 = 0.5;
pub const DISTURBANCE_STEP_S: f64 = 5e-5;

/// Peaks of [`disturbance_response`].
pub fn disturbance_peaks(
    params: &BearingParams,
    spin_rpm: f64,
    controller: &StateSpace,
    force_n: f64,
) -> Result<DisturbancePeaks> {
    Ok(disturbance_response(params, spin_rpm, controller, force_n)?.peaks())
}

/// Linear closed loop of the 12-state bearing at `spin_rpm` with `u = K y`,
/// a `force_n` N downward step at the left end at t = 0 (column 0 of
/// `b_force`), exact ZOH stepping for `DISTURBANCE_DURATION_S`.
pub fn disturbance_response(
    params: &BearingParams,
    spin_rpm: f64,
    controller: &StateSpace,
    force_n: f64,
) -> Result<DisturbanceResponse> {
    if !(spin_rpm.is_finite() && force_n.is_finite()) {
        return Err(LtiError::InvalidParameter(
            "spin and force must be finite".into(),
        ));
    }
    let lm = linear_model(params, rpm_to_rad_s(spin_rpm));
    if controller.ninputs() != lm.c.nrows() || controller.noutputs() != lm.b.ncols() {
        return Err(LtiError::DimensionMismatch {
            context: "disturbance simulation".into(),
            detail: format!(
                "controller is {}x{}, the bearing needs 4x4",
                controller.noutputs(),
                controller.ninputs()
            ),
        });
    }
    let b_w = lm.b_force.columns(0, 1) * force_n;
    let plant = StateSpace::new(lm.a, lm.b, lm.c, lm.d)?;
    let cl = disturbance_loop_positive(&plant, controller, &b_w)?;
    if !cl.is_stable()? {
        return Err(LtiError::Unstable {
            what: format!("bearing closed loop at {spin_rpm} rpm"),
            max_real: cl.stability_abscissa()?,
        });
    }
    let steps = (DISTURBANCE_DURATION_S / DISTURBANCE_STEP_S).round() as usize;
    let ys = step_response_zoh(
        &cl,
        &DVector::from_element(1, 1.0),
        DISTURBANCE_STEP_S,
        steps,
    )?;
    let gaps_m = ys.iter().map(|y| [y[0], y[1], y[2], y[3]]).collect();
    Ok(DisturbanceResponse {
        spin_rpm,
        step_s: DISTURBANCE_STEP_S,
        gaps_m,
    })
}

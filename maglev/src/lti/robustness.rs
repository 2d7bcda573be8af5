//! Interaction and robustness measures: the relative gain array and the RGA
//! number (thesis eq. 2.2–2.3), and per-axis sensitivity peaks with their
//! ISO 14839-3 zone.

use nalgebra::DMatrix;

use super::error::{dim_err, LtiError, Result};
use super::hinf::hinf_norm;
use super::linalg::{self, C64};
use super::ss::{feedback_positive, series, StateSpace};

/// `Λ(G) = G ∘ (G⁻¹)ᵀ` (eq. 2.2) of a square complex matrix.
pub fn rga(g: &DMatrix<C64>) -> Result<DMatrix<C64>> {
    let n = g.nrows();
    if g.ncols() != n {
        return Err(dim_err(
            "RGA",
            format!("matrix is {}x{}, must be square", g.nrows(), g.ncols()),
        ));
    }
    if g.iter().any(|z| !z.re.is_finite() || !z.im.is_finite()) {
        return Err(LtiError::NonFinite {
            what: "matrix given to the RGA".into(),
        });
    }
    let inv = linalg::solve_c(g, &DMatrix::identity(n, n), "matrix given to the RGA")?;
    Ok(g.component_mul(&inv.transpose()))
}

/// `Σ_ij |Λ(G) − I|_ij` (eq. 2.3): 0 for a decoupled system.
pub fn rga_number(g: &DMatrix<C64>) -> Result<f64> {
    let l = rga(g)?;
    let n = l.nrows();
    let mut r = 0.0;
    for i in 0..n {
        for j in 0..n {
            let e = if i == j {
                l[(i, j)] - C64::new(1.0, 0.0)
            } else {
                l[(i, j)]
            };
            r += e.norm();
        }
    }
    Ok(r)
}

/// Evaluation zones of ISO 14839-3 for the peak of a sensitivity function,
/// with the limits used by the ROSS rotordynamics library: A below 3.0
/// (9.5 dB), B up to 4.0 (12 dB), C above. The thesis (seed 002) does not
/// mention the standard, and the often quoted C/D limit of 5.0 (14 dB)
/// could not be confirmed, so no zone D is reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Iso14839Zone {
    A,
    B,
    C,
}

impl Iso14839Zone {
    /// Zone of a peak given as a ratio (not dB).
    pub fn of_peak(peak: f64) -> Self {
        if peak < 3.0 {
            Iso14839Zone::A
        } else if peak <= 4.0 {
            Iso14839Zone::B
        } else {
            Iso14839Zone::C
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Iso14839Zone::A => "A",
            Iso14839Zone::B => "B",
            Iso14839Zone::C => "C",
        }
    }
}

/// Where the loop is broken for the sensitivity function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensitivityPoint {
    /// `S = (I − P K)⁻¹`: a test signal added to sensor signal `i`, read
    /// after the summing point, all other loops closed (ISO 14839-3's
    /// measurement, one axis at a time).
    Output,
    /// `S_i = (I − K P)⁻¹`: the same at the actuator (controller output).
    Input,
}

/// Peak of one diagonal sensitivity element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensitivityPeak {
    pub axis: usize,
    /// `max_ω |S_ii(jω)|` (exact, by the H∞ norm of the SISO element).
    pub peak: f64,
    pub peak_db: f64,
    /// Frequency of the peak, Hz.
    pub frequency_hz: f64,
    pub zone: Iso14839Zone,
}

/// Per-axis sensitivity peaks of the loop `u = K y` (positive feedback, as
/// in the thesis). The peak per axis is `max_ω |S_ii|`, the diagonal element
/// with all loops closed, which is what ISO 14839-3 measures by injecting a
/// signal into one axis at a time. Errors if the closed loop is unstable
/// (then the peak is unbounded).
pub fn sensitivity_peaks(
    plant: &StateSpace,
    controller: &StateSpace,
    at: SensitivityPoint,
) -> Result<Vec<SensitivityPeak>> {
    let loop_tf = match at {
        SensitivityPoint::Output => series(controller, plant)?,
        SensitivityPoint::Input => series(plant, controller)?,
    };
    let n = loop_tf.noutputs();
    if loop_tf.ninputs() != n {
        return Err(dim_err(
            "sensitivity",
            "plant and controller do not form a square loop",
        ));
    }
    let eye = StateSpace::scalar_gain(1.0, n)?.with_ts(plant.sample_time());
    let s = feedback_positive(&eye, &loop_tf)?;
    if !s.is_stable()? {
        return Err(LtiError::Unstable {
            what: "closed loop (sensitivity peaks need a stable loop)".into(),
            max_real: s.stability_abscissa()?,
        });
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let sii = s.select(&[i], &[i])?;
        let h = hinf_norm(&sii)?;
        out.push(SensitivityPeak {
            axis: i,
            peak: h.norm,
            peak_db: 20.0 * h.norm.log10(),
            frequency_hz: h.peak_frequency / (2.0 * std::f64::consts::PI),
            zone: Iso14839Zone::of_peak(h.norm),
        });
    }
    Ok(out)
}

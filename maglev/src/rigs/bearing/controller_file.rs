//! The bearing's controller files: what `supervisor design --rig bearing
//! --out FILE` writes, in the format every rig reads
//! ([`crate::rigs::controller_file`]).
//!
//! A design's file holds the continuous controller (as designed), its
//! Tustin transform at the rig's control rate (what runs, checked against
//! the continuous part), the bearing's four gap deviations in and four
//! voltage deviations out (positive feedback `u = K y`, around the centred
//! rotor), and the design's numbers (γ, margin, spin) in
//! `[provenance.design]`. A bearing file is checked like any other, with
//! the rig's linearised plant at each of its spins (the interface's
//! `also_checked_at`).

use super::closed_loop::DiscreteController;
use super::hadamard::HadamardDesign;
use super::BearingRig;
use crate::lti::{LsdpDesign, LtiError, StateSpace};
use crate::rigs::controller_file::{
    self as generic, Body, CheckedLinear, ControllerFile, FileError, Linear, Provenance, RigFile,
    RigRef, Signals,
};
use crate::rigs::interface::RigInterface;
use crate::rigs::RigKind;
use std::collections::BTreeMap;

/// The `format` of the files this rig read before it read the common one.
pub const FORMER_FORMAT: &str = "maglev-bearing-controller";

/// The comment a bearing design's file opens with.
pub const HEADER: &str =
    "A bearing controller (rig 3) for maglev, as `supervisor design --rig bearing --out FILE`\n\
    writes it: run it with `supervisor run --rig bearing --controller FILE`.\n\
    Positive feedback u = K y: in, the 4 gap deviations (m; positive: the gap of the axis's\n\
    primary magnet, l1/r1 above, l3/r3 on the +Y side, has opened); out, the 4 coil voltage\n\
    deviations (V; added to the primary coil's steady voltage, taken from the opposite coil's).\n\
    [continuous] is the design; [discrete], its Tustin transform at the control rate, runs.";

/// The file of a loop-shaping design on `rig`, discretised by Tustin at
/// the rig's control rate; `margin` is `(spin rpm, B.9 margin)` if
/// evaluated.
pub fn lsdp_file(
    design: &LsdpDesign,
    rig: &BearingRig,
    margin: Option<(f64, f64)>,
) -> Result<ControllerFile, LtiError> {
    let mut numbers = BTreeMap::from([
        ("design_spin_rpm".to_string(), 0.0),
        ("gamma_vertical".to_string(), design.gamma_v),
        ("gamma_horizontal".to_string(), design.gamma_h),
        ("gamma_min_vertical".to_string(), design.gamma_min_v),
        ("gamma_min_horizontal".to_string(), design.gamma_min_h),
        ("eps_max_vertical".to_string(), design.eps_max_v),
        ("eps_max_horizontal".to_string(), design.eps_max_h),
    ]);
    if let Some((spin, m)) = margin {
        numbers.insert("margin".to_string(), m);
        numbers.insert("margin_spin_rpm".to_string(), spin);
    }
    tustin_file(
        &design.controller,
        "McFarlane-Glover H-infinity loop shaping (LSDP), thesis appendix B: K = Cpre Kinf \
         Cpost, vertical and horizontal designed apart at p = 0, joined block-diagonally"
            .to_string(),
        numbers,
        rig,
    )
}

/// The file of a Hadamard-weighted design (its reduced controller
/// `K_r = Cpre K_h,r Cpost`), discretised like [`lsdp_file`]; the margin
/// recorded is (2.28) of the reduced `K_h` at the design spin.
pub fn hadamard_file(
    design: &HadamardDesign,
    design_spin_rpm: f64,
    rig: &BearingRig,
) -> Result<ControllerFile, LtiError> {
    let numbers = BTreeMap::from([
        ("design_spin_rpm".to_string(), design_spin_rpm),
        ("alpha".to_string(), design.alpha),
        ("gamma_opt".to_string(), design.gamma_opt),
        ("gamma".to_string(), design.gamma),
        ("reduced_order".to_string(), design.reduced_order as f64),
        ("margin".to_string(), design.margin_reduced),
        ("margin_spin_rpm".to_string(), design_spin_rpm),
    ]);
    tustin_file(
        &design.controller,
        format!(
            "Hadamard-weighted H-infinity-Frobenius loop shaping, thesis sections 2.3, 4.1-4.2: \
             K = Cpre K_h,r Cpost, K_h balanced-truncated to {} states, alpha = {}",
            design.reduced_order, design.alpha
        ),
        numbers,
        rig,
    )
}

/// `controller` (gaps in, voltages out, in the interface's order) with
/// its Tustin transform at `rig`'s control period.
fn tustin_file(
    controller: &StateSpace,
    method: String,
    design: BTreeMap<String, f64>,
    rig: &BearingRig,
) -> Result<ControllerFile, LtiError> {
    let discrete = crate::lti::c2d_tustin(controller, rig.control_period_s(), None)?;
    let iface = rig.controller_interface();
    let names = |s: &[crate::rigs::interface::Signal]| -> (Vec<String>, Vec<String>, Vec<f64>) {
        (
            s.iter().map(|x| x.name.to_string()).collect(),
            s.iter().map(|x| x.unit.to_string()).collect(),
            s.iter().map(|x| x.operating).collect(),
        )
    };
    let (inputs, input_units, input_operating) = names(&iface.measurements);
    let (outputs, output_units, output_operating) = names(&iface.commands);
    Ok(ControllerFile {
        rig: RigRef {
            kind: RigKind::Bearing.as_str().to_string(),
            name: Some(rig.rig.name.clone()),
            control_rate_hz: rig.simulation.control_rate_hz,
        },
        provenance: Provenance {
            method: Some(method),
            created_by: Some(generic::created_by()),
            design,
        },
        body: Body::Linear(Box::new(Linear {
            signals: Signals {
                inputs,
                input_units,
                input_operating,
                outputs,
                output_units,
                output_operating,
            },
            continuous: Some((controller.clone(), "tustin".to_string())),
            discrete: Some((discrete, "tustin".to_string())),
        })),
    })
}

/// Checks a controller file's text (named `origin` in messages) against
/// `rig`, as `--controller` does: a linear controller of the common
/// format, its loop stable at each of the rig's spins.
pub fn check(text: &str, origin: &str, rig: &BearingRig) -> Result<CheckedLinear, FileError> {
    let iface = rig.controller_interface();
    match generic::from_text(text, origin, &iface)? {
        RigFile::Linear(k) => Ok(*k),
        RigFile::Law(_) => Err(generic::not_for_rig(
            origin,
            &iface,
            "a linear controller (it has no law of its own)",
        )),
        RigFile::Other(text) => Err(not_a_controller_file(origin, &text, &iface)),
    }
}

/// Reads and checks the controller file at `path` against `rig`.
pub fn load_for_rig(path: &str, rig: &BearingRig) -> Result<CheckedLinear, FileError> {
    check(&generic::read_text(path)?, path, rig)
}

/// The refusal of a file that is not of the common format, naming the
/// bearing's former one where it is that.
fn not_a_controller_file(
    origin: &str,
    text: &str,
    iface: &crate::rigs::interface::ControllerInterface,
) -> FileError {
    if generic::declared_format(text).as_deref() == Some(FORMER_FORMAT) {
        return FileError::Invalid {
            origin: origin.to_string(),
            field: "format".to_string(),
            value: format!("{FORMER_FORMAT:?}"),
            why: format!(
                "is the bearing's own format, which this version does not read: every rig reads \
                 format = {:?}; write the file again with `supervisor design --rig bearing --out \
                 FILE` (docs/controllers.md)",
                generic::FORMAT
            ),
        };
    }
    generic::not_for_rig(origin, iface, "a linear controller file")
}

/// What a design's file runs (written by [`lsdp_file`] or
/// [`hadamard_file`], so in the interface's order), as the bearing's
/// closed-loop tools step it; `None` for a file without a discrete part.
pub fn discrete_part(file: &ControllerFile) -> Option<DiscreteController> {
    let Body::Linear(lin) = &file.body else {
        return None;
    };
    let (a, b, c, d) = lin.discrete.as_ref()?.0.clone().into_parts();
    DiscreteController::new(a, b, c, d).ok()
}

/// The checked controller as the bearing's closed-loop tools step it:
/// the four gaps in, the four voltages out, in the interface's order.
pub fn discrete_controller(k: &CheckedLinear) -> Result<DiscreteController, FileError> {
    let (a, b, c, d) = k.feedback(4);
    DiscreteController::new(a, b, c, d).map_err(|e| FileError::Check {
        origin: k.origin.clone(),
        message: e.to_string(),
    })
}

//! Checks of a rig's derived design figures, for every kind: a rig file
//! whose values are each acceptable can still describe a design that is
//! not (an equilibrium its amplifier cannot produce, a gain that
//! overflows to infinity or NaN). Such a rig is refused when it is
//! loaded, so that no command runs, tunes, sweeps or designs it.

use crate::rig::RigError;
use crate::spec::show;

/// One number of a rig's design, named for messages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figure {
    /// What it is, e.g. `"K (the position gain, V/m)"`.
    pub name: &'static str,
    pub value: f64,
}

/// Refuses the first of `figures` that is not finite, naming it.
pub fn check_finite(origin: &str, figures: &[Figure]) -> Result<(), RigError> {
    match figures.iter().find(|f| !f.value.is_finite()) {
        Some(f) => Err(RigError::Invalid {
            origin: origin.to_string(),
            field: f.name,
            value: show(f.value),
            why: "is not finite: the rig's values are beyond what its design can be computed for"
                .to_string(),
        }),
        None => Ok(()),
    }
}

/// A limit of what the amplifier can produce, and how a message names it
/// (the rig-file field it is, or what it is made of).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limit {
    pub field: &'static str,
    pub value: f64,
}

/// Refuses an equilibrium `figure` the amplifier cannot produce: it must
/// lie within `lo ..= hi`, in `unit`; `consequence` says what happens to
/// the rig if it does not.
pub fn check_reachable(
    origin: &str,
    figure: Figure,
    unit: &str,
    lo: Limit,
    hi: Limit,
    consequence: &str,
) -> Result<(), RigError> {
    let refuse = |why: String| RigError::Invalid {
        origin: origin.to_string(),
        field: figure.name,
        value: format!("{} {unit}", show(figure.value)),
        why,
    };
    let v = figure.value;
    if v.is_nan() {
        return Err(refuse(
            "is not a number: the rig's values are beyond what its design can be computed for"
                .to_string(),
        ));
    }
    let (limit, side) = if v < lo.value {
        (lo, "below")
    } else if v > hi.value {
        (hi, "beyond")
    } else {
        return Ok(());
    };
    Err(refuse(format!(
        "is {side} {} = {} {unit}: the amplifier cannot produce it, {consequence}",
        limit.field,
        show(limit.value)
    )))
}

//! The controller as `control-proc` runs it: a law on every n-th
//! measurement (the state feedback of eq. 10, or a linear controller from
//! a controller file), holding its output in between, and asking for the
//! amplifier's safe state when its input goes stale.

use super::model::{Design, StateFeedback};
use super::SuspensionRig;
use crate::rigs::controller_file::{self, ControllerFile, FileError, LinearLaw, RigFile};
use crate::rigs::interface::RigInterface;
use nalgebra::DMatrix;
use serde::Deserialize;

/// `[law] name` of the state feedback of eq. (10) in a controller file.
pub const STATE_FEEDBACK: &str = "state-feedback";

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    pub voltage: f64,
    /// The controller asks for the safe state.
    pub safe: bool,
    /// Whether this measurement ran the control law (else the output is held).
    pub computed: bool,
}

/// What the controller runs.
#[derive(Debug, Clone)]
pub enum Law {
    /// Eq. (10) with gains from the design or a controller file.
    StateFeedback(StateFeedback),
    /// A linear controller from a controller file.
    Linear(Box<LinearLaw>),
}

#[derive(Debug, Clone)]
pub struct SuspensionController {
    pub law: Law,
    every: u64,
    held: f64,
}

/// A controller file's `[law]` for eq. (10): the gains, SI.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateFeedbackLaw {
    /// V/m, V s/m, V/A.
    k: f64,
    kv: f64,
    ki: f64,
}

impl SuspensionController {
    /// The design of Table 2 from the rig file.
    pub fn from_rig(rig: &SuspensionRig) -> SuspensionController {
        Self::with_law(
            rig,
            Law::StateFeedback(StateFeedback::from_design(&Design::from_rig(rig))),
        )
    }

    pub fn with_law(rig: &SuspensionRig, law: Law) -> SuspensionController {
        SuspensionController {
            law,
            every: rig.ticks_per_control_step(),
            held: 0.0,
        }
    }

    /// The law of a controller file (a path), checked against `rig`: a
    /// linear controller, or eq. (10) with the file's gains, whose closed
    /// loop with the linearised plant must be stable as well.
    pub fn from_file(rig: &SuspensionRig, path: &str) -> Result<SuspensionController, FileError> {
        let iface = rig.controller_interface();
        let law = match controller_file::load_for(path, &iface)? {
            RigFile::Linear(checked) => Law::Linear(Box::new(LinearLaw::new(&checked))),
            RigFile::Law(file) => Law::StateFeedback(state_feedback_of(&file, path, rig, &iface)?),
            RigFile::Other(_) => {
                return Err(controller_file::not_for_rig(
                    path,
                    &iface,
                    "a controller file (a linear controller, or its state feedback's gains)",
                ))
            }
        };
        Ok(Self::with_law(rig, law))
    }

    /// Answers measurement `tick` (gap, velocity, current) for reference `xr`.
    pub fn on_measurement(
        &mut self,
        tick: u64,
        gap: f64,
        velocity: f64,
        current: f64,
        xr: f64,
    ) -> ControlOutput {
        let inputs_ok =
            gap.is_finite() && velocity.is_finite() && current.is_finite() && xr.is_finite();
        let safe = ControlOutput {
            voltage: 0.0,
            safe: true,
            computed: false,
        };
        if !inputs_ok {
            return safe;
        }
        let computed = tick.is_multiple_of(self.every);
        if computed {
            self.held = match &mut self.law {
                Law::StateFeedback(law) => law.voltage(gap, velocity, current, xr),
                Law::Linear(law) => match law.step(&[gap, velocity, current], xr) {
                    Some(u) => u[0],
                    None => return safe,
                },
            };
        }
        ControlOutput {
            voltage: self.held,
            safe: false,
            computed,
        }
    }
}

/// Eq. (10) with a file's gains, the operating point from the rig's
/// design; refused when its loop with the linearised plant is unstable.
fn state_feedback_of(
    file: &ControllerFile,
    origin: &str,
    rig: &SuspensionRig,
    iface: &crate::rigs::interface::ControllerInterface,
) -> Result<StateFeedback, FileError> {
    let gains: StateFeedbackLaw = controller_file::law_params(file, origin, iface, STATE_FEEDBACK)?;
    for (field, v) in [
        ("law.k", gains.k),
        ("law.kv", gains.kv),
        ("law.ki", gains.ki),
    ] {
        if !v.is_finite() {
            return Err(FileError::Invalid {
                origin: origin.to_string(),
                field: field.to_string(),
                value: v.to_string(),
                why: "is not a finite number".to_string(),
            });
        }
    }
    let law = StateFeedback {
        k: gains.k,
        kv: gains.kv,
        ki: gains.ki,
        ..StateFeedback::from_design(&Design::from_rig(rig))
    };
    // In deviations, e - E0 = K (x - X0) + Kv v - Ki (i - I0) + ... (xr - X0):
    // the loop is closed by [K, Kv, -Ki].
    let d = DMatrix::from_row_slice(1, 3, &[law.k, law.kv, -law.ki]);
    controller_file::check_static(origin, iface, &d)?;
    Ok(law)
}

/// The design's state feedback as a controller file: what `supervisor
/// design --rig suspension --out FILE` writes, and runs as the built-in
/// controller does.
pub fn state_feedback_file(rig: &SuspensionRig) -> ControllerFile {
    let law = StateFeedback::from_design(&Design::from_rig(rig));
    let mut table = toml::Table::new();
    table.insert("name".into(), toml::Value::String(STATE_FEEDBACK.into()));
    table.insert("k".into(), toml::Value::Float(law.k));
    table.insert("kv".into(), toml::Value::Float(law.kv));
    table.insert("ki".into(), toml::Value::Float(law.ki));
    ControllerFile {
        rig: controller_file::RigRef {
            kind: crate::rig::RigKind::Suspension.as_str().to_string(),
            name: Some(rig.rig.name.clone()),
            control_rate_hz: rig.controller.rate_hz,
        },
        provenance: controller_file::Provenance {
            method: Some(
                "state feedback of eq. (10), gains of Table 2 (Table 1, eq. 18, eq. 11') for \
                 this rig file: e = K (x - xr) + Kv v + Ki (I0 xr / X0 - i) + E0 xr / X0"
                    .to_string(),
            ),
            created_by: Some(controller_file::created_by()),
            design: Default::default(),
        },
        body: controller_file::Body::Law {
            name: STATE_FEEDBACK.to_string(),
            table,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_every_nth_measurement_and_refuses_nan() {
        let mut rig = SuspensionRig::load("suspension").unwrap();
        rig.controller.rate_hz = 1000.0;
        let mut c = SuspensionController::from_rig(&rig);
        let a = c.on_measurement(0, 0.006, 0.0, 0.7, 0.006);
        assert!(a.computed);
        let b = c.on_measurement(1, 0.007, 0.0, 0.7, 0.006);
        assert!(!b.computed);
        assert_eq!(a.voltage, b.voltage);
        let d = c.on_measurement(5, 0.007, 0.0, 0.7, 0.006);
        assert!(d.computed && d.voltage > a.voltage);
        assert!(c.on_measurement(6, f64::NAN, 0.0, 0.7, 0.006).safe);
    }

    #[test]
    fn at_the_design_point_it_commands_r_i0() {
        let rig = SuspensionRig::load("suspension").unwrap();
        let mut c = SuspensionController::from_rig(&rig);
        let d = Design::from_rig(&rig);
        let out = c.on_measurement(0, 0.006, 0.0, d.base.i0, 0.006);
        assert!((out.voltage - d.base.e0).abs() < 1e-9);
    }
}

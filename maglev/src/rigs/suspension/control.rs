//! The controller as `control-proc` runs it: the state feedback of eq. (10)
//! on every n-th measurement, holding its output in between, and asking
//! for the amplifier's safe state when its input goes stale.

use super::model::{Design, StateFeedback};
use super::SuspensionRig;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    pub voltage: f64,
    /// The controller asks for the safe state.
    pub safe: bool,
    /// Whether this measurement ran the control law (else the output is held).
    pub computed: bool,
}

#[derive(Debug, Clone)]
pub struct SuspensionController {
    pub law: StateFeedback,
    every: u64,
    held: f64,
}

impl SuspensionController {
    pub fn from_rig(rig: &SuspensionRig) -> SuspensionController {
        SuspensionController {
            law: StateFeedback::from_design(&Design::from_rig(rig)),
            every: rig.ticks_per_control_step(),
            held: 0.0,
        }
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
        if !inputs_ok {
            return ControlOutput {
                voltage: 0.0,
                safe: true,
                computed: false,
            };
        }
        let computed = tick.is_multiple_of(self.every);
        if computed {
            self.held = self.law.voltage(gap, velocity, current, xr);
        }
        ControlOutput {
            voltage: self.held,
            safe: false,
            computed,
        }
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

//! Rig 4: a steel ball held under one electromagnet, the teaching rig of
//! control labs, after "Introduction: State-Space Methods for Controller
//! Design" of the Control Tutorials for MATLAB and Simulink (see
//! `rigs/ball.toml`). The ball's nonlinear force `K i² / h`, the coil,
//! a voltage amplifier, the stops at the magnet and on the support, the
//! position and current sensors, and the tutorial's observer-based state
//! feedback.
//!
//! Sign convention: `h` is the ball's distance below the magnet (the gap),
//! so gravity and the external force (downward) increase it.

mod design;
mod model;
mod runtime;
mod samples;

pub use design::BallDesign;
pub use model::{BallParams, BallSensors, BallSim};
pub use runtime::{BallControl, BallPlant, WATCHDOG_TICKS};
pub use samples::{BallCommand, BallMeasurement, BallState};

use crate::rig::{RealtimeSection, RigError, RigSection, SupervisionSection};
use serde::{Deserialize, Serialize};

pub const BUILT_IN_TEXT: &str = include_str!("../../../../rigs/ball.toml");

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BallRig {
    pub rig: RigSection,
    pub ball: BallSection,
    pub coil: CoilSection,
    pub amplifier: VoltageAmplifierSection,
    pub sensors: BallSensorsSection,
    pub controller: PolePlacementSection,
    /// Optional: how the children run in real time (flags override it).
    #[serde(default)]
    pub realtime: Option<RealtimeSection>,
    /// Optional: how the supervisor watches and restarts the children.
    #[serde(default)]
    pub supervision: SupervisionSection,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BallSection {
    pub mass_kg: f64,
    pub gravity_m_s2: f64,
    /// `K` in `F = K i² / h`, N m/A².
    pub force_constant: f64,
    pub nominal_gap_m: f64,
    pub magnet_stop_m: f64,
    pub support_m: f64,
    pub internal_step_s: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CoilSection {
    pub inductance_h: f64,
    pub resistance_ohm: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VoltageAmplifierSection {
    pub max_output_v: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BallSensorsSection {
    pub rate_hz: f64,
    pub seed: u64,
    pub position_noise_m: f64,
    pub position_range_m: f64,
    pub position_adc_bits: u32,
    pub current_noise_a: f64,
    pub current_range_a: f64,
    pub current_adc_bits: u32,
}

/// Closed-loop poles as `[re, im]` pairs, 1/s: real, or in conjugate pairs.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PolePlacementSection {
    pub state_poles: Vec<[f64; 2]>,
    pub observer_poles: Vec<[f64; 2]>,
}

/// A rule of the rig file: the field, its value, whether it holds, and
/// what it must be.
type Rule = (&'static str, f64, bool, String);

impl BallRig {
    /// Parses and checks rig-file text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<BallRig, RigError> {
        let rig: BallRig = toml::from_str(text).map_err(|e| RigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        rig.validate(origin)?;
        Ok(rig)
    }

    /// The built-in ball rig.
    pub fn built_in() -> Result<BallRig, RigError> {
        BallRig::parse(BUILT_IN_TEXT, "built-in 'ball'")
    }

    /// The tick of plant, sensors and controller, s.
    pub fn tick_s(&self) -> f64 {
        1.0 / self.sensors.rate_hz
    }

    /// Checks every value a user can get wrong, then the design they
    /// make; the error names the first field that is wrong.
    pub fn validate(&self, origin: &str) -> Result<(), RigError> {
        for (field, value, holds, why) in
            self.value_rules().into_iter().chain(self.relation_rules())
        {
            if !holds {
                return Err(RigError::invalid(origin, field, value, &why));
            }
        }
        for (field, poles) in [
            ("controller.state_poles", &self.controller.state_poles),
            ("controller.observer_poles", &self.controller.observer_poles),
        ] {
            design::check_poles(poles)
                .map_err(|why| RigError::invalid(origin, field, poles.len() as f64, &why))?;
        }
        self.supervision.validate(origin)?;
        if let Some(rt) = &self.realtime {
            rt.validate(origin)?;
        }
        BallDesign::of(self)
            .map(|_| ())
            .map_err(|e| RigError::Invalid {
                origin: origin.to_string(),
                field: "controller",
                value: "its poles".into(),
                why: format!("give no design for this ball: {e}"),
            })
    }

    /// Each value on its own: positive and finite, or finite and not
    /// negative, or a whole range of bits.
    fn value_rules(&self) -> Vec<Rule> {
        let (b, c, a, s) = (&self.ball, &self.coil, &self.amplifier, &self.sensors);
        let positive = [
            ("ball.mass_kg", b.mass_kg),
            ("ball.gravity_m_s2", b.gravity_m_s2),
            ("ball.force_constant", b.force_constant),
            ("ball.nominal_gap_m", b.nominal_gap_m),
            ("ball.magnet_stop_m", b.magnet_stop_m),
            ("ball.support_m", b.support_m),
            ("ball.internal_step_s", b.internal_step_s),
            ("coil.inductance_h", c.inductance_h),
            ("coil.resistance_ohm", c.resistance_ohm),
            ("amplifier.max_output_v", a.max_output_v),
            ("sensors.rate_hz", s.rate_hz),
            ("sensors.position_range_m", s.position_range_m),
            ("sensors.current_range_a", s.current_range_a),
        ]
        .map(|(f, v)| {
            (
                f,
                v,
                v.is_finite() && v > 0.0,
                "must be a positive, finite number".to_string(),
            )
        });
        let not_negative = [
            ("sensors.position_noise_m", s.position_noise_m),
            ("sensors.current_noise_a", s.current_noise_a),
        ]
        .map(|(f, v)| {
            (
                f,
                v,
                v.is_finite() && v >= 0.0,
                "must be finite and zero or more".to_string(),
            )
        });
        let bits = [
            ("sensors.position_adc_bits", s.position_adc_bits),
            ("sensors.current_adc_bits", s.current_adc_bits),
        ]
        .map(|(f, v)| {
            (
                f,
                v as f64,
                (1..=32).contains(&v),
                "must be between 1 and 32".to_string(),
            )
        });
        positive
            .into_iter()
            .chain(not_negative)
            .chain(bits)
            .collect()
    }

    /// How the values must stand to each other (checked after each is
    /// valid on its own).
    fn relation_rules(&self) -> Vec<Rule> {
        let (b, s) = (&self.ball, &self.sensors);
        let steps = self.tick_s() / b.internal_step_s;
        let v0 = self.params().equilibrium_voltage();
        vec![
            (
                "ball.magnet_stop_m",
                b.magnet_stop_m,
                b.magnet_stop_m < b.nominal_gap_m,
                format!("must be below ball.nominal_gap_m = {} (the ball is held below the magnet's face)", b.nominal_gap_m),
            ),
            (
                "ball.support_m",
                b.support_m,
                b.support_m > b.nominal_gap_m,
                format!("must be beyond ball.nominal_gap_m = {} (the support lies below the operating point)", b.nominal_gap_m),
            ),
            (
                "sensors.position_range_m",
                s.position_range_m,
                s.position_range_m > b.support_m,
                format!("must exceed ball.support_m = {} so that the whole travel is measurable", b.support_m),
            ),
            (
                "sensors.rate_hz",
                s.rate_hz,
                (10.0..=100_000.0).contains(&s.rate_hz),
                "must be between 10 Hz and 100 kHz: the loop's poles are tens of rad/s, and \
                 the processes keep a tick of 10 us at most"
                    .to_string(),
            ),
            (
                "ball.internal_step_s",
                b.internal_step_s,
                (2.0 - 1e-9..=10_000.0).contains(&steps) && (steps - steps.round()).abs() <= 1e-6,
                "must divide the tick (1 / sensors.rate_hz) into a whole number (2 to 10000) of steps".to_string(),
            ),
            (
                "amplifier.max_output_v",
                self.amplifier.max_output_v,
                self.amplifier.max_output_v > v0,
                format!("must exceed the voltage that holds the ball at ball.nominal_gap_m, R i0 = {v0:.4} V"),
            ),
            (
                "sensors.current_range_a",
                s.current_range_a,
                s.current_range_a > self.amplifier.max_output_v / self.coil.resistance_ohm,
                format!(
                    "must exceed the largest current, amplifier.max_output_v / coil.resistance_ohm = {} A",
                    self.amplifier.max_output_v / self.coil.resistance_ohm
                ),
            ),
        ]
    }

    pub fn params(&self) -> BallParams {
        BallParams::of(self)
    }
}

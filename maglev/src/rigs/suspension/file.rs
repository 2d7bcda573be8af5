//! The suspension's rig file (TOML): the magnet, the mechanics, the
//! chopper, the sensors and the controller's design values, with the
//! shared `[rig]`, `[realtime]` and `[supervision]` sections.

use crate::rig::{
    check_bound, Bound, RealtimeSection, RigError, RigKind, RigSection, SupervisionSection,
};
use serde::{Deserialize, Serialize};

/// The suspension rig file that ships with the project (built-in
/// `suspension`).
pub const BUILT_IN_TEXT: &str = include_str!("../../../../rigs/suspension.toml");

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SuspensionRig {
    pub rig: RigSection,
    pub magnet: MagnetSection,
    pub mechanics: MechanicsSection,
    pub amplifier: AmplifierSection,
    pub sensors: SensorsSection,
    pub controller: ControllerSection,
    /// Optional: how the children run in real time (flags override it).
    #[serde(default)]
    pub realtime: Option<RealtimeSection>,
    /// Optional: how the supervisor watches and restarts the children.
    #[serde(default)]
    pub supervision: SupervisionSection,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MagnetSection {
    pub mass_kg: f64,
    pub nominal_gap_m: f64,
    pub resistance_ohm: f64,
    pub leakage_inductance_h: f64,
    pub gap_inductance_h: f64,
    pub gravity_m_s2: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MechanicsSection {
    pub rest_gap_m: f64,
    pub min_gap_m: f64,
    pub internal_step_s: f64,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum AmplifierKind {
    /// Switches the supply on for the duty cycle, freewheels for the rest.
    Chopper,
    /// Applies the period's mean voltage continuously.
    Averaged,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AmplifierSection {
    pub kind: AmplifierKind,
    pub supply_v: f64,
    pub period_s: f64,
    pub min_output_v: f64,
    pub max_output_v: f64,
    pub watchdog_periods: u32,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorsSection {
    pub rate_hz: f64,
    pub seed: u64,
    pub displacement: DisplacementSection,
    pub velocity: VelocitySection,
    pub current: CurrentSection,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DisplacementSection {
    pub carrier_hz: f64,
    pub filter_hz: f64,
    pub gain: f64,
    pub offset_m: f64,
    pub noise_m: f64,
    pub adc_bits: u32,
    pub range_m: f64,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum VelocityKind {
    /// Moving coil in a field gradient: direct, but picks up vibration.
    Coil,
    /// Difference of successive displacement readings, low-pass filtered.
    Differentiated,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VelocitySection {
    pub kind: VelocityKind,
    pub gain: f64,
    pub noise_m_s: f64,
    pub vibration_m_s: f64,
    pub vibration_hz: f64,
    pub filter_hz: f64,
    pub adc_bits: u32,
    pub range_m_s: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CurrentSection {
    pub gain: f64,
    pub offset_a: f64,
    pub noise_a: f64,
    pub adc_bits: u32,
    pub range_a: f64,
    /// The reading is the mean of this many samples (1: none).
    pub average_samples: u32,
}

/// Which column of Table 1 the design uses.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum AmplifierPolarity {
    Positive,
    Bipolar,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    pub rate_hz: f64,
    pub amplifier: AmplifierPolarity,
    #[serde(default)]
    pub wn: Option<f64>,
}

impl SuspensionRig {
    /// Parses and checks rig-file text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<SuspensionRig, RigError> {
        let rig: SuspensionRig = toml::from_str(text).map_err(|e| RigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        rig.validate(origin)?;
        super::model::Design::check(&rig, origin)?;
        Ok(rig)
    }

    fn validate(&self, origin: &str) -> Result<(), RigError> {
        if self.rig.kind != RigKind::Suspension {
            return Err(RigError::WrongKind {
                origin: origin.to_string(),
                found: self.rig.kind.as_str(),
                wanted: "its sections are not those of a suspension rig".to_string(),
            });
        }
        check_bound(
            origin,
            Bound::Positive,
            &[
                ("magnet.mass_kg", self.magnet.mass_kg),
                ("magnet.nominal_gap_m", self.magnet.nominal_gap_m),
                ("magnet.resistance_ohm", self.magnet.resistance_ohm),
                ("magnet.gap_inductance_h", self.magnet.gap_inductance_h),
                ("magnet.gravity_m_s2", self.magnet.gravity_m_s2),
                ("mechanics.rest_gap_m", self.mechanics.rest_gap_m),
                ("mechanics.min_gap_m", self.mechanics.min_gap_m),
                ("mechanics.internal_step_s", self.mechanics.internal_step_s),
                ("amplifier.supply_v", self.amplifier.supply_v),
                ("amplifier.period_s", self.amplifier.period_s),
                ("amplifier.max_output_v", self.amplifier.max_output_v),
                ("sensors.rate_hz", self.sensors.rate_hz),
                (
                    "sensors.displacement.carrier_hz",
                    self.sensors.displacement.carrier_hz,
                ),
                (
                    "sensors.displacement.filter_hz",
                    self.sensors.displacement.filter_hz,
                ),
                ("sensors.displacement.gain", self.sensors.displacement.gain),
                (
                    "sensors.displacement.range_m",
                    self.sensors.displacement.range_m,
                ),
                (
                    "sensors.velocity.filter_hz",
                    self.sensors.velocity.filter_hz,
                ),
                (
                    "sensors.velocity.range_m_s",
                    self.sensors.velocity.range_m_s,
                ),
                ("sensors.current.range_a", self.sensors.current.range_a),
                ("controller.rate_hz", self.controller.rate_hz),
            ],
        )?;
        check_bound(
            origin,
            Bound::NonNegative,
            &[
                (
                    "magnet.leakage_inductance_h",
                    self.magnet.leakage_inductance_h,
                ),
                ("amplifier.min_output_v", self.amplifier.min_output_v),
                (
                    "sensors.displacement.noise_m",
                    self.sensors.displacement.noise_m,
                ),
                (
                    "sensors.velocity.noise_m_s",
                    self.sensors.velocity.noise_m_s,
                ),
                (
                    "sensors.velocity.vibration_m_s",
                    self.sensors.velocity.vibration_m_s,
                ),
                (
                    "sensors.velocity.vibration_hz",
                    self.sensors.velocity.vibration_hz,
                ),
                ("sensors.current.noise_a", self.sensors.current.noise_a),
                ("sensors.velocity.gain", self.sensors.velocity.gain.abs()),
                ("sensors.current.gain", self.sensors.current.gain.abs()),
            ],
        )?;
        check_bound(
            origin,
            Bound::Finite,
            &[
                (
                    "sensors.displacement.offset_m",
                    self.sensors.displacement.offset_m,
                ),
                ("sensors.current.offset_a", self.sensors.current.offset_a),
            ],
        )?;
        self.check_gaps_and_rates(origin)?;
        self.check_amplifier(origin)?;
        self.check_timing(origin)?;
        self.check_sensor_parts(origin)?;
        self.supervision.validate(origin)?;
        if let Some(rt) = &self.realtime {
            rt.validate(origin)?;
        }
        if let Some(wn) = self.controller.wn {
            check_bound(origin, Bound::Positive, &[("controller.wn", wn)])?;
        }
        Ok(())
    }

    /// The gaps in their order, and the sensors' rates the simulation can take.
    fn check_gaps_and_rates(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let m = &self.mechanics;
        // Below 10 µm an RK4 stage can step past x = 0, where eq. (3) is singular.
        if m.min_gap_m < 1e-5 {
            return Err(invalid(
                "mechanics.min_gap_m",
                m.min_gap_m,
                "must be at least 1e-5 m (10 µm)",
            ));
        }
        if self.sensors.rate_hz > 100_000.0 {
            return Err(invalid(
                "sensors.rate_hz",
                self.sensors.rate_hz,
                "must be at most 100 kHz",
            ));
        }
        // The transformer is simulated at 20 substeps per sample.
        let sub_nyquist = self.sensors.rate_hz * 10.0;
        for (field, v) in [
            (
                "sensors.displacement.carrier_hz",
                self.sensors.displacement.carrier_hz,
            ),
            (
                "sensors.displacement.filter_hz",
                self.sensors.displacement.filter_hz,
            ),
        ] {
            if v >= sub_nyquist {
                return Err(invalid(
                    field,
                    v,
                    &format!("must be below {sub_nyquist} Hz (10 x sensors.rate_hz)"),
                ));
            }
        }
        if m.rest_gap_m <= m.min_gap_m {
            return Err(invalid(
                "mechanics.rest_gap_m",
                m.rest_gap_m,
                &format!("must be larger than mechanics.min_gap_m = {}", m.min_gap_m),
            ));
        }
        if self.magnet.nominal_gap_m <= m.min_gap_m || self.magnet.nominal_gap_m >= m.rest_gap_m {
            return Err(invalid(
                "magnet.nominal_gap_m",
                self.magnet.nominal_gap_m,
                "must lie between mechanics.min_gap_m and mechanics.rest_gap_m",
            ));
        }
        Ok(())
    }

    /// The chopper's outputs within its supply, and its watchdog.
    fn check_amplifier(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let a = &self.amplifier;
        if a.max_output_v > a.supply_v {
            return Err(invalid(
                "amplifier.max_output_v",
                a.max_output_v,
                "must not exceed amplifier.supply_v",
            ));
        }
        if a.min_output_v >= a.max_output_v {
            return Err(invalid(
                "amplifier.min_output_v",
                a.min_output_v,
                "must be below amplifier.max_output_v",
            ));
        }
        if a.watchdog_periods < 2 {
            return Err(invalid(
                "amplifier.watchdog_periods",
                a.watchdog_periods as f64,
                "must be at least 2 (a command can only arrive between two boundaries)",
            ));
        }
        Ok(())
    }

    /// The chopper, the plant's steps and the controller on the sensor's tick.
    fn check_timing(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let m = &self.mechanics;
        let sensor_period = 1.0 / self.sensors.rate_hz;
        let ratio = self.amplifier.period_s / sensor_period;
        if (ratio - ratio.round()).abs() > 1e-6 || ratio.round() < 1.0 {
            return Err(invalid(
                "amplifier.period_s",
                self.amplifier.period_s,
                "must be a whole number of sensor periods (1 / sensors.rate_hz)",
            ));
        }
        if m.internal_step_s > sensor_period / 2.0 {
            return Err(invalid(
                "mechanics.internal_step_s",
                m.internal_step_s,
                "must be at most half a sensor period",
            ));
        }
        let steps = sensor_period / m.internal_step_s;
        if (steps - steps.round()).abs() > 1e-6 {
            return Err(invalid(
                "mechanics.internal_step_s",
                m.internal_step_s,
                "must divide the sensor period into a whole number of steps",
            ));
        }
        let ctrl_ratio = self.sensors.rate_hz / self.controller.rate_hz;
        if (ctrl_ratio - ctrl_ratio.round()).abs() > 1e-6 || ctrl_ratio.round() < 1.0 {
            return Err(invalid(
                "controller.rate_hz",
                self.controller.rate_hz,
                "must divide sensors.rate_hz (the controller runs on every n-th measurement)",
            ));
        }
        Ok(())
    }

    /// The ADCs, the current's averaging, and the displacement's range over the travel.
    fn check_sensor_parts(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let m = &self.mechanics;
        for (field, bits) in [
            (
                "sensors.displacement.adc_bits",
                self.sensors.displacement.adc_bits,
            ),
            ("sensors.velocity.adc_bits", self.sensors.velocity.adc_bits),
            ("sensors.current.adc_bits", self.sensors.current.adc_bits),
        ] {
            if !(1..=32).contains(&bits) {
                return Err(invalid(field, bits as f64, "must be between 1 and 32"));
            }
        }
        let avg = self.sensors.current.average_samples;
        if avg == 0 || avg as usize > 64 {
            return Err(invalid(
                "sensors.current.average_samples",
                avg as f64,
                "must be between 1 and 64",
            ));
        }
        if self.sensors.displacement.range_m <= m.rest_gap_m {
            return Err(invalid(
                "sensors.displacement.range_m",
                self.sensors.displacement.range_m,
                "must exceed mechanics.rest_gap_m so that the whole travel is measurable",
            ));
        }
        Ok(())
    }

    /// Sensor ticks per chopper period.
    pub fn ticks_per_chopper_period(&self) -> u64 {
        (self.amplifier.period_s * self.sensors.rate_hz).round() as u64
    }

    /// Sensor ticks per controller step.
    pub fn ticks_per_control_step(&self) -> u64 {
        (self.sensors.rate_hz / self.controller.rate_hz).round() as u64
    }

    /// Simulated time of sensor tick `k`, s: the one expression every
    /// process uses, so that all of them agree on it to the last bit.
    pub fn tick_time(&self, k: u64) -> f64 {
        k as f64 * self.sensor_period_s()
    }

    pub fn sensor_period_s(&self) -> f64 {
        1.0 / self.sensors.rate_hz
    }

    /// The sensor period in whole nanoseconds (the tick of every clock).
    pub fn sensor_period_ns(&self) -> u64 {
        (1e9 / self.sensors.rate_hz).round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn built_in() -> String {
        BUILT_IN_TEXT.to_string()
    }

    #[test]
    fn built_in_rig_loads() {
        let rig = SuspensionRig::load("suspension").unwrap();
        assert_eq!(rig.magnet.mass_kg, 5.10);
        assert_eq!(rig.ticks_per_chopper_period(), 10);
        assert_eq!(rig.ticks_per_control_step(), 1);
        assert_eq!(rig.sensor_period_ns(), 200_000);
    }

    #[test]
    fn unknown_field_is_refused_by_name() {
        let text = built_in().replace("mass_kg = 5.10", "mass_kg = 5.10\nmas_kg = 5.0");
        let e = SuspensionRig::parse(&text, "t").unwrap_err().to_string();
        assert!(e.contains("mas_kg"), "{e}");
    }

    #[test]
    fn missing_field_is_refused_by_name() {
        let text = built_in().replace("resistance_ohm = 35.6", "");
        let e = SuspensionRig::parse(&text, "t").unwrap_err().to_string();
        assert!(e.contains("resistance_ohm"), "{e}");
    }

    #[test]
    fn non_physical_values_are_refused() {
        for (from, to, field) in [
            ("mass_kg = 5.10", "mass_kg = -5.10", "magnet.mass_kg"),
            (
                "resistance_ohm = 35.6",
                "resistance_ohm = 0.0",
                "magnet.resistance_ohm",
            ),
            (
                "rest_gap_m = 0.012",
                "rest_gap_m = 0.0001",
                "mechanics.rest_gap_m",
            ),
            ("mass_kg = 5.10", "mass_kg = nan", "magnet.mass_kg"),
            (
                "max_output_v = 60.0",
                "max_output_v = 80.0",
                "amplifier.max_output_v",
            ),
            (
                "rate_hz = 5000.0          # must",
                "rate_hz = 3000.0 # must",
                "controller.rate_hz",
            ),
        ] {
            let text = built_in().replace(from, to);
            assert_ne!(text, built_in(), "replacement {from} not found");
            let e = SuspensionRig::parse(&text, "t").unwrap_err().to_string();
            assert!(e.contains(field), "{field}: {e}");
        }
    }

    #[test]
    fn unknown_name_lists_the_built_ins() {
        let e = SuspensionRig::load("suspensoin").unwrap_err().to_string();
        assert!(e.contains("suspension"), "{e}");
        assert!(e.contains("bearing"), "{e}");
    }

    #[test]
    fn the_suspension_loader_refuses_the_bearing_by_kind() {
        let e = SuspensionRig::load("bearing").unwrap_err();
        assert!(
            matches!(
                e,
                RigError::WrongKind {
                    found: "bearing",
                    ..
                }
            ),
            "{e}"
        );
        let e = e.to_string();
        assert!(
            e.contains("bearing rig") && e.contains("supervisor design"),
            "{e}"
        );
    }
}

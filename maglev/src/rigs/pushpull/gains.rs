//! A gains file: the PD law `supervisor tune --out FILE` found, for
//! `supervisor run --rig pushpull --gains FILE` (TOML, SI units, every field
//! required, unknown fields refused).

use crate::rigs::controller_file::{self, ControllerFile};
use crate::rigs::pushpull::tune::Report;
use crate::rigs::pushpull::{Law, PushPullRig, SensorCalibration};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum GainsError {
    #[error(
        "cannot read gains file {path}: {source}; write one with `supervisor tune --out FILE`"
    )]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "gains file {origin} is malformed: {message}\na gains file is what `supervisor tune \
         --out FILE` writes"
    )]
    Parse { origin: String, message: String },
    #[error("gains file {origin}: {message}")]
    Invalid { origin: String, message: String },
    #[error(transparent)]
    Loop(#[from] controller_file::FileError),
}

/// The tuned PD law and the sensor calibration it reads through.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    pub kp_star: f64,
    pub kd_star: f64,
    /// 1/wn0 of the identified wn0, s.
    pub t0_s: f64,
    pub bias_p_a: f64,
    pub bias_n_a: f64,
    pub calibration_offset_m: f64,
    pub calibration_gain: f64,
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct File {
    gains: Gains,
}

/// `[law] name` of the PD law in a controller file.
pub const PD: &str = "pd";

impl Gains {
    /// The rig file's PD law as the model designs it: the sensor read
    /// through the rig file's own gain and offset, magnet p at the bias
    /// that balances the magnets' mismatch at the centre (eq. 15; kp ip² =
    /// kn Ib²). What the axis runs without a controller file; `supervisor
    /// tune` finds the same calibration and bias by measuring, as on an
    /// axis whose numbers are not known.
    pub fn of_rig(rig: &PushPullRig) -> Gains {
        let p = rig.params();
        Gains {
            kp_star: rig.controller.kp_star,
            kd_star: rig.controller.kd_star,
            t0_s: 1.0 / p.wn0(),
            bias_p_a: p.bias * (p.kn / p.kp).sqrt(),
            bias_n_a: p.bias,
            calibration_offset_m: rig.sensors.offset_m,
            calibration_gain: rig.sensors.gain,
        }
    }

    /// As a controller file's `[law]` (`name = "pd"`), with what made it.
    pub fn to_controller_file(&self, rig: &PushPullRig, method: &str) -> ControllerFile {
        let mut table = toml::Table::new();
        table.insert("name".into(), toml::Value::String(PD.into()));
        for (k, v) in [
            ("kp_star", self.kp_star),
            ("kd_star", self.kd_star),
            ("t0_s", self.t0_s),
            ("bias_p_a", self.bias_p_a),
            ("bias_n_a", self.bias_n_a),
            ("calibration_offset_m", self.calibration_offset_m),
            ("calibration_gain", self.calibration_gain),
        ] {
            table.insert(k.into(), toml::Value::Float(v));
        }
        ControllerFile {
            rig: controller_file::RigRef {
                kind: crate::rig::RigKind::PushPull.as_str().to_string(),
                name: Some(rig.rig.name.clone()),
                control_rate_hz: rig.controller.rate_hz,
            },
            provenance: controller_file::Provenance {
                method: Some(method.to_string()),
                created_by: Some(controller_file::created_by()),
                design: Default::default(),
            },
            body: controller_file::Body::Law {
                name: PD.to_string(),
                table,
            },
        }
    }

    /// The `[law]` of a controller file, checked as a gains file is.
    pub fn from_law(
        file: &ControllerFile,
        origin: &str,
        rig: &PushPullRig,
        iface: &crate::rigs::interface::ControllerInterface,
    ) -> anyhow::Result<Gains> {
        let g: Gains = controller_file::law_params(file, origin, iface, PD)?;
        g.check(origin, rig)?;
        Ok(g)
    }

    /// What a successful tuning found; `None` if it did not get that far.
    pub fn from_report(rig: &PushPullRig, report: &Report) -> Option<Gains> {
        if !report.succeeded {
            return None;
        }
        Some(Gains {
            kp_star: report.kp_star?,
            kd_star: report.kd_star?,
            t0_s: 1.0 / (2.0 * PI * report.identified_wn0_hz?),
            bias_p_a: report.bias_after_a?,
            bias_n_a: rig.rotor.bias_current_a,
            calibration_offset_m: report.sensor_offset_m?,
            calibration_gain: report.sensor_gain?,
        })
    }

    /// Reads and checks a gains file against `rig`.
    pub fn load(path: &str, rig: &PushPullRig) -> Result<Gains, GainsError> {
        let text = std::fs::read_to_string(path).map_err(|source| GainsError::Read {
            path: path.to_string(),
            source,
        })?;
        Gains::parse(&text, path, rig)
    }

    pub fn parse(text: &str, origin: &str, rig: &PushPullRig) -> Result<Gains, GainsError> {
        let file: File = toml::from_str(text).map_err(|e| GainsError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        let g = file.gains;
        g.check(origin, rig)?;
        Ok(g)
    }

    /// The law within the amplifiers' limits, the calibration finite.
    fn check(&self, origin: &str, rig: &PushPullRig) -> Result<(), GainsError> {
        let (law, cal) = self.law();
        let invalid = |message: String| GainsError::Invalid {
            origin: origin.to_string(),
            message,
        };
        law.validate(rig.amplifier.max_current_a)
            .map_err(|e| invalid(e.to_string()))?;
        if !(cal.offset_m.is_finite() && cal.gain.is_finite() && cal.gain > 0.0) {
            return Err(invalid(format!(
                "calibration offset {} m, gain {} must be finite, the gain positive",
                cal.offset_m, cal.gain
            )));
        }
        use crate::rigs::interface::RigInterface;
        let mut runner = super::LawRunner::new(rig);
        runner.set(law, cal);
        controller_file::check_discrete(origin, &rig.controller_interface(), &runner.pd.linear())?;
        Ok(())
    }

    /// The PD law (bias integrator off, centred reference) and the
    /// calibration.
    pub fn law(&self) -> (Law, SensorCalibration) {
        (
            Law::Pd {
                kp_star: self.kp_star,
                kd_star: self.kd_star,
                t0_s: self.t0_s,
                bias_p_a: Some(self.bias_p_a),
                bias_n_a: self.bias_n_a,
                bias_gain: 0.0,
                reference_m: 0.0,
            },
            SensorCalibration {
                offset_m: self.calibration_offset_m,
                gain: self.calibration_gain,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> Gains {
        Gains {
            kp_star: 2.3,
            kd_star: 1.1,
            t0_s: 0.0045,
            bias_p_a: 0.2965,
            bias_n_a: 0.3,
            calibration_offset_m: 15e-6,
            calibration_gain: 1.03,
        }
    }

    #[test]
    fn a_pd_law_file_round_trips_and_is_checked_as_a_gains_file_is() {
        use crate::rigs::interface::RigInterface;
        let rig = PushPullRig::built_in().unwrap();
        let iface = rig.controller_interface();
        let text = gains().to_controller_file(&rig, "a test").to_toml("a test");
        let load = |text: &str| {
            let file = controller_file::parse(text, "t").map_err(anyhow::Error::from)?;
            Gains::from_law(&file, "t", &rig, &iface)
        };
        assert_eq!(load(&text).unwrap(), gains());
        for (bad, says) in [
            (text.replace("kp_star", "kp_str"), "kp_str"),
            (
                text.replace("calibration_gain = 1.03e0", "calibration_gain = -1e0"),
                "gain",
            ),
        ] {
            let e = load(&bad).unwrap_err().to_string();
            assert!(e.contains(says), "{says}: {e}\n{bad}");
        }
    }

    #[test]
    fn a_gains_file_round_trips_and_bad_ones_are_refused_by_name() {
        let rig = PushPullRig::built_in().unwrap();
        // The form `supervisor tune --out` wrote before the controller
        // file's `[law]`, still read.
        let text = toml::to_string(&File { gains: gains() }).unwrap();
        assert_eq!(Gains::parse(&text, "t", &rig).unwrap(), gains());
        for (bad, says) in [
            (text.replace("kp_star", "kp_str"), "kp_str"),
            (text.replace("kd_star = 1.1", "kd_star = nan"), "Kd*"),
            (
                text.replace("calibration_gain = 1.03", "calibration_gain = -1.0"),
                "gain",
            ),
            ("[gains]\nkp_star = 2.0\n".to_string(), "missing field"),
        ] {
            let e = Gains::parse(&bad, "t", &rig).unwrap_err().to_string();
            assert!(e.contains(says), "{says}: {e}");
        }
        let e = Gains::load("/nonexistent/g.toml", &rig)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/nonexistent/g.toml") && e.contains("--out FILE"),
            "{e}"
        );
    }

    /// The PD's state space is what `PdController::step` computes: from
    /// the same readings (after its first, which only starts the rate),
    /// the same currents in deviations to rounding.
    #[test]
    fn the_pd_s_state_space_steps_as_the_pd_does() {
        let rig = PushPullRig::built_in().unwrap();
        let g = gains();
        let (law, cal) = g.law();
        let mut runner = crate::rigs::pushpull::LawRunner::new(&rig);
        runner.set(law, cal);
        let (a, b, c, d) = runner.pd.linear();
        let k = crate::lti::StateSpace::new(a, b, c, d).unwrap();
        let reading = |i: usize| cal.offset_m + 40e-6 * (0.37 * i as f64).sin();
        // After the first step the state is its displacement and no rate.
        let first = runner.step(reading(0));
        let mut x = nalgebra::DVector::from_vec(vec![first.x, 0.0]);
        for i in 1..200 {
            let y = nalgebra::DVector::from_vec(vec![reading(i) - cal.offset_m]);
            let u = k.c() * &x + k.d() * &y;
            x = k.a() * &x + k.b() * &y;
            let o = runner.step(reading(i));
            let (dp, dn) = (o.ip - g.bias_p_a, o.in_ - g.bias_n_a);
            assert!(
                (u[0] - dp).abs() < 1e-12 && (u[1] - dn).abs() < 1e-12,
                "step {i}: {u} vs {dp}, {dn}"
            );
        }
    }

    /// The rig file's gains hold the linearised axis; a rate gain that
    /// the sampled loop cannot carry is refused with its eigenvalue.
    #[test]
    fn a_pd_law_whose_sampled_loop_is_unstable_is_refused() {
        let rig = PushPullRig::built_in().unwrap();
        assert!(Gains::of_rig(&rig).check("t", &rig).is_ok());
        assert!(gains().check("t", &rig).is_ok());
        let too_fast = Gains {
            kd_star: 400.0,
            ..gains()
        };
        let e = too_fast.check("t", &rig).unwrap_err();
        let m = e.to_string();
        assert!(
            matches!(e, GainsError::Loop(controller_file::FileError::Unstable(_))),
            "{m}"
        );
        assert!(m.contains("is unstable: eigenvalue z = "), "{m}");
    }
}

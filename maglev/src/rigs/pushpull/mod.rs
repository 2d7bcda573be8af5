//! Rig 2: one axis of a turbo-molecular pump rotor between two opposed
//! electromagnets, current-controlled push-pull around a bias current
//! (seed 001). The nonlinear force with magnet mismatch, the touch-down
//! bearings, one current amplifier per magnet, the displacement sensor and
//! the PD controller of eq. (5)-(7).
//!
//! Sign convention: `x` is the rotor's displacement from the centre towards
//! magnet p (positive), `i` the control current, which adds to the bias of
//! magnet p and subtracts from that of magnet n.

mod design_report;
mod gains;
pub mod runtime;
mod samples;
pub mod tune;
mod tuning;

pub use gains::{Gains, GainsError};
pub use samples::{law_kind, PushPullCommand, PushPullMeasurement, PushPullState, TuneLaw};
pub use tuning::{PushPullTuneOptions, PushPullTuner};

use crate::rig::{check_bound, Bound, RigError, RigSection};
use crate::rigs::design_check::{check_finite, check_reachable, Figure, Limit};
use crate::sensor_parts::Adc;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

pub const BUILT_IN_TEXT: &str = include_str!("../../../../rigs/pushpull.toml");

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PushPullRig {
    pub rig: RigSection,
    pub rotor: RotorSection,
    pub amplifier: CurrentAmplifierSection,
    pub sensors: DisplacementSensorSection,
    pub controller: PdSection,
    pub tuning: TuningSection,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RotorSection {
    pub mass_kg: f64,
    pub nominal_gap_m: f64,
    pub bias_current_a: f64,
    pub force_constant_n_m2_a2: f64,
    pub mismatch_beta: f64,
    pub static_force_n: f64,
    pub touchdown_m: f64,
    pub internal_step_s: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CurrentAmplifierSection {
    pub bandwidth_hz: f64,
    pub max_current_a: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DisplacementSensorSection {
    pub rate_hz: f64,
    pub seed: u64,
    pub gain: f64,
    pub offset_m: f64,
    pub noise_m: f64,
    pub filter_hz: f64,
    pub adc_bits: u32,
    pub range_m: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PdSection {
    pub rate_hz: f64,
    pub kp_star: f64,
    pub kd_star: f64,
    pub derivative_filter_hz: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TuningSection {
    pub calibration_s: f64,
    pub relay_current_a: f64,
    pub relay_lead_s: f64,
    pub relay_hysteresis_m: f64,
    pub relay_settle_s: f64,
    pub relay_measure_s: f64,
    pub levitation_kp_star: f64,
    pub levitation_kd_star: f64,
    pub levitation_s: f64,
    pub bias_gain: f64,
    pub bias_tolerance: f64,
    pub bias_max_s: f64,
    pub step_m: f64,
    pub tune_gain: f64,
    pub tune_tolerance: f64,
    pub tune_max_iterations: u32,
}

impl PushPullRig {
    /// Parses and checks rig-file text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<PushPullRig, RigError> {
        let rig: PushPullRig = toml::from_str(text).map_err(|e| RigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        rig.validate(origin)?;
        Ok(rig)
    }

    /// The built-in push-pull rig.
    pub fn built_in() -> Result<PushPullRig, RigError> {
        PushPullRig::parse(BUILT_IN_TEXT, "built-in 'pushpull'")
    }

    /// Checks every value a user can get wrong; the error names the field.
    pub fn validate(&self, origin: &str) -> Result<(), RigError> {
        let (r, a, s, c, t) = (
            &self.rotor,
            &self.amplifier,
            &self.sensors,
            &self.controller,
            &self.tuning,
        );
        check_bound(
            origin,
            Bound::Positive,
            &[
                ("rotor.mass_kg", r.mass_kg),
                ("rotor.nominal_gap_m", r.nominal_gap_m),
                ("rotor.bias_current_a", r.bias_current_a),
                ("rotor.force_constant_n_m2_a2", r.force_constant_n_m2_a2),
                ("rotor.touchdown_m", r.touchdown_m),
                ("rotor.internal_step_s", r.internal_step_s),
                ("amplifier.bandwidth_hz", a.bandwidth_hz),
                ("amplifier.max_current_a", a.max_current_a),
                ("sensors.rate_hz", s.rate_hz),
                ("sensors.gain", s.gain),
                ("sensors.filter_hz", s.filter_hz),
                ("sensors.range_m", s.range_m),
                ("controller.rate_hz", c.rate_hz),
                ("controller.kp_star", c.kp_star),
                ("controller.kd_star", c.kd_star),
                ("controller.derivative_filter_hz", c.derivative_filter_hz),
                ("tuning.calibration_s", t.calibration_s),
                ("tuning.relay_current_a", t.relay_current_a),
                ("tuning.relay_settle_s", t.relay_settle_s),
                ("tuning.relay_measure_s", t.relay_measure_s),
                ("tuning.levitation_kp_star", t.levitation_kp_star),
                ("tuning.levitation_kd_star", t.levitation_kd_star),
                ("tuning.levitation_s", t.levitation_s),
                ("tuning.bias_gain", t.bias_gain),
                ("tuning.bias_tolerance", t.bias_tolerance),
                ("tuning.bias_max_s", t.bias_max_s),
                ("tuning.step_m", t.step_m),
                ("tuning.tune_gain", t.tune_gain),
            ],
        )?;
        check_bound(
            origin,
            Bound::Finite,
            &[
                ("rotor.static_force_n", r.static_force_n),
                ("sensors.offset_m", s.offset_m),
                ("sensors.noise_m", s.noise_m),
                ("tuning.relay_lead_s", t.relay_lead_s),
                ("tuning.relay_hysteresis_m", t.relay_hysteresis_m),
                ("tuning.tune_tolerance", t.tune_tolerance),
            ],
        )?;
        self.check_non_negative(origin)?;
        self.check_geometry(origin)?;
        self.check_sampling(origin)?;
        self.check_tuning(origin)?;
        self.check_design(origin)
    }

    /// Noise and the relay's lead and hysteresis: zero or more.
    fn check_non_negative(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let (s, t) = (&self.sensors, &self.tuning);
        for (field, v) in [
            ("sensors.noise_m", s.noise_m),
            ("tuning.relay_lead_s", t.relay_lead_s),
            ("tuning.relay_hysteresis_m", t.relay_hysteresis_m),
        ] {
            if v < 0.0 {
                return Err(invalid(field, v, "must be zero or more"));
            }
        }
        Ok(())
    }

    /// The mismatch, the touch-down bearings inside the gap, the current above the bias and the sensor's range over the travel.
    fn check_geometry(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let (r, a, s) = (&self.rotor, &self.amplifier, &self.sensors);
        if !(0.0..0.5).contains(&r.mismatch_beta) {
            return Err(invalid(
                "rotor.mismatch_beta",
                r.mismatch_beta,
                "must be in [0, 0.5): kn = kp (1 - beta)",
            ));
        }
        if r.touchdown_m >= r.nominal_gap_m {
            return Err(invalid(
                "rotor.touchdown_m",
                r.touchdown_m,
                &format!(
                    "must be smaller than rotor.nominal_gap_m = {} (the touch-down bearings keep the rotor off the magnets)",
                    r.nominal_gap_m
                ),
            ));
        }
        if a.max_current_a <= r.bias_current_a {
            return Err(invalid(
                "amplifier.max_current_a",
                a.max_current_a,
                "must exceed rotor.bias_current_a",
            ));
        }
        if s.range_m <= r.touchdown_m {
            return Err(invalid(
                "sensors.range_m",
                s.range_m,
                "must exceed rotor.touchdown_m so that the whole travel is measurable",
            ));
        }
        Ok(())
    }

    /// The ADC, the plant's steps per sensor period, and the PD on every measurement.
    fn check_sampling(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let (r, s, c) = (&self.rotor, &self.sensors, &self.controller);
        if !(1..=32).contains(&s.adc_bits) {
            return Err(invalid(
                "sensors.adc_bits",
                s.adc_bits as f64,
                "must be between 1 and 32",
            ));
        }
        let period = 1.0 / s.rate_hz;
        let steps = period / r.internal_step_s;
        if steps < 2.0 - 1e-9 || (steps - steps.round()).abs() > 1e-6 {
            return Err(invalid(
                "rotor.internal_step_s",
                r.internal_step_s,
                "must divide the sensor period into a whole number (2 or more) of steps",
            ));
        }
        if (c.rate_hz - s.rate_hz).abs() > 1e-9 {
            return Err(invalid(
                "controller.rate_hz",
                c.rate_hz,
                "must equal sensors.rate_hz on this rig (the PD runs on every measurement)",
            ));
        }
        Ok(())
    }

    /// The tuning sequence's own limits.
    fn check_tuning(&self, origin: &str) -> Result<(), RigError> {
        let invalid = |field, value, why: &str| RigError::invalid(origin, field, value, why);
        let (r, c, t) = (&self.rotor, &self.controller, &self.tuning);
        if c.kp_star <= 1.0 || t.levitation_kp_star <= 1.0 {
            let (f, v) = if c.kp_star <= 1.0 {
                ("controller.kp_star", c.kp_star)
            } else {
                ("tuning.levitation_kp_star", t.levitation_kp_star)
            };
            return Err(invalid(
                f,
                v,
                "must exceed 1: Kp* = 1 + wn*^2 (eq. 12), below it the axis is unstable",
            ));
        }
        if t.tune_tolerance <= 0.0 || t.tune_tolerance >= 0.5 {
            return Err(invalid(
                "tuning.tune_tolerance",
                t.tune_tolerance,
                "must be between 0 and 0.5",
            ));
        }
        if t.tune_max_iterations == 0 {
            return Err(invalid(
                "tuning.tune_max_iterations",
                0.0,
                "must be at least 1",
            ));
        }
        if t.step_m >= r.touchdown_m / 2.0 {
            return Err(invalid(
                "tuning.step_m",
                t.step_m,
                "must be below half of rotor.touchdown_m",
            ));
        }
        Ok(())
    }

    /// Refuses an axis the amplifiers cannot hold at the centre (the
    /// static force beyond what the push-pull currents within
    /// `amplifier.max_current_a` pull), or whose derived figures (the
    /// linearised stiffness and gain, wn0, which scales the closed-loop
    /// poles, and the PD gains in SI) are not finite.
    fn check_design(&self, origin: &str) -> Result<(), RigError> {
        let p = self.params();
        // Control current i moves magnet p to Ib + i and magnet n to
        // Ib - i; both must stay within 0 .. max. The net pull at the
        // centre grows with i, so its extremes bound what can be held.
        let reach = p.bias.min(self.amplifier.max_current_a - p.bias);
        let pull = |i: f64| p.force(0.0, p.bias + i, p.bias - i) - p.static_force;
        check_reachable(
            origin,
            Figure {
                name: "the magnets' pull that holds rotor.static_force_n at the centre",
                value: -p.static_force,
            },
            "N",
            Limit {
                field: "the most they pull towards magnet n within amplifier.max_current_a",
                value: pull(-reach),
            },
            Limit {
                field: "the most they pull towards magnet p within amplifier.max_current_a",
                value: pull(reach),
            },
            "so the rotor rests on a touch-down bearing",
        )?;
        let wn0 = p.wn0();
        let figure = |name, value| Figure { name, value };
        check_finite(
            origin,
            &[
                figure("ks (the negative stiffness 4 k Ib^2 / Xg^3, N/m)", p.ks()),
                figure("ki (the current gain 4 k Ib / Xg^2, N/A)", p.ki()),
                figure("wn0 (the open-loop natural frequency, rad/s)", wn0),
                figure("t0 = 1/wn0 (s)", 1.0 / wn0),
                figure("Kp0 = Ib/Xg (A/m)", p.kp0()),
                figure(
                    "the PD's proportional gain Kp* Kp0 (A/m)",
                    self.controller.kp_star * p.kp0(),
                ),
                figure(
                    "the PD's derivative gain Kd* Kp0 t0 (A s/m)",
                    self.controller.kd_star * p.kp0() / wn0,
                ),
                figure(
                    "the force limit (N)",
                    crate::rigs::RigLimits::force_limit(self).unwrap_or(0.0),
                ),
            ],
        )
    }

    pub fn params(&self) -> Params {
        let r = &self.rotor;
        Params {
            mass: r.mass_kg,
            gap: r.nominal_gap_m,
            bias: r.bias_current_a,
            kp: r.force_constant_n_m2_a2,
            kn: r.force_constant_n_m2_a2 * (1.0 - r.mismatch_beta),
            static_force: r.static_force_n,
            touchdown: r.touchdown_m,
        }
    }

    pub fn sensor_period_s(&self) -> f64 {
        1.0 / self.sensors.rate_hz
    }
}

/// The axis's physical constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub mass: f64,
    /// Xg, m.
    pub gap: f64,
    /// Ib, A.
    pub bias: f64,
    /// Force constants of magnets p and n, N m²/A².
    pub kp: f64,
    pub kn: f64,
    pub static_force: f64,
    pub touchdown: f64,
}

impl Params {
    /// Net force towards p of coil currents `ip`, `in_` at displacement `x`.
    pub fn force(&self, x: f64, ip: f64, in_: f64) -> f64 {
        let gp = self.gap - x;
        let gn = self.gap + x;
        self.kp * (ip / gp).powi(2) - self.kn * (in_ / gn).powi(2) + self.static_force
    }

    /// Negative stiffness of eq. (1), ks = 4 k Ib²/Xg³, with k = kp.
    pub fn ks(&self) -> f64 {
        4.0 * self.kp * self.bias.powi(2) / self.gap.powi(3)
    }

    /// Current gain of eq. (1), ki = 4 k Ib/Xg².
    pub fn ki(&self) -> f64 {
        4.0 * self.kp * self.bias / self.gap.powi(2)
    }

    /// The open-loop natural frequency wn0 = sqrt(ks/m), rad/s.
    pub fn wn0(&self) -> f64 {
        (self.ks() / self.mass).sqrt()
    }

    /// Kp0 = Ib/Xg, A/m (eq. 5).
    pub fn kp0(&self) -> f64 {
        self.bias / self.gap
    }

    /// The steady normalised offset eq. (15) predicts for mismatch
    /// `beta` under proportional gain `kp_star`.
    pub fn predicted_offset_star(beta: f64, kp_star: f64) -> f64 {
        beta / (2.0 * (2.0 - beta)) / (kp_star - 1.0)
    }
}

/// The plant: rotor, touch-down bearings and the two current amplifiers.
#[derive(Debug, Clone, PartialEq)]
pub struct PushPullSim {
    pub p: Params,
    /// Amplifier pole, 1/s.
    amp_pole: f64,
    max_current: f64,
    h: f64,
    substeps: u32,
    /// x, v, ip, in.
    pub state: [f64; 4],
    /// Current commands of magnets p and n, A (after the limits).
    command: [f64; 2],
    /// External force towards p, N (a disturbance).
    pub external_force: f64,
    /// Ticks in contact with a touch-down bearing so far.
    pub contact_ticks: u64,
}

impl PushPullSim {
    /// The rotor resting on the touch-down bearing of magnet n, no current:
    /// the cold start.
    pub fn new(rig: &PushPullRig) -> PushPullSim {
        let p = rig.params();
        let period = rig.sensor_period_s();
        let substeps = (period / rig.rotor.internal_step_s).round() as u32;
        PushPullSim {
            p,
            amp_pole: 2.0 * PI * rig.amplifier.bandwidth_hz,
            max_current: rig.amplifier.max_current_a,
            h: period / substeps as f64,
            substeps,
            state: [-p.touchdown, 0.0, 0.0, 0.0],
            command: [0.0, 0.0],
            external_force: 0.0,
            contact_ticks: 0,
        }
    }

    /// Sets the current commands of both magnets, clamped to what the
    /// amplifiers can give (0 .. max: a magnet only pulls).
    pub fn command(&mut self, ip: f64, in_: f64) {
        let clamp = |i: f64| {
            if i.is_finite() {
                i.clamp(0.0, self.max_current)
            } else {
                0.0
            }
        };
        self.command = [clamp(ip), clamp(in_)];
    }

    pub fn x(&self) -> f64 {
        self.state[0]
    }

    pub fn in_contact(&self) -> bool {
        self.state[0].abs() >= self.p.touchdown
    }

    fn derivative(&self, s: &[f64; 4]) -> [f64; 4] {
        let f = self.p.force(s[0], s[2], s[3]) + self.external_force;
        [
            s[1],
            f / self.p.mass,
            self.amp_pole * (self.command[0] - s[2]),
            self.amp_pole * (self.command[1] - s[3]),
        ]
    }

    /// Advances one sensor period (RK4 substeps); at a touch-down bearing
    /// the rotor stops, and stays while the force presses it on.
    pub fn advance(&mut self) {
        for _ in 0..self.substeps {
            let s = self.state;
            let h = self.h;
            let add = |a: &[f64; 4], d: &[f64; 4], k: f64| {
                [
                    a[0] + k * d[0],
                    a[1] + k * d[1],
                    a[2] + k * d[2],
                    a[3] + k * d[3],
                ]
            };
            let k1 = self.derivative(&s);
            let k2 = self.derivative(&add(&s, &k1, h / 2.0));
            let k3 = self.derivative(&add(&s, &k2, h / 2.0));
            let k4 = self.derivative(&add(&s, &k3, h));
            let mut n = [0.0; 4];
            for j in 0..4 {
                n[j] = s[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
            let td = self.p.touchdown;
            if n[0] >= td {
                n[0] = td;
                n[1] = n[1].min(0.0);
            } else if n[0] <= -td {
                n[0] = -td;
                n[1] = n[1].max(0.0);
            }
            self.state = n;
        }
        if self.in_contact() {
            self.contact_ticks += 1;
        }
    }
}

/// The displacement sensor: first-order bandwidth, gain error, offset,
/// seeded noise, ADC.
#[derive(Debug, Clone)]
pub struct DisplacementSensor {
    gain: f64,
    offset: f64,
    noise: f64,
    alpha: f64,
    filtered: Option<f64>,
    adc: Adc,
    rng: ChaCha8Rng,
}

impl DisplacementSensor {
    pub fn new(rig: &PushPullRig) -> DisplacementSensor {
        let s = &rig.sensors;
        DisplacementSensor {
            gain: s.gain,
            offset: s.offset_m,
            noise: s.noise_m,
            alpha: 1.0 - (-2.0 * PI * s.filter_hz / s.rate_hz).exp(),
            filtered: None,
            adc: Adc {
                lo: -s.range_m,
                hi: s.range_m,
                bits: s.adc_bits,
            },
            rng: ChaCha8Rng::seed_from_u64(s.seed),
        }
    }

    /// One reading of true displacement `x`.
    pub fn read(&mut self, x: f64) -> f64 {
        let f = match self.filtered {
            Some(f) => f + self.alpha * (x - f),
            None => x,
        };
        self.filtered = Some(f);
        let n: f64 = self.rng.sample(StandardNormal);
        self.adc
            .convert(self.gain * f + self.offset + self.noise * n)
    }
}

/// What stage (a) found: reading = gain · x + offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorCalibration {
    pub offset_m: f64,
    pub gain: f64,
}

impl SensorCalibration {
    pub const IDENTITY: SensorCalibration = SensorCalibration {
        offset_m: 0.0,
        gain: 1.0,
    };

    pub fn displacement(&self, reading: f64) -> f64 {
        (reading - self.offset_m) / self.gain
    }
}

/// The PD controller of eq. (7) in normalised gains, with the biases of
/// both magnets and an integrator on the offset that trims the bias of
/// magnet p (section 3.5).
#[derive(Debug, Clone, PartialEq)]
pub struct PdController {
    /// Kp0 = Ib/Xg, A/m.
    pub kp0: f64,
    /// t0 = 1/wn0 (identified), s.
    pub t0: f64,
    pub kp_star: f64,
    pub kd_star: f64,
    pub bias_p: f64,
    pub bias_n: f64,
    pub calibration: SensorCalibration,
    /// Bias integrator gain, A per (s · normalised offset); 0: off.
    pub bias_gain: f64,
    dt: f64,
    deriv_alpha: f64,
    last_x: Option<f64>,
    velocity: f64,
}

/// One PD step's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdOutput {
    /// Calibrated displacement, m.
    pub x: f64,
    /// Filtered rate, m/s.
    pub velocity: f64,
    /// Control current i, A.
    pub current: f64,
    /// Coil current commands of magnets p and n, A.
    pub ip: f64,
    pub in_: f64,
}

impl PdController {
    pub fn new(
        p: &Params,
        t0: f64,
        kp_star: f64,
        kd_star: f64,
        calibration: SensorCalibration,
        rate_hz: f64,
        derivative_filter_hz: f64,
    ) -> PdController {
        PdController {
            kp0: p.kp0(),
            t0,
            kp_star,
            kd_star,
            bias_p: p.bias,
            bias_n: p.bias,
            calibration,
            bias_gain: 0.0,
            dt: 1.0 / rate_hz,
            deriv_alpha: 1.0 - (-2.0 * PI * derivative_filter_hz / rate_hz).exp(),
            last_x: None,
            velocity: 0.0,
        }
    }

    /// Forgets the derivative's history (a new start).
    pub fn reset(&mut self) {
        self.last_x = None;
        self.velocity = 0.0;
    }

    /// Updates the filtered rate from calibrated displacement `x`.
    pub fn observe(&mut self, x: f64) -> f64 {
        if let Some(last) = self.last_x {
            let raw = (x - last) / self.dt;
            self.velocity += self.deriv_alpha * (raw - self.velocity);
        }
        self.last_x = Some(x);
        self.velocity
    }

    /// One step on sensor reading `reading`, reference `reference_m`.
    pub fn step(&mut self, reading: f64, reference_m: f64) -> PdOutput {
        let x = self.calibration.displacement(reading);
        let v = self.observe(x);
        let kp = self.kp_star * self.kp0;
        let kd = self.kd_star * self.kp0 * self.t0;
        let i = -(kp * (x - reference_m) + kd * v);
        if self.bias_gain > 0.0 {
            // x > 0: the rotor sits towards p, whose pull is the stronger.
            let gap = self.bias() / self.kp0;
            self.bias_p -= self.bias_gain * (x - reference_m) / gap * self.dt;
        }
        PdOutput {
            x,
            velocity: v,
            current: i,
            ip: self.bias_p + i,
            in_: self.bias_n - i,
        }
    }

    /// The nominal bias Ib (kept in `bias_n`, which the trim leaves alone).
    fn bias(&self) -> f64 {
        self.bias_n
    }

    /// [`Self::step`] with the bias integrator off, as a discrete state
    /// space in deviations: from the sensor reading to the two coil
    /// currents (the interface's signals), its states the last calibrated
    /// displacement and the filtered rate. What the closed-loop check of a
    /// PD law runs on; constant offsets (biases, calibration offset) leave
    /// it out, as they do not change stability.
    pub fn linear(&self) -> crate::rigs::controller_file::Abcd {
        use nalgebra::DMatrix;
        let (a, dt, g) = (self.deriv_alpha, self.dt, self.calibration.gain);
        let kp = self.kp_star * self.kp0;
        let kd = self.kd_star * self.kp0 * self.t0;
        let r = a / dt;
        // v[k] = (1 - a) v[k-1] + r (x[k] - x[k-1]), x = reading / g;
        // i = -(kp x + kd v); ip = +i, in = -i.
        let am = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, -r, 1.0 - a]);
        let bm = DMatrix::from_row_slice(2, 1, &[1.0 / g, r / g]);
        let ci = [kd * r, -kd * (1.0 - a)];
        let di = -(kp + kd * r) / g;
        let cm = DMatrix::from_row_slice(2, 2, &[ci[0], ci[1], -ci[0], -ci[1]]);
        let dm = DMatrix::from_row_slice(2, 1, &[di, -di]);
        (am, bm, cm, dm)
    }
}

/// A per-tick control law of the push-pull axis: what `control-proc`
/// runs on every measurement while the supervisor's tuner decides which
/// law comes next. The tuner runs an identical copy, so that both see the
/// same calibrated position, rate and bias.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law {
    /// Both coils off.
    Safe,
    /// Fixed coil currents of magnets p and n, A.
    Open { ip: f64, in_: f64 },
    /// Relay of amplitude `current_a` on x + `lead_s` dx/dt with
    /// hysteresis `hysteresis_m`, around bias `bias_a`.
    Relay {
        current_a: f64,
        lead_s: f64,
        hysteresis_m: f64,
        bias_a: f64,
    },
    /// The PD of eq. (7); `bias_p_a: None` keeps the bias of magnet p as the
    /// integrator left it; `bias_gain` > 0 runs the integrator.
    Pd {
        kp_star: f64,
        kd_star: f64,
        t0_s: f64,
        bias_p_a: Option<f64>,
        bias_n_a: f64,
        bias_gain: f64,
        reference_m: f64,
    },
}

impl Law {
    /// Whether every number in the law is finite and sensible for a rig
    /// with current limit `max_current_a`: a law from another process is
    /// checked before it drives a coil.
    pub fn validate(&self, max_current_a: f64) -> Result<(), LawError> {
        let err = |what, value, why| Err(LawError { what, value, why });
        let finite = |what, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                err(what, v, "is not finite")
            }
        };
        let current = |what, v: f64| {
            finite(what, v)?;
            if (0.0..=max_current_a).contains(&v) {
                Ok(())
            } else {
                err(what, v, "A is outside 0 .. amplifier.max_current_a")
            }
        };
        match *self {
            Law::Safe => Ok(()),
            Law::Open { ip, in_ } => {
                current("ip", ip)?;
                current("in", in_)
            }
            Law::Relay {
                current_a,
                lead_s,
                hysteresis_m,
                bias_a,
            } => {
                current("relay current", current_a)?;
                current("bias", bias_a)?;
                finite("lead", lead_s)?;
                finite("hysteresis", hysteresis_m)
            }
            Law::Pd {
                kp_star,
                kd_star,
                t0_s,
                bias_p_a,
                bias_n_a,
                bias_gain,
                reference_m,
            } => {
                if !(kp_star > 1.0 && kp_star.is_finite()) {
                    return err("Kp*", kp_star, "must exceed 1");
                }
                if !(kd_star > 0.0 && kd_star.is_finite()) {
                    return err("Kd*", kd_star, "must be positive");
                }
                if !(t0_s > 0.0 && t0_s.is_finite()) {
                    return err("t0", t0_s, "s must be positive");
                }
                if let Some(b) = bias_p_a {
                    current("bias p", b)?;
                }
                current("bias n", bias_n_a)?;
                finite("bias gain", bias_gain)?;
                finite("reference", reference_m)
            }
        }
    }
}

/// Why a [`Law`] cannot drive a coil. Plain data, so that refusing a law
/// inside a real-time loop allocates nothing; it is formatted afterwards.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawError {
    pub what: &'static str,
    pub value: f64,
    pub why: &'static str,
}

impl std::fmt::Display for LawError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} = {} {}", self.what, self.value, self.why)
    }
}

/// Runs a [`Law`] tick by tick, keeping the rate estimate and the bias
/// integrator across law changes (bumpless).
#[derive(Debug, Clone, PartialEq)]
pub struct LawRunner {
    pub law: Law,
    pub pd: PdController,
    relay_high: bool,
}

/// One tick of a law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawOutput {
    /// Calibrated displacement, m.
    pub x: f64,
    /// Coil current commands of magnets p and n, A.
    pub ip: f64,
    pub in_: f64,
    /// Bias of magnet p now, A (the integrator's state).
    pub bias_p: f64,
    pub safe: bool,
}

impl LawRunner {
    /// Starts in the safe state with no calibration.
    pub fn new(rig: &PushPullRig) -> LawRunner {
        LawRunner {
            law: Law::Safe,
            pd: PdController::new(
                &rig.params(),
                1.0,
                2.0,
                1.0,
                SensorCalibration::IDENTITY,
                rig.controller.rate_hz,
                rig.controller.derivative_filter_hz,
            ),
            relay_high: true,
        }
    }

    pub fn set(&mut self, law: Law, calibration: SensorCalibration) {
        self.pd.calibration = calibration;
        if let Law::Pd {
            kp_star,
            kd_star,
            t0_s,
            bias_p_a,
            bias_n_a,
            bias_gain,
            ..
        } = law
        {
            self.pd.kp_star = kp_star;
            self.pd.kd_star = kd_star;
            self.pd.t0 = t0_s;
            if let Some(b) = bias_p_a {
                self.pd.bias_p = b;
            }
            self.pd.bias_n = bias_n_a;
            self.pd.bias_gain = bias_gain;
        }
        self.law = law;
    }

    pub fn calibration(&self) -> SensorCalibration {
        self.pd.calibration
    }

    pub fn step(&mut self, reading: f64) -> LawOutput {
        let x = self.pd.calibration.displacement(reading);
        let (ip, in_, safe) = match self.law {
            Law::Safe => {
                self.pd.observe(x);
                (0.0, 0.0, true)
            }
            Law::Open { ip, in_ } => {
                self.pd.observe(x);
                (ip, in_, false)
            }
            Law::Relay {
                current_a,
                lead_s,
                hysteresis_m,
                bias_a,
            } => {
                let v = self.pd.observe(x);
                let e = x + lead_s * v;
                if self.relay_high && e > hysteresis_m {
                    self.relay_high = false;
                } else if !self.relay_high && e < -hysteresis_m {
                    self.relay_high = true;
                }
                let i = if self.relay_high {
                    current_a
                } else {
                    -current_a
                };
                (bias_a + i, bias_a - i, false)
            }
            Law::Pd { reference_m, .. } => {
                let o = self.pd.step(reading, reference_m);
                (o.ip, o.in_, false)
            }
        };
        LawOutput {
            x,
            ip,
            in_,
            bias_p: self.pd.bias_p,
            safe,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> PushPullRig {
        PushPullRig::built_in().expect("built-in rig parses")
    }

    #[test]
    fn built_in_rig_has_the_papers_wn0() {
        let p = rig().params();
        let hz = p.wn0() / (2.0 * PI);
        assert!((hz - 34.0).abs() < 0.05, "wn0 = {hz} Hz");
        // Kp0 = Ib/Xg = 1.3 A/mm as the paper's figures say.
        assert!((p.kp0() * 1e-3 - 1.304).abs() < 0.001);
        assert!((p.ks() / p.ki() - p.bias / p.gap).abs() < 1e-9 * p.ks());
    }

    #[test]
    fn force_linearises_to_eq_1() {
        let mut r = rig();
        r.rotor.mismatch_beta = 0.0;
        let p = r.params();
        let (dx, di) = (1e-9, 1e-6);
        let ks = (p.force(dx, p.bias, p.bias) - p.force(-dx, p.bias, p.bias)) / (2.0 * dx);
        let ki = (p.force(0.0, p.bias + di, p.bias - di) - p.force(0.0, p.bias - di, p.bias + di))
            / (2.0 * di);
        assert!((ks / p.ks() - 1.0).abs() < 1e-6, "{ks} vs {}", p.ks());
        assert!((ki / p.ki() - 1.0).abs() < 1e-6, "{ki} vs {}", p.ki());
        assert_eq!(p.force(0.0, p.bias, p.bias), 0.0);
    }

    #[test]
    fn without_current_the_rotor_stays_on_its_bearing_and_with_bias_it_falls_away() {
        let r = rig();
        let mut sim = PushPullSim::new(&r);
        for _ in 0..100 {
            sim.advance();
        }
        assert_eq!(sim.x(), -r.rotor.touchdown_m);
        // Pulled by magnet p alone it crosses to the other bearing and stops there.
        sim.command(r.rotor.bias_current_a, 0.0);
        for _ in 0..500 {
            sim.advance();
        }
        assert_eq!(sim.x(), r.rotor.touchdown_m);
        assert_eq!(sim.state[1], 0.0);
    }

    #[test]
    fn bad_values_are_refused_naming_the_field() {
        let text = BUILT_IN_TEXT.replace("mass_kg = 1.0", "mass_kg = -1.0");
        let e = PushPullRig::parse(&text, "t").unwrap_err().to_string();
        assert!(e.contains("rotor.mass_kg"), "{e}");
        let text = BUILT_IN_TEXT.replace("touchdown_m = 0.00012", "touchdown_m = 0.0003");
        let e = PushPullRig::parse(&text, "t").unwrap_err().to_string();
        assert!(e.contains("rotor.touchdown_m"), "{e}");
        let text = BUILT_IN_TEXT.replace("[amplifier]", "[amplifier]\nbandwith_hz = 3.0");
        let e = PushPullRig::parse(&text, "t").unwrap_err().to_string();
        assert!(e.contains("bandwith_hz"), "{e}");
        let text = BUILT_IN_TEXT.replace("kp_star = 2.0", "kp_star = nan");
        let e = PushPullRig::parse(&text, "t").unwrap_err().to_string();
        assert!(e.contains("controller.kp_star"), "{e}");
    }
}

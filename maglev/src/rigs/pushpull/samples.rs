//! The push-pull axis's samples, and its run-time parameter: the law the
//! supervisor (its tuner, or a plain run) sends to control-proc.

use crate::rigs::{Sample, ZeroCopySend};

/// Supervisor → control-proc on the push-pull rig: the control law to run
/// from measurement `from_seq` on (see [`crate::rigs::pushpull::Law`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::TuneLaw")]
#[repr(C)]
pub struct TuneLaw {
    pub seq: u64,
    pub from_seq: u64,
    /// [`law_kind`].
    pub kind: u32,
    /// Alignment padding: no value, left out of what tools show.
    #[serde(skip)]
    pub _pad: u32,
    /// Open: coil currents p and n; relay: amplitude, lead, hysteresis,
    /// bias; PD: Kp*, Kd*, t0, bias p (NaN: keep), bias n, bias gain,
    /// reference. In that order.
    pub values: [f64; 7],
    pub calibration_offset_m: f64,
    pub calibration_gain: f64,
}

/// Values of [`TuneLaw::kind`].
pub mod law_kind {
    pub const SAFE: u32 = 0;
    pub const OPEN: u32 = 1;
    pub const RELAY: u32 = 2;
    pub const PD: u32 = 3;
}

impl TuneLaw {
    pub fn new(
        seq: u64,
        from_seq: u64,
        law: &crate::rigs::pushpull::Law,
        cal: &crate::rigs::pushpull::SensorCalibration,
    ) -> TuneLaw {
        use crate::rigs::pushpull::Law;
        let (kind, values) = match *law {
            Law::Safe => (law_kind::SAFE, [0.0; 7]),
            Law::Open { ip, in_ } => (law_kind::OPEN, [ip, in_, 0.0, 0.0, 0.0, 0.0, 0.0]),
            Law::Relay {
                current_a,
                lead_s,
                hysteresis_m,
                bias_a,
            } => (
                law_kind::RELAY,
                [current_a, lead_s, hysteresis_m, bias_a, 0.0, 0.0, 0.0],
            ),
            Law::Pd {
                kp_star,
                kd_star,
                t0_s,
                bias_p_a,
                bias_n_a,
                bias_gain,
                reference_m,
            } => (
                law_kind::PD,
                [
                    kp_star,
                    kd_star,
                    t0_s,
                    bias_p_a.unwrap_or(f64::NAN),
                    bias_n_a,
                    bias_gain,
                    reference_m,
                ],
            ),
        };
        TuneLaw {
            seq,
            from_seq,
            kind,
            _pad: 0,
            values,
            calibration_offset_m: cal.offset_m,
            calibration_gain: cal.gain,
        }
    }

    /// The law and calibration, or why they cannot drive a coil.
    pub fn law(
        &self,
        max_current_a: f64,
    ) -> Result<
        (
            crate::rigs::pushpull::Law,
            crate::rigs::pushpull::SensorCalibration,
        ),
        crate::rigs::pushpull::LawError,
    > {
        use crate::rigs::pushpull::{Law, LawError, SensorCalibration};
        let v = self.values;
        let law = match self.kind {
            law_kind::SAFE => Law::Safe,
            law_kind::OPEN => Law::Open {
                ip: v[0],
                in_: v[1],
            },
            law_kind::RELAY => Law::Relay {
                current_a: v[0],
                lead_s: v[1],
                hysteresis_m: v[2],
                bias_a: v[3],
            },
            law_kind::PD => Law::Pd {
                kp_star: v[0],
                kd_star: v[1],
                t0_s: v[2],
                bias_p_a: (!v[3].is_nan()).then_some(v[3]),
                bias_n_a: v[4],
                bias_gain: v[5],
                reference_m: v[6],
            },
            k => {
                return Err(LawError {
                    what: "law kind",
                    value: k as f64,
                    why: "is unknown",
                })
            }
        };
        law.validate(max_current_a)?;
        let cal = SensorCalibration {
            offset_m: self.calibration_offset_m,
            gain: self.calibration_gain,
        };
        if !cal.offset_m.is_finite() {
            return Err(LawError {
                what: "calibration offset",
                value: cal.offset_m,
                why: "m is not finite",
            });
        }
        if !(cal.gain.is_finite() && cal.gain > 0.0) {
            return Err(LawError {
                what: "calibration gain",
                value: cal.gain,
                why: "must be positive and finite",
            });
        }
        Ok((law, cal))
    }
}

impl Sample for TuneLaw {
    fn seq(&self) -> u64 {
        self.seq
    }
}

/// Push-pull plant → sensor, supervisor: the rotor and both coils at `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::PushPullState")]
#[repr(C)]
pub struct PushPullState {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_publish_ns: u64,
    /// Displacement from the centre, m (towards magnet p positive).
    pub x_m: f64,
    pub velocity_m_s: f64,
    /// Coil currents of magnets p and n, A.
    pub current_p_a: f64,
    pub current_n_a: f64,
    /// External force along the axis, N.
    pub force_n: f64,
    /// The command the amplifiers follow from this tick on (`seq`
    /// `u64::MAX`: none), with the timestamps of its path.
    pub applied_seq: u64,
    pub applied_sensor_sample_ns: u64,
    pub applied_ctrl_publish_ns: u64,
    pub applied_receive_ns: u64,
    /// Non-zero: both coils off (no command, or the watchdog).
    pub safe: u32,
    /// Alignment padding: no value, left out of what tools show.
    #[serde(skip)]
    pub _pad: u32,
}

/// Push-pull sensor → controller, supervisor: the displacement as read.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::PushPullMeasurement")]
#[repr(C)]
pub struct PushPullMeasurement {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_plant_publish_ns: u64,
    pub t_sensor_sample_ns: u64,
    pub x_m: f64,
}

/// Push-pull controller → plant, supervisor: the coil current commands
/// answering measurement `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::PushPullCommand")]
#[repr(C)]
pub struct PushPullCommand {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_sensor_sample_ns: u64,
    pub t_ctrl_receive_ns: u64,
    pub t_ctrl_publish_ns: u64,
    pub current_p_a: f64,
    pub current_n_a: f64,
    /// The bias of magnet p the law holds now, A.
    pub bias_p_a: f64,
    /// The reference the law used, m (NaN: none).
    pub reference_m: f64,
    /// Non-zero: the controller asks for both coils off.
    pub safe: u32,
    /// Alignment padding: no value, left out of what tools show.
    #[serde(skip)]
    pub _pad: u32,
}

impl Sample for PushPullState {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl crate::rigs::StateSample for PushPullState {
    fn t_publish_ns(&self) -> u64 {
        self.t_publish_ns
    }
}

impl Sample for PushPullMeasurement {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl crate::rigs::MeasurementSample for PushPullMeasurement {
    fn t_sample_ns(&self) -> u64 {
        self.t_sensor_sample_ns
    }
}

impl Sample for PushPullCommand {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl crate::rigs::CommandSample for PushPullCommand {
    fn outputs(&self) -> ([f64; crate::rigs::MAX_OUTPUTS], usize) {
        ([self.current_p_a, self.current_n_a, 0.0, 0.0], 2)
    }

    fn with_outputs(self, u: &[f64; crate::rigs::MAX_OUTPUTS]) -> Self {
        Self {
            current_p_a: u[0],
            current_n_a: u[1],
            ..self
        }
    }

    fn is_safe(&self) -> bool {
        self.safe != 0
    }

    fn fault(&self) -> Option<&'static str> {
        if self.safe != 0 {
            return None;
        }
        [
            ("current_p_a", self.current_p_a),
            ("current_n_a", self.current_n_a),
        ]
        .into_iter()
        .find(|(_, v)| !v.is_finite())
        .map(|(name, _)| name)
    }

    fn into_safe(self) -> Self {
        PushPullCommand {
            current_p_a: 0.0,
            current_n_a: 0.0,
            safe: 1,
            ..self
        }
    }
}

crate::sample_layout!(PushPullMeasurement {
    seq: u64,
    t_sim_ns: u64,
    t_plant_publish_ns: u64,
    t_sensor_sample_ns: u64,
    x_m: f64,
});

crate::sample_layout!(PushPullCommand {
    seq: u64,
    t_sim_ns: u64,
    t_sensor_sample_ns: u64,
    t_ctrl_receive_ns: u64,
    t_ctrl_publish_ns: u64,
    current_p_a: f64,
    current_n_a: f64,
    bias_p_a: f64,
    reference_m: f64,
    safe: u32,
    _pad: u32,
});

//! Every sample type that crosses a process boundary, defined once.
//!
//! All are `#[repr(C)]`, fixed size and `Copy`, so iceoryx2 moves them
//! zero-copy. Timestamps are CLOCK_MONOTONIC nanoseconds (`*_ns`, 0 = not
//! taken); `t_sim_ns` is simulated time since the start of the run, the same
//! in real time and in lock-step.

use iceoryx2::prelude::ZeroCopySend;

/// Supervisor → plant (and controller): the inputs for sensor tick `tick`.
///
/// In lock-step one `Drive` per tick gates the plant; in real time the
/// supervisor publishes the newest values at its own rate and every process
/// reads the newest one.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::Drive")]
#[repr(C)]
pub struct Drive {
    pub tick: u64,
    pub t_sim_ns: u64,
    /// Gap reference for the controller, m.
    pub reference_m: f64,
    /// External downward force on the mass, N.
    pub force_n: f64,
    /// Non-zero: every process finishes its current tick and exits.
    pub stop: u32,
    pub _pad: u32,
}

/// The command the plant applied at its last chopper boundary, with the
/// timestamps of its whole path, so that every hop is measurable from the
/// plant's stream alone.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::AppliedCommand")]
#[repr(C)]
pub struct AppliedCommand {
    /// Sequence number of the command (= the measurement it answered); `u64::MAX` when none.
    pub seq: u64,
    pub t_sensor_sample_ns: u64,
    pub t_ctrl_receive_ns: u64,
    pub t_ctrl_publish_ns: u64,
    pub t_plant_receive_ns: u64,
    pub t_apply_ns: u64,
    /// Mean voltage the chopper produces over this period, V.
    pub mean_voltage_v: f64,
    /// Non-zero when the amplifier is in its safe state (no fresh command).
    pub safe: u32,
    pub _pad: u32,
}

/// Plant → sensor and supervisor: the true physical state at `t_sim_ns`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::PlantState")]
#[repr(C)]
pub struct PlantState {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_publish_ns: u64,
    pub gap_m: f64,
    pub velocity_m_s: f64,
    pub current_a: f64,
    /// Coil terminal voltage at this instant, V.
    pub voltage_v: f64,
    /// External force acting now, N.
    pub force_n: f64,
    pub applied: AppliedCommand,
    /// Push-pull rig: coil current of magnet n, A (`current_a` is magnet p's).
    pub current_n_a: f64,
}

/// Sensor → controller and supervisor: what the sensors read.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::Measurement")]
#[repr(C)]
pub struct Measurement {
    pub seq: u64,
    pub t_sim_ns: u64,
    /// `seq` of the plant state this reading was taken from.
    pub state_seq: u64,
    pub t_plant_publish_ns: u64,
    pub t_sensor_sample_ns: u64,
    pub gap_m: f64,
    pub velocity_m_s: f64,
    pub current_a: f64,
}

/// Controller → plant and supervisor: the voltage command.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::Command")]
#[repr(C)]
pub struct Command {
    /// Equal to the `seq` of the measurement it answers.
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_sensor_sample_ns: u64,
    pub t_ctrl_receive_ns: u64,
    pub t_ctrl_publish_ns: u64,
    /// Commanded mean coil voltage, V (before the amplifier's limits).
    pub voltage_v: f64,
    /// The reference the controller used, m.
    pub reference_m: f64,
    /// Non-zero: the controller asks for the safe state (stale input).
    pub safe: u32,
    pub _pad: u32,
    /// Push-pull rig: coil current commands of magnets p and n, A.
    pub current_p_a: f64,
    pub current_n_a: f64,
    /// Push-pull rig: the bias of magnet p the law holds now, A.
    pub bias_p_a: f64,
}

/// Supervisor → control-proc on the push-pull rig: the control law to run
/// from measurement `from_seq` on (see [`maglev::pushpull::Law`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::TuneLaw")]
#[repr(C)]
pub struct TuneLaw {
    pub seq: u64,
    pub from_seq: u64,
    /// [`law_kind`].
    pub kind: u32,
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
        law: &maglev::pushpull::Law,
        cal: &maglev::pushpull::SensorCalibration,
    ) -> TuneLaw {
        use maglev::pushpull::Law;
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
        (maglev::pushpull::Law, maglev::pushpull::SensorCalibration),
        maglev::pushpull::LawError,
    > {
        use maglev::pushpull::{Law, LawError, SensorCalibration};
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

/// Bearing plant → sensor, supervisor: the rotor's state at `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::BearingState")]
#[repr(C)]
pub struct BearingState {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_publish_ns: u64,
    /// Gap deviations g'_l1, g'_r1, g'_l3, g'_r3, m.
    pub gaps_m: [f64; 4],
    /// Current deviations of the same coils, A.
    pub current_deviations_a: [f64; 4],
    /// Voltage deviations applied from this tick on, V.
    pub applied_v: [f64; 4],
    /// Impacts on the retainer bearings so far.
    pub touchdowns: u64,
    /// The command applied from this tick on: its `seq` (`u64::MAX`: none
    /// yet, or the watchdog's zero deviation), and when its measurement was
    /// taken and it was published. In lock-step the answer to `seq - 1`;
    /// in real time the newest that arrived, which is that answer when the
    /// loop kept its deadline.
    pub applied_seq: u64,
    pub applied_sensor_sample_ns: u64,
    pub applied_ctrl_publish_ns: u64,
    /// Deadlines the plant swallowed in host stalls so far (real time;
    /// the rig's time stood still through them).
    pub frozen_ticks: u64,
}

/// Bearing sensor → controller, supervisor: the four gaps as read.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::BearingMeasurement")]
#[repr(C)]
pub struct BearingMeasurement {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_sensor_sample_ns: u64,
    pub gaps_m: [f64; 4],
}

/// Bearing controller → plant, supervisor: the four voltage deviations
/// answering measurement `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::BearingCommand")]
#[repr(C)]
pub struct BearingCommand {
    pub seq: u64,
    pub t_sensor_sample_ns: u64,
    pub t_ctrl_publish_ns: u64,
    pub voltages_v: [f64; 4],
}

/// How a loop is woken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
#[repr(u32)]
pub enum Trigger {
    /// Its own absolute-deadline timer.
    Timer = 1,
    /// The notification of the sample it answers.
    Event = 2,
    /// Polling for new samples without sleeping.
    Busy = 3,
}

impl Trigger {
    pub fn from_u32(v: u32) -> Option<Trigger> {
        match v {
            1 => Some(Trigger::Timer),
            2 => Some(Trigger::Event),
            3 => Some(Trigger::Busy),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Trigger::Timer => "timer",
            Trigger::Event => "event",
            Trigger::Busy => "busy",
        }
    }
}

/// Bits of [`LoopStats::rt`]: what the real-time setup achieved.
pub mod rt_bits {
    pub const FIFO: u32 = 1;
    pub const PINNED: u32 = 2;
    pub const LOCKED: u32 = 4;
}

/// One loop's cumulative statistics since its start, published a few
/// times a second (never per tick).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("maglev::LoopStats")]
#[repr(C)]
pub struct LoopStats {
    /// How many times this loop has published its statistics.
    pub seq: u64,
    /// [`Trigger`] as u32.
    pub trigger: u32,
    /// [`rt_bits`] of what the real-time setup achieved.
    pub rt: u32,
    /// Timer loops: actual minus scheduled wake-up; event and busy loops:
    /// wake-up minus the sample's publication. Misses: deadlines skipped.
    pub wakeup: crate::stats::LatencyHistogram,
    /// The loop body, from wake-up to the end of its work. Misses: bodies
    /// that ended after the next deadline (timer) or answered later than
    /// one sensor period after the sample (event, busy).
    pub compute: crate::stats::LatencyHistogram,
}

impl LoopStats {
    pub const fn new(trigger: Trigger) -> LoopStats {
        LoopStats {
            seq: 0,
            trigger: trigger as u32,
            rt: 0,
            wakeup: crate::stats::LatencyHistogram::new(),
            compute: crate::stats::LatencyHistogram::new(),
        }
    }
}

/// One child as the supervisor sees it, for monitors.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::ProcInfo")]
#[repr(C)]
pub struct ProcInfo {
    pub pid: u32,
    /// [`proc_state`].
    pub state: u32,
    pub restarts: u32,
    /// CPU use since the last telemetry sample, percent of one core.
    pub cpu_percent: f32,
}

/// Values of [`ProcInfo::state`].
pub mod proc_state {
    pub const RUNNING: u32 = 0;
    pub const RESTARTING: u32 = 1;
    pub const EXITED: u32 = 2;
    pub const NAMES: [&str; 3] = ["running", "restarting", "exited"];
}

/// A latency statistic in brief, for monitors.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::LatencyBrief")]
#[repr(C)]
pub struct LatencyBrief {
    pub count: u64,
    pub misses: u64,
    pub p50_us: f32,
    pub p99_us: f32,
    pub max_us: f32,
    pub _pad: u32,
}

/// The names of [`Telemetry::latency`], in order.
pub const TELEMETRY_LATENCY: [&str; 5] = [
    "loops.plant.wakeup",
    "loops.sensor.wakeup",
    "loops.control.wakeup",
    "hops.sensor_to_controller",
    "hops.sensor_to_actuator",
];

/// Supervisor → monitors and recorders, decimated (100 Hz): the newest tick
/// it has joined, the process table and the latest latency summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("maglev::Telemetry")]
#[repr(C)]
pub struct Telemetry {
    pub seq: u64,
    /// Run time of the row, s.
    pub t_s: f64,
    pub gap_m: f64,
    pub velocity_m_s: f64,
    pub current_a: f64,
    pub voltage_v: f64,
    pub reference_m: f64,
    pub force_n: f64,
    pub gap_meas_m: f64,
    pub velocity_meas_m_s: f64,
    pub current_meas_a: f64,
    pub command_v: f64,
    pub amp_mean_v: f64,
    pub amp_safe: u32,
    /// [`proc_state`] of the run: 0 running, 2 stopping.
    pub run_state: u32,
    /// plant-proc, sensor-proc, control-proc.
    pub procs: [ProcInfo; 3],
    /// See [`TELEMETRY_LATENCY`].
    pub latency: [LatencyBrief; 5],
}

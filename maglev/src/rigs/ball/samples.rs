//! The ball's samples.

use crate::rigs::{Sample, ZeroCopySend};

/// Ball plant → sensors, supervisor: the ball and the coil at `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::BallState")]
#[repr(C)]
pub struct BallState {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_publish_ns: u64,
    /// Distance below the magnet, m.
    pub gap_m: f64,
    /// Downward positive, m/s.
    pub velocity_m_s: f64,
    pub current_a: f64,
    /// The coil voltage the amplifier gives from this tick on, V.
    pub voltage_v: f64,
    /// Downward external force, N.
    pub force_n: f64,
    /// The command the amplifier follows from this tick on (`u64::MAX`:
    /// none), with the timestamps of its path.
    pub applied_seq: u64,
    pub applied_sensor_sample_ns: u64,
    pub applied_ctrl_publish_ns: u64,
    pub applied_receive_ns: u64,
    /// Non-zero: the amplifier is off (no command, or the watchdog).
    pub safe: u32,
    /// Alignment padding: no value, left out of what tools show.
    #[serde(skip)]
    pub _pad: u32,
}

/// Ball sensors → controller, supervisor: the gap and the current as read.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::BallMeasurement")]
#[repr(C)]
pub struct BallMeasurement {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_plant_publish_ns: u64,
    pub t_sensor_sample_ns: u64,
    pub gap_m: f64,
    pub current_a: f64,
}

/// Ball controller → plant, supervisor: the coil voltage answering
/// measurement `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::BallCommand")]
#[repr(C)]
pub struct BallCommand {
    pub seq: u64,
    pub t_sim_ns: u64,
    pub t_sensor_sample_ns: u64,
    pub t_ctrl_receive_ns: u64,
    pub t_ctrl_publish_ns: u64,
    pub voltage_v: f64,
    /// The reference the law used, m (NaN: none).
    pub reference_m: f64,
    /// Non-zero: the controller asks for the amplifier off.
    pub safe: u32,
    /// Alignment padding: no value, left out of what tools show.
    #[serde(skip)]
    pub _pad: u32,
}

impl Sample for BallState {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl crate::rigs::StateSample for BallState {
    fn t_publish_ns(&self) -> u64 {
        self.t_publish_ns
    }
}

impl Sample for BallMeasurement {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl crate::rigs::MeasurementSample for BallMeasurement {
    fn t_sample_ns(&self) -> u64 {
        self.t_sensor_sample_ns
    }
}

impl Sample for BallCommand {
    fn seq(&self) -> u64 {
        self.seq
    }
}

crate::rigs::voltage_command_sample!(BallCommand);

crate::sample_layout!(BallMeasurement {
    seq: u64,
    t_sim_ns: u64,
    t_plant_publish_ns: u64,
    t_sensor_sample_ns: u64,
    gap_m: f64,
    current_a: f64,
});

crate::sample_layout!(BallCommand {
    seq: u64,
    t_sim_ns: u64,
    t_sensor_sample_ns: u64,
    t_ctrl_receive_ns: u64,
    t_ctrl_publish_ns: u64,
    voltage_v: f64,
    reference_m: f64,
    safe: u32,
    _pad: u32,
});

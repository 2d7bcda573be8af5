//! The suspension's samples: the mass, its coil and the chopper.

use crate::rigs::{MeasurementSample, Sample, StateSample, ZeroCopySend};

/// The command the plant applied at its last chopper boundary, with the
/// timestamps of its whole path, so that every hop is measurable from the
/// plant's stream alone.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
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
    /// Alignment padding: no value, left out of what tools show.
    #[serde(skip)]
    pub _pad: u32,
}

/// Plant → sensor and supervisor: the true physical state at `t_sim_ns`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::SuspensionState")]
#[repr(C)]
pub struct SuspensionState {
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
}

/// Sensor → controller and supervisor: what the sensors read.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::SuspensionMeasurement")]
#[repr(C)]
pub struct SuspensionMeasurement {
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
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::SuspensionCommand")]
#[repr(C)]
pub struct SuspensionCommand {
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
    /// Alignment padding: no value, left out of what tools show.
    #[serde(skip)]
    pub _pad: u32,
}

impl Sample for SuspensionState {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl StateSample for SuspensionState {
    fn t_publish_ns(&self) -> u64 {
        self.t_publish_ns
    }
}

impl Sample for SuspensionMeasurement {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl MeasurementSample for SuspensionMeasurement {
    fn t_sample_ns(&self) -> u64 {
        self.t_sensor_sample_ns
    }
}

impl Sample for SuspensionCommand {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl SuspensionCommand {
    /// The answer to `m`, carrying its numbering and stamps and the
    /// drive's reference: `voltage_v`, or the safe state.
    pub fn answer(
        m: &SuspensionMeasurement,
        drive: &crate::rigs::Drive,
        t_receive_ns: u64,
        t_publish_ns: u64,
        voltage_v: f64,
        safe: bool,
    ) -> SuspensionCommand {
        SuspensionCommand {
            seq: m.seq,
            t_sim_ns: m.t_sim_ns,
            t_sensor_sample_ns: m.t_sensor_sample_ns,
            t_ctrl_receive_ns: t_receive_ns,
            t_ctrl_publish_ns: t_publish_ns,
            voltage_v,
            reference_m: drive.reference_m,
            safe: u32::from(safe),
            _pad: 0,
        }
    }

    /// The safe state, asked for with no measurement to answer (stale
    /// input), numbered `seq`.
    pub fn stale(seq: u64, now_ns: u64) -> SuspensionCommand {
        SuspensionCommand {
            seq,
            t_ctrl_receive_ns: now_ns,
            t_ctrl_publish_ns: now_ns,
            voltage_v: 0.0,
            reference_m: f64::NAN,
            safe: 1,
            ..SuspensionCommand::default()
        }
    }
}

crate::rigs::voltage_command_sample!(SuspensionCommand);

crate::sample_layout!(SuspensionMeasurement {
    seq: u64,
    t_sim_ns: u64,
    state_seq: u64,
    t_plant_publish_ns: u64,
    t_sensor_sample_ns: u64,
    gap_m: f64,
    velocity_m_s: f64,
    current_a: f64,
});

crate::sample_layout!(SuspensionCommand {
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

//! The bearing's samples: four gaps, four currents, four voltages.

use crate::rigs::{MeasurementSample, Sample, StateSample, ZeroCopySend};

/// Bearing plant → sensor, supervisor: the rotor's state at `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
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
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::BearingMeasurement")]
#[repr(C)]
pub struct BearingMeasurement {
    pub seq: u64,
    pub t_sim_ns: u64,
    /// When the state it read was published.
    pub t_plant_publish_ns: u64,
    pub t_sensor_sample_ns: u64,
    pub gaps_m: [f64; 4],
}

/// Bearing controller → plant, supervisor: the four voltage deviations
/// answering measurement `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::BearingCommand")]
#[repr(C)]
pub struct BearingCommand {
    pub seq: u64,
    pub t_sensor_sample_ns: u64,
    pub t_ctrl_receive_ns: u64,
    pub t_ctrl_publish_ns: u64,
    pub voltages_v: [f64; 4],
}

impl Sample for BearingState {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl StateSample for BearingState {
    fn t_publish_ns(&self) -> u64 {
        self.t_publish_ns
    }
}

impl Sample for BearingMeasurement {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl MeasurementSample for BearingMeasurement {
    fn t_sample_ns(&self) -> u64 {
        self.t_sensor_sample_ns
    }
}

impl Sample for BearingCommand {
    fn seq(&self) -> u64 {
        self.seq
    }
}

/// The bearing's amplifiers have no safe flag: their safe state is no
/// voltage, as when the watchdog drops a stale command.
impl crate::rigs::CommandSample for BearingCommand {
    fn outputs(&self) -> ([f64; crate::rigs::MAX_OUTPUTS], usize) {
        (self.voltages_v, 4)
    }

    fn with_outputs(self, u: &[f64; crate::rigs::MAX_OUTPUTS]) -> Self {
        Self {
            voltages_v: *u,
            ..self
        }
    }

    fn is_safe(&self) -> bool {
        false
    }

    fn fault(&self) -> Option<&'static str> {
        self.voltages_v
            .iter()
            .any(|v| !v.is_finite())
            .then_some("voltages_v")
    }

    fn into_safe(self) -> Self {
        BearingCommand {
            voltages_v: [0.0; 4],
            ..self
        }
    }
}

crate::sample_layout!(BearingMeasurement {
    seq: u64,
    t_sim_ns: u64,
    t_plant_publish_ns: u64,
    t_sensor_sample_ns: u64,
    gaps_m: [f64; 4],
});

crate::sample_layout!(BearingCommand {
    seq: u64,
    t_sensor_sample_ns: u64,
    t_ctrl_receive_ns: u64,
    t_ctrl_publish_ns: u64,
    voltages_v: [f64; 4],
});

//! Rig 1, the DC electromagnet suspension, as the runtime runs it: its
//! samples and the plant, sensor and controller steps of one tick.

use super::control::{ControlOutput, SuspensionController};
use super::sensors::{SensorSuite, Truth};
use super::sim::SuspensionSim;
use super::SuspensionRig;
use super::{AppliedCommand, SuspensionCommand, SuspensionMeasurement, SuspensionState};
use crate::rig::{RealtimeSection, RigKind, SupervisionSection};
use crate::rigs::{
    value, Applied, Channel, Chart, CommandStamps, ControllerChoice, Drive, MeasurementStamps,
    PlantTick, Rig, RigLimits, RigRecording, RigSamples, RigScoring, SensorClock, StateNumbering,
    Topics, Tracking,
};

/// Phase of the sensors' deadlines after the plant's, so that they read
/// the state the plant published at the same tick.
pub const SENSOR_PHASE_NS: u64 = 50_000;

impl RigSamples for SuspensionRig {
    const KIND: RigKind = RigKind::Suspension;

    const TOPICS: Topics = Topics {
        state: "suspension/state",
        measurement: "suspension/measurement",
        command: "suspension/command",
        param: None,
    };

    const SENSOR_CLOCK: SensorClock = SensorClock::Timer {
        phase_ns: SENSOR_PHASE_NS,
    };

    const STATE_NUMBERING: StateNumbering = StateNumbering::WallClock;
    type State = SuspensionState;
    type Measurement = SuspensionMeasurement;
    type Command = SuspensionCommand;
    type Param = crate::rigs::NoParam;
}

impl RigRecording for SuspensionRig {
    const COLUMNS: &'static [&'static str] = &[
        "t_s",
        "gap_m",
        "velocity_m_s",
        "current_a",
        "voltage_v",
        "reference_m",
        "force_n",
        "gap_meas_m",
        "velocity_meas_m_s",
        "current_meas_a",
        "command_v",
        "amp_mean_v",
        "amp_safe",
    ];

    const FLAGS: &'static [&'static str] = &["amp_safe"];
    const SAFE_FLAG: Option<&'static str> = Some("amp_safe");

    const CHARTS: &'static [Chart] = &[
        Chart {
            traces: &[("gap_m", "gap"), ("reference_m", "reference")],
            scale: 1e3,
            unit: "mm",
            decimals: 3,
        },
        Chart {
            traces: &[("current_a", "current")],
            scale: 1.0,
            unit: "A",
            decimals: 3,
        },
        Chart {
            traces: &[("amp_mean_v", "coil (mean)"), ("command_v", "command")],
            scale: 1.0,
            unit: "V",
            decimals: 2,
        },
    ];

    const CHANNELS: &'static [Channel] = &[
        Channel {
            topic: "state",
            columns: &[
                "gap_m",
                "velocity_m_s",
                "current_a",
                "voltage_v",
                "amp_mean_v",
                "amp_safe",
            ],
        },
        Channel {
            topic: "measurement",
            columns: &["gap_meas_m", "velocity_meas_m_s", "current_meas_a"],
        },
        Channel {
            topic: "command",
            columns: &["command_v"],
        },
        Channel {
            topic: "drive",
            columns: &["reference_m", "force_n"],
        },
    ];

    fn row(
        &self,
        t_s: f64,
        s: &SuspensionState,
        m: Option<&SuspensionMeasurement>,
        c: Option<&SuspensionCommand>,
        out: &mut [f64],
    ) {
        let nan = f64::NAN;
        let values = [
            t_s,
            s.gap_m,
            s.velocity_m_s,
            s.current_a,
            s.voltage_v,
            c.map_or(nan, |c| c.reference_m),
            s.force_n,
            m.map_or(nan, |m| m.gap_m),
            m.map_or(nan, |m| m.velocity_m_s),
            m.map_or(nan, |m| m.current_a),
            c.map_or(nan, |c| c.voltage_v),
            s.applied.mean_voltage_v,
            f64::from(s.applied.safe),
        ];
        out[..values.len()].copy_from_slice(&values);
    }

    fn applied(s: &SuspensionState) -> Applied {
        let a = &s.applied;
        Applied {
            seq: (a.safe == 0 && a.seq != u64::MAX).then_some(a.seq),
            t_sensor_sample_ns: a.t_sensor_sample_ns,
            t_ctrl_publish_ns: a.t_ctrl_publish_ns,
            t_plant_receive_ns: a.t_plant_receive_ns,
            t_apply_ns: a.t_apply_ns,
        }
    }

    fn measurement_stamps(m: &SuspensionMeasurement) -> MeasurementStamps {
        MeasurementStamps {
            t_state_publish_ns: m.t_plant_publish_ns,
            t_sample_ns: m.t_sensor_sample_ns,
        }
    }

    fn command_stamps(c: &SuspensionCommand) -> CommandStamps {
        CommandStamps {
            t_sample_ns: c.t_sensor_sample_ns,
            t_receive_ns: c.t_ctrl_receive_ns,
            t_publish_ns: c.t_ctrl_publish_ns,
        }
    }
}

impl RigScoring for SuspensionRig {
    /// The gap against its reference; on the support or at the magnet
    /// face (the plant stops the mass exactly there) is contact.
    fn tracking(&self, s: &SuspensionState, c: &SuspensionCommand) -> Tracking {
        self.track(s.gap_m, c.reference_m)
    }

    /// 5 % of the nominal gap: 0.3 mm of 6 mm.
    fn recovery_band_m(&self) -> f64 {
        0.05 * self.magnet.nominal_gap_m
    }

    fn row_tracking(&self, row: &[f64]) -> Tracking {
        self.track(
            value::<Self>(row, "gap_m"),
            value::<Self>(row, "reference_m"),
        )
    }
}

impl RigLimits for SuspensionRig {
    /// Between the magnet face and the support.
    fn reference_range(&self) -> Option<(f64, f64)> {
        Some((self.mechanics.min_gap_m, self.mechanics.rest_gap_m))
    }

    /// Ten times the weight is far beyond anything the magnet holds.
    fn force_limit(&self) -> Option<f64> {
        Some(10.0 * self.magnet.mass_kg * self.magnet.gravity_m_s2)
    }
}

impl Rig for SuspensionRig {
    type Plant = SuspensionPlant;
    type Sensors = SuspensionSensors;
    type Controller = SuspensionControl;

    fn period_ns(&self) -> u64 {
        self.sensor_period_ns()
    }

    fn period_s(&self) -> f64 {
        self.sensor_period_s()
    }

    fn amplifier_period_s(&self) -> Option<f64> {
        Some(self.amplifier.period_s)
    }

    fn name(&self) -> &str {
        &self.rig.name
    }

    fn supervision(&self) -> SupervisionSection {
        self.supervision.clone()
    }

    fn realtime(&self) -> Option<RealtimeSection> {
        self.realtime.clone()
    }

    /// The chopper's own watchdog (`amplifier.watchdog_periods`) is part of
    /// the physics.
    fn watchdog_ticks(&self) -> Option<u64> {
        None
    }

    /// Hold the rig's nominal gap, never 0 m.
    fn initial_drive(&self) -> Drive {
        Drive {
            reference_m: self.magnet.nominal_gap_m,
            ..Drive::default()
        }
    }

    fn plant(&self) -> SuspensionPlant {
        SuspensionPlant {
            sim: SuspensionSim::new(self),
            newest: None,
            newest_received_ns: 0,
            applied: AppliedCommand {
                seq: u64::MAX,
                safe: 1,
                ..AppliedCommand::default()
            },
            period_ns: self.sensor_period_ns(),
        }
    }

    fn sensors(&self, seed: Option<u64>) -> SuspensionSensors {
        SuspensionSensors {
            suite: SensorSuite::new(self, seed.unwrap_or(self.sensors.seed)),
            period_s: self.sensor_period_s(),
            period_ns: self.sensor_period_ns(),
        }
    }

    fn controller(&self, choice: &ControllerChoice) -> anyhow::Result<SuspensionControl> {
        let ctrl = match &choice.file {
            Some(path) => SuspensionController::from_file(self, path)?,
            None => SuspensionController::from_rig(self),
        };
        Ok(SuspensionControl {
            ctrl,
            out: ControlOutput {
                voltage: 0.0,
                safe: true,
                computed: false,
            },
        })
    }
}

/// The magnet, the mass and the chopper.
#[derive(Debug, Clone)]
pub struct SuspensionPlant {
    pub sim: SuspensionSim,
    newest: Option<SuspensionCommand>,
    newest_received_ns: u64,
    applied: AppliedCommand,
    period_ns: u64,
}

impl SuspensionRig {
    fn track(&self, gap_m: f64, reference_m: f64) -> Tracking {
        let m = &self.mechanics;
        Tracking {
            position_m: gap_m,
            reference_m,
            contact: gap_m >= m.rest_gap_m || gap_m <= m.min_gap_m,
            face: gap_m <= m.min_gap_m,
        }
    }
}

impl crate::rigs::Plant<SuspensionRig> for SuspensionPlant {
    fn receive(&mut self, c: &SuspensionCommand, now_ns: u64) {
        self.newest = Some(*c);
        self.newest_received_ns = now_ns;
        self.sim.receive(c.voltage_v, c.safe != 0);
    }

    fn expire(&mut self) {}

    /// Latches at a chopper boundary and publishes the state.
    fn state(&mut self, seq: u64, _t: &PlantTick, drive: &Drive, now_ns: u64) -> SuspensionState {
        if let Some(period) = self.sim.latch() {
            self.applied = match (period.safe, self.newest) {
                (false, Some(c)) => AppliedCommand {
                    seq: c.seq,
                    t_sensor_sample_ns: c.t_sensor_sample_ns,
                    t_ctrl_receive_ns: c.t_ctrl_receive_ns,
                    t_ctrl_publish_ns: c.t_ctrl_publish_ns,
                    t_plant_receive_ns: self.newest_received_ns,
                    t_apply_ns: now_ns,
                    mean_voltage_v: period.mean,
                    safe: 0,
                    _pad: 0,
                },
                _ => AppliedCommand {
                    seq: u64::MAX,
                    t_apply_ns: now_ns,
                    safe: 1,
                    ..AppliedCommand::default()
                },
            };
        }
        let s = self.sim.state();
        SuspensionState {
            seq,
            t_sim_ns: seq * self.period_ns,
            t_publish_ns: now_ns,
            gap_m: s.x,
            velocity_m_s: s.v,
            current_a: s.i,
            voltage_v: self.sim.voltage_now(),
            force_n: drive.force_n,
            applied: self.applied,
        }
    }

    fn advance(&mut self, drive: &Drive) {
        self.sim.advance(drive.force_n);
    }

    fn reads_command_at(&self, k: u64) -> bool {
        self.sim.latches_at(k)
    }
}

/// Differential transformer, velocity coil, current shunt.
#[derive(Debug, Clone)]
pub struct SuspensionSensors {
    pub suite: SensorSuite,
    period_s: f64,
    period_ns: u64,
}

impl crate::rigs::Sensors<SuspensionRig> for SuspensionSensors {
    fn measure(&mut self, seq: u64, s: &SuspensionState, now_ns: u64) -> SuspensionMeasurement {
        let truth = Truth {
            gap: s.gap_m,
            velocity: s.velocity_m_s,
            current: s.current_a,
        };
        let r = self.suite.sample(&truth, seq as f64 * self.period_s);
        SuspensionMeasurement {
            seq,
            t_sim_ns: seq * self.period_ns,
            state_seq: s.seq,
            t_plant_publish_ns: s.t_publish_ns,
            t_sensor_sample_ns: now_ns,
            gap_m: r.gap,
            velocity_m_s: r.velocity,
            current_a: r.current,
        }
    }
}

/// The state feedback of eq. (10) on every n-th measurement.
#[derive(Debug, Clone)]
pub struct SuspensionControl {
    pub ctrl: SuspensionController,
    out: ControlOutput,
}

impl crate::rigs::Controller<SuspensionRig> for SuspensionControl {
    fn step(&mut self, m: &SuspensionMeasurement, drive: &Drive) {
        self.out = self.ctrl.on_measurement(
            m.seq,
            m.gap_m,
            m.velocity_m_s,
            m.current_a,
            drive.reference_m,
        );
    }

    fn command(
        &self,
        m: &SuspensionMeasurement,
        drive: &Drive,
        t_receive_ns: u64,
        t_publish_ns: u64,
    ) -> SuspensionCommand {
        SuspensionCommand::answer(
            m,
            drive,
            t_receive_ns,
            t_publish_ns,
            self.out.voltage,
            self.out.safe,
        )
    }

    fn stale(&mut self, seq: u64, now_ns: u64) -> SuspensionCommand {
        SuspensionCommand::stale(seq, now_ns)
    }
}

impl crate::rigs::interface::RigInterface for SuspensionRig {
    /// The three sensors and the chopper's mean voltage, around the
    /// design's equilibrium at the nominal gap (I0, E0 of eq. 4).
    fn controller_interface(&self) -> crate::rigs::interface::ControllerInterface {
        use crate::rigs::interface::{ControllerInterface, Signal};
        let base = crate::rigs::suspension::model::Design::from_rig(self).base;
        let s = &self.sensors;
        let gap = |name, what| Signal {
            name,
            unit: "m",
            what,
            min: 0.0,
            max: s.displacement.range_m,
            operating: self.magnet.nominal_gap_m,
        };
        ControllerInterface {
            rig: self.rig.name.clone(),
            kind: RigKind::Suspension.as_str(),
            rate_hz: self.controller.rate_hz,
            operating_point: format!(
                "the mass held at the nominal gap {} m by I0 = {:.4} A, E0 = {:.4} V (eq. 4)",
                self.magnet.nominal_gap_m, base.i0, base.e0
            ),
            measurements: vec![
                gap("gap_meas_m", "the gap, by the differential transformer"),
                Signal {
                    name: "velocity_meas_m_s",
                    unit: "m/s",
                    what: "the gap's rate, by the velocity coil (positive: opening)",
                    min: -s.velocity.range_m_s,
                    max: s.velocity.range_m_s,
                    operating: 0.0,
                },
                Signal {
                    name: "current_meas_a",
                    unit: "A",
                    what: "the coil current, by the shunt",
                    min: 0.0,
                    max: s.current.range_a,
                    operating: base.i0,
                },
            ],
            commands: vec![Signal {
                name: "command_v",
                unit: "V",
                what: "the chopper's mean output voltage over its next period",
                min: self.amplifier.min_output_v,
                max: self.amplifier.max_output_v,
                operating: base.e0,
            }],
            reference: Some(gap("reference_m", "the gap to hold")).map(|r| Signal {
                min: self.mechanics.min_gap_m,
                max: self.mechanics.rest_gap_m,
                ..r
            }),
            plant: self.linear_plant(),
            also_checked_at: Vec::new(),
        }
    }
}

impl SuspensionRig {
    /// Eq. (3) linearised at the nominal gap X0 and I0, read by sensors of
    /// the rig file's gains: with `k = L0 X0` and `L = L00 + L0`,
    /// `dv/dt = k I0²/(M X0³) x − k I0/(M X0²) i` and
    /// `di/dt = (k I0/(X0² L) v − R i + e)/L` (the back-EMF term of eq. 3).
    pub fn linear_plant(&self) -> crate::rigs::interface::LinearPlant {
        use nalgebra::DMatrix;
        let m = crate::rigs::suspension::model::Magnet::from_rig(self);
        let i0 = m.base().i0;
        let k = m.l0 * m.x0;
        let l = m.inductance(m.x0);
        let a = DMatrix::from_row_slice(
            3,
            3,
            &[
                0.0,
                1.0,
                0.0,
                k * i0 * i0 / (m.mass * m.x0.powi(3)),
                0.0,
                -k * i0 / (m.mass * m.x0 * m.x0),
                0.0,
                k * i0 / (m.x0 * m.x0 * l),
                -m.r / l,
            ],
        );
        let b = DMatrix::from_column_slice(3, 1, &[0.0, 0.0, 1.0 / l]);
        let s = &self.sensors;
        let c = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&[
            s.displacement.gain,
            s.velocity.gain,
            s.current.gain,
        ]));
        crate::rigs::interface::LinearPlant::new(
            vec!["gap (m)", "velocity (m/s)", "current (A)"],
            &a,
            &b,
            &c,
            "the chopper's 500 Hz switching (its mean voltage is the input), the sensors' \
             filters, noise and ADCs, and the stops",
        )
    }
}

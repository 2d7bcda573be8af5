//! Rig 4, the levitated ball, as the runtime runs it: the plant with its
//! amplifier, the sensors, and the tutorial's observer-based state
//! feedback, stepped on every measurement.

use super::{BallCommand, BallDesign, BallMeasurement, BallRig, BallSensors, BallSim, BallState};
use crate::rig::{RealtimeSection, RigKind, SupervisionSection};
use crate::rigs::{
    value, Applied, Channel, Chart, CommandStamps, ControllerChoice, Drive, MeasurementStamps,
    NoParam, PlantTick, Rig, RigLimits, RigRecording, RigSamples, RigScoring, SensorClock,
    StateNumbering, Topics, Tracking,
};
use nalgebra::Vector3;

/// No fresh command for this many ticks (10 ms) and the amplifier goes
/// off: a tenth of the loop's time constant (poles at 20 rad/s), and
/// longer than the host's usual stalls here.
pub const WATCHDOG_TICKS: u64 = 10;

/// Phase of the sensors' deadlines after the plant's.
pub const SENSOR_PHASE_NS: u64 = 50_000;

impl RigSamples for BallRig {
    const KIND: RigKind = RigKind::Ball;

    const TOPICS: Topics = Topics {
        state: "ball/state",
        measurement: "ball/measurement",
        command: "ball/command",
        param: None,
    };

    const SENSOR_CLOCK: SensorClock = SensorClock::Timer {
        phase_ns: SENSOR_PHASE_NS,
    };

    const STATE_NUMBERING: StateNumbering = StateNumbering::WallClock;
    type State = BallState;
    type Measurement = BallMeasurement;
    type Command = BallCommand;
    type Param = NoParam;
}

impl RigRecording for BallRig {
    const COLUMNS: &'static [&'static str] = &[
        "t_s",
        "gap_m",
        "velocity_m_s",
        "current_a",
        "voltage_v",
        "force_n",
        "gap_meas_m",
        "current_meas_a",
        "command_v",
        "reference_m",
        "amp_safe",
    ];

    const FLAGS: &'static [&'static str] = &["amp_safe"];
    const SAFE_FLAG: Option<&'static str> = Some("amp_safe");

    const CHARTS: &'static [Chart] = &[
        Chart {
            traces: &[
                ("gap_m", "gap"),
                ("gap_meas_m", "gap (sensor)"),
                ("reference_m", "reference"),
            ],
            scale: 1e3,
            unit: "mm",
            decimals: 3,
        },
        Chart {
            traces: &[("current_a", "coil"), ("current_meas_a", "coil (sensor)")],
            scale: 1.0,
            unit: "A",
            decimals: 3,
        },
        Chart {
            traces: &[("command_v", "command"), ("voltage_v", "coil")],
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
                "amp_safe",
            ],
        },
        Channel {
            topic: "measurement",
            columns: &["gap_meas_m", "current_meas_a"],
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
        s: &BallState,
        m: Option<&BallMeasurement>,
        c: Option<&BallCommand>,
        out: &mut [f64],
    ) {
        let nan = f64::NAN;
        let values = [
            t_s,
            s.gap_m,
            s.velocity_m_s,
            s.current_a,
            s.voltage_v,
            s.force_n,
            m.map_or(nan, |m| m.gap_m),
            m.map_or(nan, |m| m.current_a),
            c.map_or(nan, |c| c.voltage_v),
            c.map_or(nan, |c| c.reference_m),
            f64::from(s.safe),
        ];
        out[..values.len()].copy_from_slice(&values);
    }

    fn applied(s: &BallState) -> Applied {
        Applied {
            seq: (s.safe == 0 && s.applied_seq != u64::MAX).then_some(s.applied_seq),
            t_sensor_sample_ns: s.applied_sensor_sample_ns,
            t_ctrl_publish_ns: s.applied_ctrl_publish_ns,
            t_plant_receive_ns: s.applied_receive_ns,
            t_apply_ns: s.t_publish_ns,
        }
    }

    fn measurement_stamps(m: &BallMeasurement) -> MeasurementStamps {
        MeasurementStamps {
            t_state_publish_ns: m.t_plant_publish_ns,
            t_sample_ns: m.t_sensor_sample_ns,
        }
    }

    fn command_stamps(c: &BallCommand) -> CommandStamps {
        CommandStamps {
            t_sample_ns: c.t_sensor_sample_ns,
            t_receive_ns: c.t_ctrl_receive_ns,
            t_publish_ns: c.t_ctrl_publish_ns,
        }
    }
}

impl RigScoring for BallRig {
    fn tracking(&self, s: &BallState, c: &BallCommand) -> Tracking {
        self.track(s.gap_m, c.reference_m)
    }

    fn row_tracking(&self, row: &[f64]) -> Tracking {
        self.track(
            value::<Self>(row, "gap_m"),
            value::<Self>(row, "reference_m"),
        )
    }

    /// A tenth of a millimetre, a twentieth of the way to the support.
    fn recovery_band_m(&self) -> f64 {
        1e-4
    }
}

impl RigLimits for BallRig {
    /// Between the magnet's face and the support.
    fn reference_range(&self) -> Option<(f64, f64)> {
        Some((self.ball.magnet_stop_m, self.ball.support_m))
    }

    /// Ten times the weight is far beyond anything the magnet holds.
    fn force_limit(&self) -> Option<f64> {
        Some(10.0 * self.ball.mass_kg * self.ball.gravity_m_s2)
    }
}

impl Rig for BallRig {
    type Plant = BallPlant;
    type Sensors = BallSensorsProc;
    type Controller = BallControl;

    fn period_ns(&self) -> u64 {
        (self.tick_s() * 1e9).round() as u64
    }

    fn period_s(&self) -> f64 {
        self.tick_s()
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

    fn watchdog_ticks(&self) -> Option<u64> {
        Some(WATCHDOG_TICKS)
    }

    fn initial_drive(&self) -> Drive {
        Drive {
            reference_m: self.ball.nominal_gap_m,
            ..Drive::default()
        }
    }

    fn plant(&self) -> BallPlant {
        BallPlant {
            sim: BallSim::new(self),
            newest: None,
            received_ns: 0,
            period_ns: self.period_ns(),
        }
    }

    fn sensors(&self, seed: Option<u64>) -> BallSensorsProc {
        BallSensorsProc {
            sensors: BallSensors::new(self, seed),
            period_ns: self.period_ns(),
        }
    }

    /// The tutorial's design for this rig file, the same design with the
    /// poles of a `[law]` file, or a linear controller from a file.
    fn controller(&self, choice: &ControllerChoice) -> anyhow::Result<BallControl> {
        use crate::rigs::controller_file::{self, RigFile};
        use crate::rigs::interface::RigInterface;
        let max_v = self.amplifier.max_output_v;
        let Some(path) = &choice.file else {
            return Ok(BallControl::new(&BallDesign::of(self)?, max_v));
        };
        let iface = self.controller_interface();
        match controller_file::load_for(path, &iface)? {
            RigFile::Linear(checked) => Ok(BallControl {
                linear: Some(Box::new(controller_file::LinearLaw::new(&checked))),
                ..BallControl::new(&BallDesign::of(self)?, max_v)
            }),
            RigFile::Law(file) => {
                let law: super::design::PolesLaw = controller_file::law_params(
                    &file,
                    path,
                    &iface,
                    super::design::OBSERVER_FEEDBACK,
                )?;
                let mut rig = self.clone();
                rig.controller.state_poles = law.state_poles;
                rig.controller.observer_poles = law.observer_poles;
                let design = super::design::checked_design(&rig, path)?;
                Ok(BallControl::new(&design, max_v))
            }
            RigFile::Other(_) => Err(controller_file::not_for_rig(
                path,
                &iface,
                "a controller file (a linear controller, or the poles of its observer-based \
                 state feedback)",
            )
            .into()),
        }
    }
}

impl BallRig {
    /// On the support the ball rests as without control; at the magnet's
    /// face it would stick.
    fn track(&self, gap_m: f64, reference_m: f64) -> Tracking {
        Tracking {
            position_m: gap_m,
            reference_m,
            contact: gap_m >= self.ball.support_m || gap_m <= self.ball.magnet_stop_m,
            face: gap_m <= self.ball.magnet_stop_m,
        }
    }
}

/// The ball, the coil, the amplifier.
#[derive(Debug, Clone)]
pub struct BallPlant {
    pub sim: BallSim,
    newest: Option<BallCommand>,
    received_ns: u64,
    period_ns: u64,
}

impl crate::rigs::Plant<BallRig> for BallPlant {
    fn receive(&mut self, c: &BallCommand, now_ns: u64) {
        self.newest = Some(*c);
        self.received_ns = now_ns;
    }

    fn expire(&mut self) {
        self.newest = None;
    }

    fn state(&mut self, seq: u64, _t: &PlantTick, drive: &Drive, now_ns: u64) -> BallState {
        let acting = self.newest.filter(|c| c.safe == 0);
        self.sim.command(acting.map_or(0.0, |c| c.voltage_v));
        self.sim.external_force = drive.force_n;
        let s = self.sim.state;
        BallState {
            seq,
            t_sim_ns: seq * self.period_ns,
            t_publish_ns: now_ns,
            gap_m: s[0],
            velocity_m_s: s[1],
            current_a: s[2],
            voltage_v: self.sim.voltage,
            force_n: drive.force_n,
            applied_seq: acting.map_or(u64::MAX, |c| c.seq),
            applied_sensor_sample_ns: acting.map_or(0, |c| c.t_sensor_sample_ns),
            applied_ctrl_publish_ns: acting.map_or(0, |c| c.t_ctrl_publish_ns),
            applied_receive_ns: acting.map_or(0, |_| self.received_ns),
            safe: u32::from(acting.is_none()),
            _pad: 0,
        }
    }

    fn advance(&mut self, _drive: &Drive) {
        self.sim.advance();
    }
}

/// The position sensor and the shunt, read at each state.
#[derive(Debug, Clone)]
pub struct BallSensorsProc {
    pub sensors: BallSensors,
    period_ns: u64,
}

impl crate::rigs::Sensors<BallRig> for BallSensorsProc {
    fn measure(&mut self, seq: u64, s: &BallState, now_ns: u64) -> BallMeasurement {
        let (gap_m, current_a) = self.sensors.read(s.gap_m, s.current_a);
        BallMeasurement {
            seq,
            t_sim_ns: seq * self.period_ns,
            t_plant_publish_ns: s.t_publish_ns,
            t_sensor_sample_ns: now_ns,
            gap_m,
            current_a,
        }
    }
}

/// The observer-based state feedback at the tick, in deviations from the
/// operating point: `u(k) = -Kd x̂(k) + N̄d (r - h0)`, and
/// `x̂(k+1) = Ad x̂(k) + Bd u(k-1) + Ld (y(k) - x̂₁(k))`, where `u(k-1)` is
/// the voltage acting during tick k (the answer to the previous sample).
#[derive(Debug, Clone)]
pub struct BallControl {
    d: BallDesign,
    /// A controller file's linear controller, run instead of the design.
    linear: Option<Box<crate::rigs::controller_file::LinearLaw>>,
    max_v: f64,
    estimate: Vector3<f64>,
    /// The deviation of the voltage acting during this tick.
    acting: f64,
    /// The newest command's voltage and reference.
    voltage: f64,
    reference: f64,
    stepped: bool,
}

impl BallControl {
    pub fn new(d: &BallDesign, max_v: f64) -> BallControl {
        BallControl {
            d: d.clone(),
            linear: None,
            max_v,
            estimate: Vector3::zeros(),
            // Before the first command the amplifier is off.
            acting: -d.v0,
            voltage: 0.0,
            reference: f64::NAN,
            stepped: false,
        }
    }
}

impl crate::rigs::Controller<BallRig> for BallControl {
    fn step(&mut self, m: &BallMeasurement, drive: &Drive) {
        if let Some(law) = &mut self.linear {
            self.reference = drive.reference_m;
            match law.step(&[m.gap_m, m.current_a], drive.reference_m) {
                Some(u) => {
                    self.voltage = u[0];
                    self.stepped = true;
                }
                None => self.stepped = false,
            }
            return;
        }
        let d = &self.d;
        let x = self.estimate;
        let u = (-(d.kd * x)[0] + d.nbar_d * (drive.reference_m - d.h0))
            .clamp(-self.max_v - d.v0, self.max_v - d.v0);
        let y = m.gap_m - d.h0;
        let innovation = y - x[0];
        self.estimate = d.ad * x + d.bd * self.acting + d.ld * innovation;
        self.acting = u;
        self.voltage = d.v0 + u;
        self.reference = drive.reference_m;
        self.stepped = true;
    }

    fn command(
        &self,
        m: &BallMeasurement,
        _drive: &Drive,
        t_receive_ns: u64,
        t_publish_ns: u64,
    ) -> BallCommand {
        BallCommand {
            seq: m.seq,
            t_sim_ns: m.t_sim_ns,
            t_sensor_sample_ns: m.t_sensor_sample_ns,
            t_ctrl_receive_ns: t_receive_ns,
            t_ctrl_publish_ns: t_publish_ns,
            voltage_v: self.voltage,
            reference_m: self.reference,
            safe: u32::from(!self.stepped),
            _pad: 0,
        }
    }

    /// The amplifier off while no measurement comes.
    fn stale(&mut self, seq: u64, now_ns: u64) -> BallCommand {
        BallCommand {
            seq,
            t_ctrl_receive_ns: now_ns,
            t_ctrl_publish_ns: now_ns,
            reference_m: f64::NAN,
            safe: 1,
            ..BallCommand::default()
        }
    }
}

impl crate::rigs::interface::RigInterface for BallRig {
    /// The position sensor and the shunt, and the amplifier's voltage,
    /// around the tutorial's operating point.
    fn controller_interface(&self) -> crate::rigs::interface::ControllerInterface {
        use crate::rigs::interface::{ControllerInterface, Signal};
        let p = self.params();
        let (s, v) = (&self.sensors, self.amplifier.max_output_v);
        ControllerInterface {
            rig: self.rig.name.clone(),
            kind: RigKind::Ball.as_str(),
            rate_hz: s.rate_hz,
            operating_point: format!(
                "the ball held at h0 = {} m by i0 = {:.4} A, V0 = R i0 = {:.4} V",
                p.h0,
                p.equilibrium_current(),
                p.equilibrium_voltage()
            ),
            measurements: vec![
                Signal {
                    name: "gap_meas_m",
                    unit: "m",
                    what: "the ball's distance below the magnet, by the optical sensor",
                    min: 0.0,
                    max: s.position_range_m,
                    operating: p.h0,
                },
                Signal {
                    name: "current_meas_a",
                    unit: "A",
                    what: "the coil current, by the shunt",
                    min: -s.current_range_a,
                    max: s.current_range_a,
                    operating: p.equilibrium_current(),
                },
            ],
            commands: vec![Signal {
                name: "command_v",
                unit: "V",
                what: "the coil voltage over the next tick",
                min: -v,
                max: v,
                operating: p.equilibrium_voltage(),
            }],
            reference: Some(Signal {
                name: "reference_m",
                unit: "m",
                what: "the gap to hold",
                min: self.ball.magnet_stop_m,
                max: self.ball.support_m,
                operating: p.h0,
            }),
            plant: self.linear_plant(),
            also_checked_at: Vec::new(),
        }
    }
}

impl BallRig {
    /// The tutorial's A and B, read by the position sensor and the shunt.
    pub fn linear_plant(&self) -> crate::rigs::interface::LinearPlant {
        let (a, b, _) = self.params().linear();
        let c = nalgebra::DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        crate::rigs::interface::LinearPlant::new(
            vec!["gap (m)", "velocity (m/s)", "current (A)"],
            &a,
            &b,
            &c,
            "the sensors' noise and ADCs, the amplifier's limits and the stops",
        )
    }
}

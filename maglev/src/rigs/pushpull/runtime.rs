//! Rig 2, the push-pull current-controlled axis, as the runtime runs it.
//! Its controller runs the law the supervisor's tuner sends (a
//! [`TuneLaw`] on the param topic), from the measurement the law names on;
//! until one arrives, and whenever one is unusable, the coils stay off.

use super::{Gains, PushPullCommand, PushPullMeasurement, PushPullState, TuneLaw};
use crate::rig::RigKind;
use crate::rigs::pushpull::{
    DisplacementSensor, Law, LawError, LawOutput, LawRunner, PushPullRig, PushPullSim,
};
use crate::rigs::{
    value, Applied, Channel, Chart, CommandStamps, ControllerChoice, Drive, MeasurementStamps,
    PlantTick, Rig, RigLimits, RigRecording, RigSamples, RigScoring, SensorClock, StateNumbering,
    Topics, Tracking,
};

/// No fresh command for this many sensor periods (2 ms) and both coils go
/// off. Longer than the loops' usual jitter (p99 under 0.1 ms here), short
/// against the rotor's time constant (t0 = 4.7 ms).
pub const WATCHDOG_TICKS: u64 = 10;

/// Phase of the sensor's deadlines after the plant's.
pub const SENSOR_PHASE_NS: u64 = 50_000;

impl RigSamples for PushPullRig {
    const KIND: RigKind = RigKind::PushPull;

    const TOPICS: Topics = Topics {
        state: "pushpull/state",
        measurement: "pushpull/measurement",
        command: "pushpull/command",
        param: Some("pushpull/law"),
    };

    const SENSOR_CLOCK: SensorClock = SensorClock::Timer {
        phase_ns: SENSOR_PHASE_NS,
    };

    const STATE_NUMBERING: StateNumbering = StateNumbering::WallClock;
    type State = PushPullState;
    type Measurement = PushPullMeasurement;
    type Command = PushPullCommand;
    type Param = TuneLaw;
}

impl RigRecording for PushPullRig {
    const COLUMNS: &'static [&'static str] = &[
        "t_s",
        "x_m",
        "velocity_m_s",
        "current_p_a",
        "current_n_a",
        "force_n",
        "x_meas_m",
        "command_p_a",
        "command_n_a",
        "bias_p_a",
        "reference_m",
        "amp_safe",
    ];

    const FLAGS: &'static [&'static str] = &["amp_safe"];
    const SAFE_FLAG: Option<&'static str> = Some("amp_safe");

    const CHARTS: &'static [Chart] = &[
        Chart {
            traces: &[("x_m", "x"), ("x_meas_m", "x (sensor)")],
            scale: 1e6,
            unit: "µm",
            decimals: 1,
        },
        Chart {
            traces: &[("current_p_a", "coil p"), ("current_n_a", "coil n")],
            scale: 1.0,
            unit: "A",
            decimals: 3,
        },
        Chart {
            traces: &[("command_p_a", "command p"), ("command_n_a", "command n")],
            scale: 1.0,
            unit: "A",
            decimals: 3,
        },
    ];

    const CHANNELS: &'static [Channel] = &[
        Channel {
            topic: "state",
            columns: &[
                "x_m",
                "velocity_m_s",
                "current_p_a",
                "current_n_a",
                "amp_safe",
            ],
        },
        Channel {
            topic: "measurement",
            columns: &["x_meas_m"],
        },
        Channel {
            topic: "command",
            columns: &["command_p_a", "command_n_a", "bias_p_a"],
        },
        Channel {
            topic: "drive",
            columns: &["reference_m", "force_n"],
        },
    ];

    fn row(
        &self,
        t_s: f64,
        s: &PushPullState,
        m: Option<&PushPullMeasurement>,
        c: Option<&PushPullCommand>,
        out: &mut [f64],
    ) {
        let nan = f64::NAN;
        let values = [
            t_s,
            s.x_m,
            s.velocity_m_s,
            s.current_p_a,
            s.current_n_a,
            s.force_n,
            m.map_or(nan, |m| m.x_m),
            c.map_or(nan, |c| c.current_p_a),
            c.map_or(nan, |c| c.current_n_a),
            c.map_or(nan, |c| c.bias_p_a),
            c.map_or(nan, |c| c.reference_m),
            f64::from(s.safe),
        ];
        out[..values.len()].copy_from_slice(&values);
    }

    fn applied(s: &PushPullState) -> Applied {
        Applied {
            seq: (s.safe == 0 && s.applied_seq != u64::MAX).then_some(s.applied_seq),
            t_sensor_sample_ns: s.applied_sensor_sample_ns,
            t_ctrl_publish_ns: s.applied_ctrl_publish_ns,
            t_plant_receive_ns: s.applied_receive_ns,
            t_apply_ns: s.t_publish_ns,
        }
    }

    fn measurement_stamps(m: &PushPullMeasurement) -> MeasurementStamps {
        MeasurementStamps {
            t_state_publish_ns: m.t_plant_publish_ns,
            t_sample_ns: m.t_sensor_sample_ns,
        }
    }

    fn command_stamps(c: &PushPullCommand) -> CommandStamps {
        CommandStamps {
            t_sample_ns: c.t_sensor_sample_ns,
            t_receive_ns: c.t_ctrl_receive_ns,
            t_publish_ns: c.t_ctrl_publish_ns,
        }
    }
}

impl RigScoring for PushPullRig {
    /// The rotor's displacement against its reference; at the touch-down
    /// bearing's clearance is contact.
    fn tracking(&self, s: &PushPullState, c: &PushPullCommand) -> Tracking {
        self.track(s.x_m, c.reference_m)
    }

    /// A tenth of the way to the touch-down bearings (12 µm).
    fn recovery_band_m(&self) -> f64 {
        0.1 * self.rotor.touchdown_m
    }

    fn row_tracking(&self, row: &[f64]) -> Tracking {
        self.track(value::<Self>(row, "x_m"), value::<Self>(row, "reference_m"))
    }
}

impl RigLimits for PushPullRig {
    /// The law carries the reference (the tuner's steps).
    fn reference_range(&self) -> Option<(f64, f64)> {
        None
    }

    /// Along the axis; ten times what the magnets pull at bias is far
    /// beyond anything they hold.
    fn force_limit(&self) -> Option<f64> {
        let p = self.params();
        Some(10.0 * p.kp * (p.bias / p.gap).powi(2))
    }
}

impl Rig for PushPullRig {
    type Plant = PushPullPlant;
    type Sensors = PushPullSensor;
    type Controller = PushPullControl;

    fn period_ns(&self) -> u64 {
        (self.sensor_period_s() * 1e9).round() as u64
    }

    fn watchdog_ticks(&self) -> Option<u64> {
        Some(WATCHDOG_TICKS)
    }

    fn period_s(&self) -> f64 {
        self.sensor_period_s()
    }

    fn name(&self) -> &str {
        &self.rig.name
    }

    /// The PD law of the rig file's `[controller]` gains, calibrated and
    /// balanced from the rig file ([`Gains::of_rig`]); nothing with a
    /// gains file, which the controller loads itself.
    fn initial_param(&self, choice: &ControllerChoice) -> Option<TuneLaw> {
        if choice.file.is_some() {
            return None;
        }
        let (law, cal) = Gains::of_rig(self).law();
        Some(TuneLaw::new(0, 0, &law, &cal))
    }

    fn plant(&self) -> PushPullPlant {
        PushPullPlant {
            sim: PushPullSim::new(self),
            newest: None,
            received_ns: 0,
            period_ns: self.period_ns(),
        }
    }

    fn sensors(&self, seed: Option<u64>) -> PushPullSensor {
        let mut rig = self.clone();
        if let Some(seed) = seed {
            rig.sensors.seed = seed;
        }
        PushPullSensor {
            sensor: DisplacementSensor::new(&rig),
            period_ns: self.period_ns(),
        }
    }

    /// The laws the supervisor sends (the tuner's, or the design's PD law
    /// of a plain run), or from the start the one of a gains file
    /// (`supervisor tune --out FILE`).
    fn controller(&self, choice: &ControllerChoice) -> anyhow::Result<PushPullControl> {
        use crate::rigs::controller_file::{self, RigFile};
        use crate::rigs::interface::RigInterface;
        let mut runner = LawRunner::new(self);
        let mut linear = None;
        if let Some(path) = &choice.file {
            let iface = self.controller_interface();
            match controller_file::load_for(path, &iface)? {
                RigFile::Linear(checked) => {
                    linear = Some(Box::new(controller_file::LinearLaw::new(&checked)));
                }
                RigFile::Law(file) => {
                    let (law, cal) = Gains::from_law(&file, path, self, &iface)?.law();
                    runner.set(law, cal);
                }
                RigFile::Other(_) => {
                    let (law, cal) = Gains::load(path, self)?.law();
                    runner.set(law, cal);
                }
            }
        }
        Ok(PushPullControl {
            runner,
            linear,
            max_current_a: self.amplifier.max_current_a,
            pending: None,
            last_law_seq: None,
            refused: None,
            // Safe until the first measurement is stepped.
            out: LawOutput {
                x: f64::NAN,
                ip: 0.0,
                in_: 0.0,
                bias_p: 0.0,
                safe: true,
            },
        })
    }
}

/// Rotor, touch-down bearings, two current amplifiers.
#[derive(Debug, Clone)]
pub struct PushPullPlant {
    pub sim: PushPullSim,
    /// The command the amplifiers follow, and when it arrived.
    newest: Option<PushPullCommand>,
    received_ns: u64,
    period_ns: u64,
}

impl PushPullRig {
    /// The retainer bearings at ±touchdown_m are where the rotor lands.
    fn track(&self, x_m: f64, reference_m: f64) -> Tracking {
        Tracking {
            position_m: x_m,
            reference_m,
            contact: x_m.abs() >= self.rotor.touchdown_m,
            face: false,
        }
    }
}

impl crate::rigs::Plant<PushPullRig> for PushPullPlant {
    fn receive(&mut self, c: &PushPullCommand, now_ns: u64) {
        self.newest = Some(*c);
        self.received_ns = now_ns;
    }

    fn expire(&mut self) {
        self.newest = None;
    }

    fn state(&mut self, seq: u64, _t: &PlantTick, drive: &Drive, now_ns: u64) -> PushPullState {
        let acting = self.newest.filter(|c| c.safe == 0);
        match acting {
            Some(c) => self.sim.command(c.current_p_a, c.current_n_a),
            None => self.sim.command(0.0, 0.0),
        }
        self.sim.external_force = drive.force_n;
        let s = self.sim.state;
        PushPullState {
            seq,
            t_sim_ns: seq * self.period_ns,
            t_publish_ns: now_ns,
            x_m: s[0],
            velocity_m_s: s[1],
            current_p_a: s[2],
            current_n_a: s[3],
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

/// The displacement sensor (gain error, offset, noise, ADC).
#[derive(Debug, Clone)]
pub struct PushPullSensor {
    pub sensor: DisplacementSensor,
    period_ns: u64,
}

impl crate::rigs::Sensors<PushPullRig> for PushPullSensor {
    fn measure(&mut self, seq: u64, s: &PushPullState, now_ns: u64) -> PushPullMeasurement {
        PushPullMeasurement {
            seq,
            t_sim_ns: seq * self.period_ns,
            t_plant_publish_ns: s.t_publish_ns,
            t_sensor_sample_ns: now_ns,
            x_m: self.sensor.read(s.x_m),
        }
    }
}

/// The tuner's laws, stepped on every measurement.
#[derive(Debug, Clone)]
pub struct PushPullControl {
    pub runner: LawRunner,
    /// A controller file's linear controller, run instead of `runner`
    /// (a tuner's laws are then ignored).
    linear: Option<Box<crate::rigs::controller_file::LinearLaw>>,
    max_current_a: f64,
    pending: Option<TuneLaw>,
    last_law_seq: Option<u64>,
    /// The first law refused, said when the loop ends.
    refused: Option<(u64, LawError)>,
    /// The newest measurement's output, which `command` answers with.
    out: LawOutput,
}

impl crate::rigs::Controller<PushPullRig> for PushPullControl {
    fn param(&mut self, l: &TuneLaw) {
        if self.last_law_seq.is_none_or(|s| l.seq > s) {
            self.last_law_seq = Some(l.seq);
            self.pending = Some(*l);
        }
    }

    /// A pending law takes over at the measurement it names; every
    /// measurement is stepped, so the rate estimate and the relay see each
    /// sample once, as the tuner's copy of the law does.
    fn step(&mut self, m: &PushPullMeasurement, _drive: &Drive) {
        if let Some(l) = self.pending.filter(|l| l.from_seq <= m.seq) {
            self.pending = None;
            match l.law(self.max_current_a) {
                Ok((law, cal)) => self.runner.set(law, cal),
                Err(e) => {
                    self.runner.set(Law::Safe, self.runner.calibration());
                    if self.refused.is_none() {
                        self.refused = Some((l.seq, e));
                    }
                }
            }
        }
        self.out = match &mut self.linear {
            None => self.runner.step(m.x_m),
            Some(law) => match law.step(&[m.x_m], f64::NAN) {
                Some(u) => LawOutput {
                    x: m.x_m,
                    ip: u[0],
                    in_: u[1],
                    bias_p: f64::NAN,
                    safe: false,
                },
                None => LawOutput {
                    x: m.x_m,
                    ip: 0.0,
                    in_: 0.0,
                    bias_p: f64::NAN,
                    safe: true,
                },
            },
        };
    }

    fn command(
        &self,
        m: &PushPullMeasurement,
        _drive: &Drive,
        t_receive_ns: u64,
        t_publish_ns: u64,
    ) -> PushPullCommand {
        let out = self.out;
        PushPullCommand {
            seq: m.seq,
            t_sim_ns: m.t_sim_ns,
            t_sensor_sample_ns: m.t_sensor_sample_ns,
            t_ctrl_receive_ns: t_receive_ns,
            t_ctrl_publish_ns: t_publish_ns,
            current_p_a: out.ip,
            current_n_a: out.in_,
            bias_p_a: out.bias_p,
            reference_m: match self.runner.law {
                Law::Pd { reference_m, .. } => reference_m,
                _ => f64::NAN,
            },
            safe: u32::from(out.safe),
            _pad: 0,
        }
    }

    /// The coils off while no measurement comes; the law resumes with
    /// the next one (the tuner, or a plain run, need not send it again).
    fn stale(&mut self, seq: u64, now_ns: u64) -> PushPullCommand {
        PushPullCommand {
            seq,
            t_ctrl_receive_ns: now_ns,
            t_ctrl_publish_ns: now_ns,
            reference_m: f64::NAN,
            safe: 1,
            ..PushPullCommand::default()
        }
    }

    fn report(&self) -> Option<String> {
        self.refused
            .as_ref()
            .map(|(seq, e)| format!("law {seq} refused: {e}; the coils were switched off"))
    }
}

impl crate::rigs::interface::RigInterface for PushPullRig {
    /// The displacement sensor and the two current amplifiers, around
    /// the centre with both magnets at the bias current.
    fn controller_interface(&self) -> crate::rigs::interface::ControllerInterface {
        use crate::rigs::interface::{ControllerInterface, Signal};
        let (bias, max) = (self.rotor.bias_current_a, self.amplifier.max_current_a);
        let coil = |name, what| Signal {
            name,
            unit: "A",
            what,
            min: 0.0,
            max,
            operating: bias,
        };
        ControllerInterface {
            rig: self.rig.name.clone(),
            kind: RigKind::PushPull.as_str(),
            rate_hz: self.sensors.rate_hz,
            operating_point: format!(
                "the rotor at the centre, both magnets at the bias Ib = {bias} A"
            ),
            measurements: vec![Signal {
                name: "x_meas_m",
                unit: "m",
                what: "the displacement towards magnet p, as read (gain and offset uncalibrated)",
                min: -self.sensors.range_m,
                max: self.sensors.range_m,
                operating: self.sensors.offset_m,
            }],
            commands: vec![
                coil("command_p_a", "the current of magnet p"),
                coil("command_n_a", "the current of magnet n"),
            ],
            reference: None,
            plant: self.linear_plant(),
            also_checked_at: Vec::new(),
        }
    }
}

impl PushPullRig {
    /// The rotor between the two magnets linearised at the centre with
    /// both coils at Ib (force `kp (ip/(Xg-x))² - kn (in/(Xg+x))²`), each
    /// amplifier a first-order lag of the rig file's bandwidth, read by
    /// the sensor's gain.
    pub fn linear_plant(&self) -> crate::rigs::interface::LinearPlant {
        use nalgebra::DMatrix;
        let p = self.params();
        let (g, ib, m) = (p.gap, p.bias, p.mass);
        let stiffness = 2.0 * ib * ib * (p.kp + p.kn) / g.powi(3);
        let gain_p = 2.0 * p.kp * ib / (g * g);
        let gain_n = -2.0 * p.kn * ib / (g * g);
        let w = 2.0 * std::f64::consts::PI * self.amplifier.bandwidth_hz;
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(4, 4, &[
            0.0, 1.0, 0.0, 0.0,
            stiffness / m, 0.0, gain_p / m, gain_n / m,
            0.0, 0.0, -w, 0.0,
            0.0, 0.0, 0.0, -w,
        ]);
        #[rustfmt::skip]
        let b = DMatrix::from_row_slice(4, 2, &[
            0.0, 0.0,
            0.0, 0.0,
            w, 0.0,
            0.0, w,
        ]);
        let c = DMatrix::from_row_slice(1, 4, &[self.sensors.gain, 0.0, 0.0, 0.0]);
        crate::rigs::interface::LinearPlant::new(
            vec![
                "displacement (m)",
                "velocity (m/s)",
                "current p (A)",
                "current n (A)",
            ],
            &a,
            &b,
            &c,
            "the static force (it shifts the equilibrium, not the dynamics), the sensor's \
             filter, noise and ADC, the amplifiers' limits and the touch-down bearings",
        )
    }
}

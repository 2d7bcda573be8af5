//! Rig 3, the horizontal-shaft magnetic bearing, as the runtime runs it:
//! the rotor with its eight coils, gap sensors without dynamics of their
//! own (as the thesis models them), and a discrete MIMO controller from a
//! controller file, `u = K y`.

use super::{BearingCommand, BearingMeasurement, BearingState};
use crate::rig::RealtimeSection;
use crate::rig::RigKind;
use crate::rigs::bearing::{controller_file, BearingRig, BearingSim};
use crate::rigs::{
    value, Applied, Channel, Chart, CommandStamps, ControllerChoice, Drive, MeasurementStamps,
    PlantTick, Rig, RigLimits, RigRecording, RigSamples, RigScoring, SensorClock, StateNumbering,
    Topics, Tracking,
};

/// A command answering a state more than this many control periods old
/// (2 ms at 5 kHz) is dropped and the amplifiers fall back to the steady
/// voltages (zero deviation): longer than the loops' usual jitter, short
/// against the rotor's unstable time constant (about 10 ms).
pub const WATCHDOG_TICKS: u64 = 10;

impl RigSamples for BearingRig {
    const KIND: RigKind = RigKind::Bearing;

    const TOPICS: Topics = Topics {
        state: "bearing/state",
        measurement: "bearing/measurement",
        command: "bearing/command",
        param: None,
    };

    const SENSOR_CLOCK: SensorClock = SensorClock::Event;
    const STATE_NUMBERING: StateNumbering = StateNumbering::RigTicks;
    type State = BearingState;
    type Measurement = BearingMeasurement;
    type Command = BearingCommand;
    type Param = crate::rigs::NoParam;
}

impl RigRecording for BearingRig {
    /// The state sampled at t, the current deviations, the voltages
    /// applied from t on (the answer to the previous tick), touch-downs so far.
    const COLUMNS: &'static [&'static str] = &[
        "t_s",
        "g_l1_m",
        "g_r1_m",
        "g_l3_m",
        "g_r3_m",
        "i_l1_a",
        "i_r1_a",
        "i_l3_a",
        "i_r3_a",
        "e_l1_v",
        "e_r1_v",
        "e_l3_v",
        "e_r3_v",
        "touchdowns",
    ];

    const FLAGS: &'static [&'static str] = &[];
    const SAFE_FLAG: Option<&'static str> = None;

    const CHARTS: &'static [Chart] = &[
        Chart {
            traces: &[
                ("g_l1_m", "gap l1"),
                ("g_r1_m", "r1"),
                ("g_l3_m", "l3"),
                ("g_r3_m", "r3"),
            ],
            scale: 1e6,
            unit: "µm",
            decimals: 1,
        },
        Chart {
            traces: &[
                ("i_l1_a", "current l1"),
                ("i_r1_a", "r1"),
                ("i_l3_a", "l3"),
                ("i_r3_a", "r3"),
            ],
            scale: 1.0,
            unit: "A",
            decimals: 3,
        },
        Chart {
            traces: &[
                ("e_l1_v", "voltage l1"),
                ("e_r1_v", "r1"),
                ("e_l3_v", "l3"),
                ("e_r3_v", "r3"),
            ],
            scale: 1.0,
            unit: "V",
            decimals: 2,
        },
    ];

    /// The rig records no measurement of its own: its sensors read the
    /// gaps without noise.
    const CHANNELS: &'static [Channel] = &[
        Channel {
            topic: "state",
            columns: &[
                "g_l1_m",
                "g_r1_m",
                "g_l3_m",
                "g_r3_m",
                "i_l1_a",
                "i_r1_a",
                "i_l3_a",
                "i_r3_a",
                "touchdowns",
            ],
        },
        Channel {
            topic: "command",
            columns: &["e_l1_v", "e_r1_v", "e_l3_v", "e_r3_v"],
        },
    ];

    fn row(
        &self,
        t_s: f64,
        s: &BearingState,
        _m: Option<&BearingMeasurement>,
        _c: Option<&BearingCommand>,
        out: &mut [f64],
    ) {
        let (g, i, e) = (s.gaps_m, s.current_deviations_a, s.applied_v);
        let values = [
            t_s,
            g[0],
            g[1],
            g[2],
            g[3],
            i[0],
            i[1],
            i[2],
            i[3],
            e[0],
            e[1],
            e[2],
            e[3],
            s.touchdowns as f64,
        ];
        out[..values.len()].copy_from_slice(&values);
    }

    fn applied(s: &BearingState) -> Applied {
        Applied {
            seq: (s.applied_seq != u64::MAX).then_some(s.applied_seq),
            t_sensor_sample_ns: s.applied_sensor_sample_ns,
            t_ctrl_publish_ns: s.applied_ctrl_publish_ns,
            t_plant_receive_ns: 0,
            t_apply_ns: s.t_publish_ns,
        }
    }

    fn measurement_stamps(m: &BearingMeasurement) -> MeasurementStamps {
        MeasurementStamps {
            t_state_publish_ns: m.t_plant_publish_ns,
            t_sample_ns: m.t_sensor_sample_ns,
        }
    }

    fn command_stamps(c: &BearingCommand) -> CommandStamps {
        CommandStamps {
            t_sample_ns: c.t_sensor_sample_ns,
            t_receive_ns: c.t_ctrl_receive_ns,
            t_publish_ns: c.t_ctrl_publish_ns,
        }
    }
}

impl RigScoring for BearingRig {
    /// The largest of the four gap deviations (signed) against zero, the
    /// bearing's own reference; a gap at the retainer bearing's clearance
    /// is contact.
    fn tracking(&self, s: &BearingState, _c: &BearingCommand) -> Tracking {
        self.track(&s.gaps_m)
    }

    /// A tenth of the retainer bearings' clearance (25 µm).
    fn recovery_band_m(&self) -> f64 {
        0.1 * self.touchdown.clearance_m
    }

    fn row_tracking(&self, row: &[f64]) -> Tracking {
        self.track(&["g_l1_m", "g_r1_m", "g_l3_m", "g_r3_m"].map(|c| value::<Self>(row, c)))
    }
}

impl RigLimits for BearingRig {}

impl Rig for BearingRig {
    type Plant = BearingPlant;
    type Sensors = BearingSensors;
    type Controller = BearingControl;

    fn period_ns(&self) -> u64 {
        (self.control_period_s() * 1e9).round() as u64
    }

    fn watchdog_ticks(&self) -> Option<u64> {
        Some(WATCHDOG_TICKS)
    }

    fn period_s(&self) -> f64 {
        self.control_period_s()
    }

    fn name(&self) -> &str {
        &self.rig.name
    }

    /// SCHED_FIFO 80 on the first two cores: the rotor's unstable time
    /// constant (about 10 ms) leaves no room for an unprioritised loop.
    fn realtime(&self) -> Option<RealtimeSection> {
        Some(RealtimeSection {
            priority: 80,
            cores: vec![0, 1],
        })
    }

    fn plant(&self) -> BearingPlant {
        BearingPlant {
            sim: BearingSim::new(self),
            newest: None,
            period_ns: self.period_ns(),
        }
    }

    fn sensors(&self, _seed: Option<u64>) -> BearingSensors {
        BearingSensors
    }

    /// A controller file, or the thesis's `K_LSDP` designed for this rig
    /// when none is given. Refuses wrong dimensions, non-finite entries and
    /// a loop this rig's plant makes unstable, before the stack starts.
    fn controller(&self, choice: &ControllerChoice) -> anyhow::Result<BearingControl> {
        let k = match choice.file.as_deref() {
            Some(path) => controller_file::load_for_rig(path, self)?,
            None => self.built_in_controller()?.1,
        };
        Ok(BearingControl {
            law: crate::rigs::controller_file::LinearLaw::new(&k),
            guard: super::touchdown::TouchdownGuard::new(self),
            u: [0.0; 4],
        })
    }
}

/// The rigid rotor, eight coils, the retainer bearings. Tick k publishes
/// the state sampled at k and then integrates one control period with the
/// newest command (in lock-step the answer to k - 1, zero before).
#[derive(Debug, Clone)]
pub struct BearingPlant {
    pub sim: BearingSim,
    newest: Option<BearingCommand>,
    period_ns: u64,
}

impl BearingRig {
    /// By the gap furthest from centre; the retainer bearings at the
    /// clearance are where the rotor lands.
    fn track(&self, gaps_m: &[f64; 4]) -> Tracking {
        let worst = gaps_m
            .iter()
            .copied()
            .fold(0.0f64, |w, g| if g.abs() > w.abs() { g } else { w });
        Tracking {
            position_m: worst,
            reference_m: 0.0,
            contact: worst.abs() >= self.touchdown.clearance_m * (1.0 - 1e-9),
            face: false,
        }
    }
}

impl crate::rigs::Plant<BearingRig> for BearingPlant {
    fn receive(&mut self, c: &BearingCommand, _now_ns: u64) {
        self.newest = Some(*c);
    }

    fn expire(&mut self) {
        self.newest = None;
    }

    fn state(&mut self, seq: u64, t: &PlantTick, _drive: &Drive, now_ns: u64) -> BearingState {
        let applied = self.newest.as_ref();
        BearingState {
            seq,
            t_sim_ns: seq * self.period_ns,
            t_publish_ns: now_ns,
            gaps_m: self.sim.gaps(),
            current_deviations_a: self.sim.current_deviations(),
            applied_v: applied.map_or([0.0; 4], |c| c.voltages_v),
            touchdowns: self.sim.touchdowns(),
            applied_seq: applied.map_or(u64::MAX, |c| c.seq),
            applied_sensor_sample_ns: applied.map_or(0, |c| c.t_sensor_sample_ns),
            applied_ctrl_publish_ns: applied.map_or(0, |c| c.t_ctrl_publish_ns),
            frozen_ticks: t.frozen,
        }
    }

    fn advance(&mut self, _drive: &Drive) {
        let v = self.newest.map_or([0.0; 4], |c| c.voltages_v);
        let dt = self.sim.control_period_s();
        self.sim.advance(v, dt);
    }
}

/// The four gap deviations as the plant publishes them.
#[derive(Debug, Clone, Copy)]
pub struct BearingSensors;

impl crate::rigs::Sensors<BearingRig> for BearingSensors {
    fn measure(&mut self, seq: u64, s: &BearingState, now_ns: u64) -> BearingMeasurement {
        BearingMeasurement {
            seq,
            t_sim_ns: s.t_sim_ns,
            t_plant_publish_ns: s.t_publish_ns,
            t_sensor_sample_ns: now_ns,
            gaps_m: s.gaps_m,
        }
    }
}

/// A discrete state-space controller behind the touch-down guard, stepped
/// once per measurement.
#[derive(Debug, Clone)]
pub struct BearingControl {
    law: crate::rigs::controller_file::LinearLaw,
    guard: super::touchdown::TouchdownGuard,
    u: [f64; 4],
}

impl BearingControl {
    pub fn guard(&self) -> &super::touchdown::TouchdownGuard {
        &self.guard
    }
}

impl crate::rigs::Controller<BearingRig> for BearingControl {
    fn step(&mut self, m: &BearingMeasurement, _drive: &Drive) {
        // A non-finite input or output: the steady voltages.
        self.u = self.guard.step(&m.gaps_m, &mut self.law);
    }

    fn command(
        &self,
        m: &BearingMeasurement,
        _drive: &Drive,
        t_receive_ns: u64,
        t_publish_ns: u64,
    ) -> BearingCommand {
        BearingCommand {
            seq: m.seq,
            t_sensor_sample_ns: m.t_sensor_sample_ns,
            t_ctrl_receive_ns: t_receive_ns,
            t_ctrl_publish_ns: t_publish_ns,
            voltages_v: self.u,
        }
    }

    /// Zero deviation: the steady voltages, as the plant's watchdog.
    fn stale(&mut self, seq: u64, now_ns: u64) -> BearingCommand {
        BearingCommand {
            seq,
            t_sensor_sample_ns: 0,
            t_ctrl_receive_ns: now_ns,
            t_ctrl_publish_ns: now_ns,
            voltages_v: [0.0; 4],
        }
    }
}

impl crate::rigs::interface::RigInterface for BearingRig {
    /// The four gap deviations (read without noise) and the four voltage
    /// deviations, around the centred rotor at the coils' bias currents.
    fn controller_interface(&self) -> crate::rigs::interface::ControllerInterface {
        use crate::rigs::interface::{ControllerInterface, Signal};
        let c = self.touchdown.clearance_m;
        let gap = |name, what| Signal {
            name,
            unit: "m",
            what,
            min: -c,
            max: c,
            operating: 0.0,
        };
        let volts = |name, what| Signal {
            name,
            unit: "V",
            what,
            min: -self.amplifier.supply_v,
            max: self.amplifier.supply_v,
            operating: 0.0,
        };
        ControllerInterface {
            rig: self.rig.name.clone(),
            kind: RigKind::Bearing.as_str(),
            rate_hz: self.simulation.control_rate_hz,
            operating_point: format!(
                "the rotor centred, spinning at {} rpm, every coil at its steady current (the \
                 rig file's [magnets]); gaps and voltages are deviations from it",
                super::design::rig_spins_rpm(self)
                    .first()
                    .copied()
                    .unwrap_or(0.0)
            ),
            measurements: vec![
                gap("g_l1_m", "the upper gap at the left end"),
                gap("g_r1_m", "the upper gap at the right end"),
                gap("g_l3_m", "the side gap at the left end"),
                gap("g_r3_m", "the side gap at the right end"),
            ],
            commands: vec![
                volts(
                    "e_l1_v",
                    "the left vertical pair: +e on magnet 1, -e on magnet 2",
                ),
                volts("e_r1_v", "the right vertical pair"),
                volts(
                    "e_l3_v",
                    "the left horizontal pair: +e on magnet 3, -e on magnet 4",
                ),
                volts("e_r3_v", "the right horizontal pair"),
            ],
            reference: None,
            plant: self.linear_plant(),
            also_checked_at: super::design::rig_spins_rpm(self)
                .iter()
                .skip(1)
                .map(|&rpm| self.linear_plant_at(rpm))
                .collect(),
        }
    }
}

impl BearingRig {
    /// The 12-state model of eq. (3.1)-(3.2) at the rig's first spin.
    pub fn linear_plant(&self) -> crate::rigs::interface::LinearPlant {
        let spin = super::design::rig_spins_rpm(self)
            .first()
            .copied()
            .unwrap_or(0.0);
        self.linear_plant_at(spin)
    }

    /// The 12-state model at `spin_rpm`.
    pub fn linear_plant_at(&self, spin_rpm: f64) -> crate::rigs::interface::LinearPlant {
        let m = super::linear::linear_model(&self.params(), super::rpm_to_rad_s(spin_rpm));
        crate::rigs::interface::LinearPlant::new(
            vec![
                "g_l1 (m)",
                "g_r1 (m)",
                "dg_l1 (m/s)",
                "dg_r1 (m/s)",
                "i_l1 (A)",
                "i_r1 (A)",
                "g_l3 (m)",
                "g_r3 (m)",
                "dg_l3 (m/s)",
                "dg_r3 (m/s)",
                "i_l3 (A)",
                "i_r3 (A)",
            ],
            &m.a,
            &m.b,
            &m.c,
            "the magnets' nonlinearity, the amplifiers' limits, a spin profile's other spins \
             and the retainer bearings",
        )
        .at(format!("at {spin_rpm} rpm"))
    }
}

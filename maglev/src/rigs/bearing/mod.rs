//! Rig 3, the horizontal-shaft magnetic bearing, as the runtime runs it:
//! the rotor with its eight coils, gap sensors without dynamics of their
//! own (as the thesis models them), and a discrete MIMO controller from a
//! controller file, `u = K y`.

mod samples;

pub use samples::{BearingCommand, BearingMeasurement, BearingState};

use super::{ControllerChoice, Drive, PlantTick, Rig, SensorClock, StateNumbering, Topics};
use crate::bearing::{controller_file, BearingRig, BearingSim, ControllerRunner};
use crate::rig::RigKind;

/// A command answering a state more than this many control periods old
/// (2 ms at 5 kHz) is dropped and the amplifiers fall back to the steady
/// voltages (zero deviation): longer than the loops' usual jitter, short
/// against the rotor's unstable time constant (about 10 ms).
pub const WATCHDOG_TICKS: u64 = 10;

impl Rig for BearingRig {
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
    type Param = super::NoParam;
    type Plant = BearingPlant;
    type Sensors = BearingSensors;
    type Controller = BearingControl;

    fn period_ns(&self) -> u64 {
        (self.control_period_s() * 1e9).round() as u64
    }

    fn watchdog_ticks(&self) -> Option<u64> {
        Some(WATCHDOG_TICKS)
    }

    fn initial_drive(&self) -> Drive {
        Drive::default()
    }

    fn plant(&self) -> BearingPlant {
        let sim = BearingSim::new(self);
        BearingPlant {
            dt: sim.control_period_s(),
            sim,
            newest: None,
            period_ns: self.period_ns(),
        }
    }

    fn sensors(&self, _seed: Option<u64>) -> BearingSensors {
        BearingSensors
    }

    /// Refuses wrong dimensions, non-finite entries and a loop this rig's
    /// plant makes unstable, before the stack starts.
    fn controller(&self, choice: &ControllerChoice) -> anyhow::Result<BearingControl> {
        let Some(path) = choice.file.as_deref() else {
            anyhow::bail!(
                "the bearing rig needs --controller FILE (write one with `supervisor design --rig bearing --out FILE`)"
            );
        };
        let loaded = controller_file::load_for_rig(path, self)?;
        Ok(BearingControl {
            runner: loaded.runner(),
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
    dt: f64,
    period_ns: u64,
}

impl super::Plant<BearingRig> for BearingPlant {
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
        self.sim.advance(v, self.dt);
    }
}

/// The four gap deviations as the plant publishes them.
#[derive(Debug, Clone, Copy)]
pub struct BearingSensors;

impl super::Sensors<BearingRig> for BearingSensors {
    fn measure(&mut self, seq: u64, s: &BearingState, now_ns: u64) -> BearingMeasurement {
        BearingMeasurement {
            seq,
            t_sim_ns: s.t_sim_ns,
            t_sensor_sample_ns: now_ns,
            gaps_m: s.gaps_m,
        }
    }
}

/// A discrete state-space controller, stepped once per measurement.
#[derive(Debug, Clone)]
pub struct BearingControl {
    pub runner: ControllerRunner,
    u: [f64; 4],
}

impl super::Controller<BearingRig> for BearingControl {
    fn step(&mut self, m: &BearingMeasurement, _drive: &Drive) {
        self.u = self.runner.step(m.gaps_m);
    }

    fn command(
        &self,
        m: &BearingMeasurement,
        _drive: &Drive,
        _t_receive_ns: u64,
        t_publish_ns: u64,
    ) -> BearingCommand {
        BearingCommand {
            seq: m.seq,
            t_sensor_sample_ns: m.t_sensor_sample_ns,
            t_ctrl_publish_ns: t_publish_ns,
            voltages_v: self.u,
        }
    }

    /// Zero deviation: the steady voltages, as the plant's watchdog.
    fn stale(&mut self, seq: u64, now_ns: u64) -> BearingCommand {
        BearingCommand {
            seq,
            t_sensor_sample_ns: 0,
            t_ctrl_publish_ns: now_ns,
            voltages_v: [0.0; 4],
        }
    }
}

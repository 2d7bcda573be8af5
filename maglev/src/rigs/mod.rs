//! One way for a rig to be a rig. Each kind implements [`Rig`]: its three
//! sample types (the plant's state, the sensors' measurement, the
//! controller's command), and the three models the processes step (plant,
//! sensors, controller). The runtime (`maglev-runtime`) runs any of them,
//! in either clock, from this trait alone; [`registry`] is the one place
//! that lists the kinds.
//!
//! Nothing here does IPC or calls the operating system: timestamps come in
//! as arguments, so every model is testable in one process.

pub mod ball;
pub mod bearing;
pub mod contract;
pub mod controller_file;
pub mod design_check;
pub mod interface;
pub mod judge;
pub mod kind;
pub mod layout;
pub mod pushpull;
pub mod reference;
pub mod registry;
pub mod suspension;
pub mod tuning;

pub use iceoryx2_bb_derive_macros::ZeroCopySend;
pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

pub use crate::channels::Channel;
use crate::rig::{RealtimeSection, RigKind, SupervisionSection};
use std::fmt::Debug;

/// Supervisor → plant (and controller): the inputs for sensor tick `tick`.
///
/// In lock-step one `Drive` per tick gates the plant; in real time the
/// supervisor publishes the newest values at its own rate and every process
/// reads the newest one.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::Drive")]
#[repr(C)]
pub struct Drive {
    pub tick: u64,
    pub t_sim_ns: u64,
    /// Reference for the controller (a gap, m, where the rig takes one).
    pub reference_m: f64,
    /// External force on the rig, N (downward on the suspension).
    pub force_n: f64,
    /// Non-zero: every process finishes its current tick and exits.
    pub stop: u32,
    /// Alignment padding: no value, left out of what tools show.
    #[serde(skip)]
    pub _pad: u32,
}

/// What every sample that crosses a process boundary is: fixed size,
/// `Copy`, `#[repr(C)]` and numbered; and serialisable, so that tools show
/// it by its fields' names (`supervisor topic echo`).
pub trait Sample:
    Debug + Copy + Default + Send + Sync + ZeroCopySend + serde::Serialize + 'static
{
    /// Sequence number: the tick it belongs to (a command: the measurement
    /// it answers).
    fn seq(&self) -> u64;
}

/// The plant's state sample.
pub trait StateSample: Sample {
    /// When the plant published it (monotonic ns).
    fn t_publish_ns(&self) -> u64;
}

/// The sensors' measurement sample.
pub trait MeasurementSample: Sample {
    /// When the sensors took it (monotonic ns).
    fn t_sample_ns(&self) -> u64;
}

/// The most outputs a command has (the bearing's four voltages).
pub const MAX_OUTPUTS: usize = 4;

/// The controller's command sample, which the plant checks before it
/// applies it: a controller of one's own may send anything.
pub trait CommandSample: Sample {
    /// The first output the amplifier cannot take (NaN or infinite), by
    /// its field's name; `None` for a command that asks for the safe state.
    fn fault(&self) -> Option<&'static str>;
    /// The same command (its numbering and stamps) asking for the safe
    /// state instead.
    fn into_safe(self) -> Self;
    /// The outputs the amplifiers take (the first `n` of the array).
    fn outputs(&self) -> ([f64; MAX_OUTPUTS], usize);
    /// The same command with outputs `u` (as many as [`outputs`](CommandSample::outputs) gives).
    fn with_outputs(self, u: &[f64; MAX_OUTPUTS]) -> Self;
    /// Whether it asks for the safe state.
    fn is_safe(&self) -> bool;
    /// What the plant applies: the command, or its safe state if it has a
    /// [`fault`](CommandSample::fault).
    fn checked(&self) -> Self {
        match self.fault() {
            Some(_) => self.into_safe(),
            None => *self,
        }
    }
}

/// [`CommandSample`] for a command of one output, `voltage_v`, with a
/// `safe` flag (the suspension's chopper, the ball's amplifier).
macro_rules! voltage_command_sample {
    ($ty:ident) => {
        impl $crate::rigs::CommandSample for $ty {
            fn outputs(&self) -> ([f64; $crate::rigs::MAX_OUTPUTS], usize) {
                ([self.voltage_v, 0.0, 0.0, 0.0], 1)
            }

            fn with_outputs(self, u: &[f64; $crate::rigs::MAX_OUTPUTS]) -> Self {
                Self {
                    voltage_v: u[0],
                    ..self
                }
            }

            fn is_safe(&self) -> bool {
                self.safe != 0
            }

            fn fault(&self) -> Option<&'static str> {
                (self.safe == 0 && !self.voltage_v.is_finite()).then_some("voltage_v")
            }

            fn into_safe(self) -> Self {
                Self {
                    voltage_v: 0.0,
                    safe: 1,
                    ..self
                }
            }
        }
    };
}
pub(crate) use voltage_command_sample;

/// A sample type for rigs whose controller takes no parameters at run time.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("maglev::NoParam")]
#[repr(C)]
pub struct NoParam {
    pub seq: u64,
}

impl Sample for NoParam {
    fn seq(&self) -> u64 {
        self.seq
    }
}

/// The names of a rig's topics (the bus adds the stack's prefix).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topics {
    pub state: &'static str,
    pub measurement: &'static str,
    pub command: &'static str,
    /// Supervisor → controller: run-time parameters ([`Rig::Param`]).
    pub param: Option<&'static str>,
}

/// How the sensors are woken in real time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorClock {
    /// Their own absolute deadlines, `phase_ns` after the plant's: they read
    /// the newest state at each (a sampled sensor with its own clock).
    Timer { phase_ns: u64 },
    /// Each state as it arrives (sensors without dynamics of their own).
    Event,
}

/// How a real-time plant numbers its states after a host stall froze it
/// (the rig's time stands still through a stall either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateNumbering {
    /// By the wall-clock deadline: the frozen ticks have no state, and a
    /// sensor on its own timer reads under the same number.
    WallClock,
    /// By the ticks the rig has run: numbers stay contiguous, and the
    /// answer to state k is always numbered k.
    RigTicks,
}

/// One tick of a plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlantTick {
    /// The wall-clock deadline this tick serves (lock-step: the tick).
    pub wall: u64,
    /// Ticks the rig has run before this one.
    pub run: u64,
    /// Deadlines host stalls swallowed so far (real time).
    pub frozen: u64,
}

impl PlantTick {
    /// The number of this tick's state under `numbering`.
    pub fn seq(&self, numbering: StateNumbering) -> u64 {
        match numbering {
            StateNumbering::WallClock => self.wall,
            StateNumbering::RigTicks => self.run,
        }
    }
}

/// Which controller a rig's control process runs, as the command line
/// gives it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ControllerChoice {
    /// A controller file (the bearing) or gains file (the push-pull axis).
    pub file: Option<String>,
}

/// The command a state says the plant applies from its tick on, with the
/// timestamps of its path (0: not taken), for the supervisor's hops.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Applied {
    /// The measurement it answers; `None`: no command acts (none yet, or
    /// the watchdog's or the controller's safe state).
    pub seq: Option<u64>,
    pub t_sensor_sample_ns: u64,
    pub t_ctrl_publish_ns: u64,
    pub t_plant_receive_ns: u64,
    /// When the plant applied it; a new value marks a new application.
    pub t_apply_ns: u64,
}

/// A measurement's timestamps (0: not taken).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MeasurementStamps {
    pub t_state_publish_ns: u64,
    pub t_sample_ns: u64,
}

/// A command's timestamps (0: not taken).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CommandStamps {
    pub t_sample_ns: u64,
    pub t_receive_ns: u64,
    pub t_publish_ns: u64,
}

/// One chart of a monitor: columns of the recording drawn together, each
/// times `scale`, in `unit`, as (column, label).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chart {
    pub traces: &'static [(&'static str, &'static str)],
    pub scale: f64,
    pub unit: &'static str,
    pub decimals: usize,
}

/// The value of column `name` of a row of `R::COLUMNS`; NaN if the rig
/// has no such column or the row is short.
pub fn value<R: Rig>(row: &[f64], name: &str) -> f64 {
    R::COLUMNS
        .iter()
        .position(|c| *c == name)
        .and_then(|i| row.get(i).copied())
        .unwrap_or(f64::NAN)
}

/// What a sweep and a soak judge a run by, from one tick's samples: the
/// controlled position and its reference (m; NaN when the tick has no
/// command), and whether the rig rests on a stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tracking {
    pub position_m: f64,
    pub reference_m: f64,
    pub contact: bool,
    /// On a stop the rig must never reach: the suspension's magnet face,
    /// where the mass would stick. Landing on its support, or on a
    /// retainer bearing, is what a rig does without control.
    pub face: bool,
}

/// What `supervisor design` reports of a rig: its design from the rig
/// file's values, as JSON and as the text a person reads.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignReport {
    pub json: serde_json::Value,
    pub text: String,
}

/// A rig's design, as its source derives it from the rig file, and the
/// design tools `supervisor design` offers for it.
pub trait RigDesign {
    /// The flags `supervisor design` takes for this kind beyond `--rig`,
    /// `--json`, `--out` and `--plot` ([`NoOptions`] for none). Each
    /// kind names its own: the command line holds every kind's at once.
    type DesignOptions: KindOptions;

    /// Whether the design draws a figure, for `--plot`.
    const DRAWS: bool = false;

    /// The design report, or why this rig file has none.
    fn design_report(&self) -> anyhow::Result<DesignReport>;

    /// The built-in controller as a controller file's text, for `supervisor
    /// design --out FILE`; `None` where the rig writes none.
    fn controller_file(&self) -> anyhow::Result<Option<String>> {
        Ok(None)
    }

    /// Where a user finds what a `supervisor design` flag this kind does
    /// not take would have given (appended to the refusal), e.g. "; `supervisor
    /// tune --plot` draws …".
    fn elsewhere(_flag: &str) -> &'static str {
        ""
    }

    /// Refuses, before anything is designed, options that do not go
    /// together or with the files `wants` asks for, and bad values.
    fn check_design(
        &self,
        _options: &Self::DesignOptions,
        _wants: DesignWants,
    ) -> anyhow::Result<()> {
        Ok(())
    }

    /// The design `options` ask for: its report, its controller file where
    /// `wants` asks for one and it makes one, and its figure where asked;
    /// `progress` hears what is under way (a design may take a minute).
    fn design(
        &self,
        _options: &Self::DesignOptions,
        wants: DesignWants,
        _progress: &mut dyn DesignProgress,
    ) -> anyhow::Result<Design> {
        Ok(Design {
            report: self.design_report()?,
            controller_file: match wants.controller_file {
                true => self.controller_file()?,
                false => None,
            },
            figure: None,
        })
    }
}

/// What a design reports of its progress while it runs.
pub trait DesignProgress {
    /// What is under way now.
    fn message(&mut self, what: &str);

    /// The next part of a design of several parts begins.
    fn step(&mut self, what: &str) {
        self.message(what)
    }
}

/// A closure hears every message.
impl<F: FnMut(&str)> DesignProgress for F {
    fn message(&mut self, what: &str) {
        self(what)
    }
}

/// Which files `supervisor design` was asked to write.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DesignWants {
    /// `--out FILE`.
    pub controller_file: bool,
    /// `--plot FILE.png`.
    pub figure: bool,
}

/// A design as `supervisor design` writes and prints it.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    pub report: DesignReport,
    /// The controller file's text, where one was asked for and the design
    /// makes one.
    pub controller_file: Option<String>,
    pub figure: Option<crate::figure::Figure>,
}

/// A kind's own flags of a `supervisor` command (`design`, `tune`).
pub trait KindOptions: clap::Args + Clone + Debug + Default + Send + Sync + 'static {
    /// The flags given, as the command line names them (`--alpha`).
    fn given(&self) -> Vec<&'static str>;
}

/// The options of a kind whose command takes none.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
#[group(skip)]
pub struct NoOptions {}

impl KindOptions for NoOptions {
    fn given(&self) -> Vec<&'static str> {
        Vec::new()
    }
}

/// A rig kind and the samples its processes exchange.
pub trait RigSamples: Clone + Debug + Send + Sync + 'static {
    const KIND: RigKind;
    const TOPICS: Topics;
    const SENSOR_CLOCK: SensorClock;
    const STATE_NUMBERING: StateNumbering;
    type State: StateSample;
    type Measurement: MeasurementSample + layout::SampleLayout;
    type Command: CommandSample + layout::SampleLayout;
    /// Run-time parameters of the controller ([`NoParam`] if none).
    type Param: Sample;
}

/// What is recorded and shown of a rig's ticks: the columns of its row,
/// which are flags, its charts and channels, and the timestamps of a
/// sample's path (the hops).
pub trait RigRecording: RigSamples {
    /// The recording's columns, one row per tick (the first is `t_s`);
    /// telemetry carries the same values.
    const COLUMNS: &'static [&'static str];
    /// Columns that hold a flag (0 or 1).
    const FLAGS: &'static [&'static str];
    /// The flag that says the amplifiers are in their safe state.
    const SAFE_FLAG: Option<&'static str>;
    /// What a monitor draws.
    const CHARTS: &'static [Chart];
    /// [`COLUMNS`](RigRecording::COLUMNS) by topic, for MCAP and live
    /// views: each column but `t_s` in exactly one.
    const CHANNELS: &'static [Channel];

    /// Fills `out[..COLUMNS.len()]` with the row of tick `t_s`; what is
    /// missing is NaN.
    fn row(
        &self,
        t_s: f64,
        s: &Self::State,
        m: Option<&Self::Measurement>,
        c: Option<&Self::Command>,
        out: &mut [f64],
    );
    /// The command `s` says is applied.
    fn applied(s: &Self::State) -> Applied;
    fn measurement_stamps(m: &Self::Measurement) -> MeasurementStamps;
    fn command_stamps(c: &Self::Command) -> CommandStamps;
}

/// How well a rig is held: what [`judge`] scores, and when it is back
/// after a fault.
pub trait RigScoring: RigSamples {
    /// The tick's [`Tracking`].
    fn tracking(&self, s: &Self::State, c: &Self::Command) -> Tracking;

    /// The same from a recorded row of [`RigRecording::COLUMNS`] (a
    /// recording's row, whose command may be missing).
    fn row_tracking(&self, row: &[f64]) -> Tracking;

    /// Back after a fault: the position within this of its reference (m).
    fn recovery_band_m(&self) -> f64;
}

/// What a run may set on a rig: `--reference`/`ctl setpoint` and
/// `--force`/`ctl force`.
pub trait RigLimits {
    /// The open interval a reference may take, m; `None`: the rig takes none.
    fn reference_range(&self) -> Option<(f64, f64)> {
        None
    }
    /// The largest external force the rig accepts, N; `None`: it takes none.
    fn force_limit(&self) -> Option<f64> {
        None
    }
}

/// A rig kind: what the runtime needs to run it in processes, in either
/// clock, with what the supervisor records ([`RigRecording`]), scores
/// ([`RigScoring`]), accepts ([`RigLimits`]), designs ([`RigDesign`]) and
/// tells a controller ([`interface::RigInterface`]) of it.
pub trait Rig:
    RigSamples
    + RigRecording
    + RigScoring
    + RigLimits
    + RigDesign
    + interface::RigInterface
    + serde::Serialize
{
    type Plant: Plant<Self> + Send;
    type Sensors: Sensors<Self>;
    /// `Send`: a controller loaded by a switch is made off the loop.
    type Controller: Controller<Self> + Send;

    /// The tick of plant, sensors and controller, ns.
    fn period_ns(&self) -> u64;
    /// The same, s: a row's time is its tick times it.
    fn period_s(&self) -> f64;
    /// The amplifier's switching period (the suspension's chopper), s;
    /// `None`: it follows every command.
    fn amplifier_period_s(&self) -> Option<f64> {
        None
    }
    /// The rig file's `[rig] name`.
    fn name(&self) -> &str;
    /// How the supervisor watches and restarts the children.
    fn supervision(&self) -> SupervisionSection {
        SupervisionSection::default()
    }
    /// Where the children run in real time, if the rig file says.
    fn realtime(&self) -> Option<RealtimeSection> {
        None
    }
    /// What the supervisor sends the controller of a plain run with
    /// `choice` before it starts (the push-pull axis: the PD law of its
    /// design, unless a gains file gives one); `None`: nothing.
    fn initial_param(&self, _choice: &ControllerChoice) -> Option<Self::Param> {
        None
    }
    /// A command answering a state more than this many ticks old is
    /// dropped and the plant goes to its safe state; `None`: the plant's
    /// amplifier model has a watchdog of its own.
    fn watchdog_ticks(&self) -> Option<u64>;
    /// The drive before the supervisor's first one arrives.
    fn initial_drive(&self) -> Drive {
        Drive::default()
    }
    fn plant(&self) -> Self::Plant;
    /// `seed`: overrides the rig file's noise seed.
    fn sensors(&self, seed: Option<u64>) -> Self::Sensors;
    /// The controller, or why it cannot run on this rig (checked before
    /// the stack starts).
    fn controller(&self, choice: &ControllerChoice) -> anyhow::Result<Self::Controller>;
}

/// The plant side of one tick: commands arrive, the state is published,
/// the physics is integrated to the next tick.
pub trait Plant<R: Rig> {
    /// A command newer than any before has arrived (at `now_ns`).
    fn receive(&mut self, c: &R::Command, now_ns: u64);
    /// The newest command has grown older than [`Rig::watchdog_ticks`].
    fn expire(&mut self);
    /// The state of tick `t`, numbered `seq`, published at `now_ns`.
    fn state(&mut self, seq: u64, t: &PlantTick, drive: &Drive, now_ns: u64) -> R::State;
    /// Integrates to the next tick.
    fn advance(&mut self, drive: &Drive);
    /// Whether a command received at the start of tick `k` can act before
    /// tick `k + 1`. Between such ticks receiving only replaces the newest
    /// command, so a loop may hand over just the newest one (the
    /// suspension's chopper reads it only when it latches). Every tick
    /// unless a plant says otherwise.
    fn reads_command_at(&self, _k: u64) -> bool {
        true
    }
}

/// The sensors: one reading of a state.
pub trait Sensors<R: Rig> {
    /// Reads `s` as measurement `seq` at `now_ns`.
    fn measure(&mut self, seq: u64, s: &R::State, now_ns: u64) -> R::Measurement;
}

/// The controller: steps every measurement in order and answers the newest.
pub trait Controller<R: Rig> {
    /// A parameter sample from the supervisor.
    fn param(&mut self, _p: &R::Param) {}
    /// Steps the law with `m`.
    fn step(&mut self, m: &R::Measurement, drive: &Drive);
    /// The command answering `m`, the last measurement stepped.
    fn command(
        &self,
        m: &R::Measurement,
        drive: &Drive,
        t_receive_ns: u64,
        t_publish_ns: u64,
    ) -> R::Command;
    /// No measurement for too long: the command that asks for the safe
    /// state, numbered `seq`.
    fn stale(&mut self, seq: u64, now_ns: u64) -> R::Command;
    /// Anything to say once the loop has ended (never said inside it).
    fn report(&self) -> Option<String> {
        None
    }
}

crate::sample_layout!(Drive {
    tick: u64,
    t_sim_ns: u64,
    reference_m: f64,
    force_n: f64,
    stop: u32,
    _pad: u32,
});

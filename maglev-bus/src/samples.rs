//! The sample types of the stack itself (loop statistics, telemetry); the
//! rigs' samples are each rig's own, in `maglev::rigs`.
//!
//! All are `#[repr(C)]`, fixed size and `Copy`, so iceoryx2 moves them
//! zero-copy. Timestamps are CLOCK_MONOTONIC nanoseconds (`*_ns`, 0 = not
//! taken); `t_sim_ns` is simulated time since the start of the run, the same
//! in real time and in lock-step.

use iceoryx2::prelude::ZeroCopySend;

pub use maglev::rigs::Drive;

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

/// The longest controller file path a [`ControllerSwitch`] carries.
pub const SWITCH_PATH: usize = 496;

/// Supervisor → controller: switch to the controller file at `path` (a
/// checked snapshot in the stack's root) from measurement `from_seq` on
/// (`supervisor ctl controller load`, `ctl set`).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("maglev::ControllerSwitch")]
#[repr(C)]
pub struct ControllerSwitch {
    /// The switch's number in the run, from 1.
    pub n: u64,
    pub from_seq: u64,
    pub len: u32,
    pub _pad: u32,
    pub path: [u8; SWITCH_PATH],
}

impl ControllerSwitch {
    /// `None` for a path longer than [`SWITCH_PATH`] bytes.
    pub fn new(n: u64, from_seq: u64, path: &str) -> Option<ControllerSwitch> {
        let bytes = path.as_bytes();
        let mut s = ControllerSwitch {
            n,
            from_seq,
            len: u32::try_from(bytes.len()).ok()?,
            _pad: 0,
            path: [0; SWITCH_PATH],
        };
        s.path.get_mut(..bytes.len())?.copy_from_slice(bytes);
        Some(s)
    }

    /// The path, if it is UTF-8.
    pub fn path(&self) -> Option<&str> {
        let n = (self.len as usize).min(SWITCH_PATH);
        std::str::from_utf8(&self.path[..n]).ok()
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

/// Values a telemetry sample carries: the columns of the rig's recording.
pub const TELEMETRY_VALUES: usize = crate::join::MAX_COLUMNS;

/// Supervisor → monitors and recorders, decimated (100 Hz): the newest row
/// it has joined (the rig's recording columns, `values[0]` is `t_s`), the
/// process table and the latest latency summary.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maglev::Telemetry")]
#[repr(C)]
pub struct Telemetry {
    pub seq: u64,
    /// [`maglev::rig::RigKind::code`] of the rig: it names the values.
    pub kind: u32,
    /// How many of `values` are the rig's columns.
    pub len: u32,
    pub values: [f64; TELEMETRY_VALUES],
    /// [`proc_state`] of the run: 0 running, 2 stopping.
    pub run_state: u32,
    pub _pad: u32,
    /// When the supervisor published it: [`crate::clock::unix_now_ns`] on
    /// its host (0: not stamped). A remote client's receipt minus this is
    /// the whole way from the stack to it.
    pub published_unix_ns: u64,
    /// plant-proc, sensor-proc, control-proc.
    pub procs: [ProcInfo; 3],
    /// See [`TELEMETRY_LATENCY`].
    pub latency: [LatencyBrief; 5],
    /// How many events the run has had (faults, restarts, refused
    /// commands, controller switches), and the newest, as text.
    pub events: u64,
    pub event_len: u32,
    pub _pad2: u32,
    pub event: [u8; TELEMETRY_EVENT],
}

/// The longest event text a [`Telemetry`] sample carries, bytes.
pub const TELEMETRY_EVENT: usize = 240;

impl Default for Telemetry {
    fn default() -> Self {
        Telemetry {
            seq: 0,
            kind: 0,
            len: 0,
            values: [f64::NAN; TELEMETRY_VALUES],
            run_state: 0,
            _pad: 0,
            published_unix_ns: 0,
            procs: [ProcInfo::default(); 3],
            latency: [LatencyBrief::default(); 5],
            events: 0,
            event_len: 0,
            _pad2: 0,
            event: [0; TELEMETRY_EVENT],
        }
    }
}

impl Telemetry {
    /// Sets the event count and the newest event's text, cut at a
    /// character boundary to [`TELEMETRY_EVENT`] bytes.
    pub fn set_event(&mut self, count: u64, text: &str) {
        let mut n = text.len().min(TELEMETRY_EVENT);
        while !text.is_char_boundary(n) {
            n -= 1;
        }
        self.events = count;
        self.event[..n].copy_from_slice(&text.as_bytes()[..n]);
        self.event[n..].fill(0);
        self.event_len = n as u32;
    }

    /// The newest event's text, if there is one.
    pub fn event(&self) -> Option<&str> {
        let n = (self.event_len as usize).min(TELEMETRY_EVENT);
        (n > 0).then(|| std::str::from_utf8(&self.event[..n]).ok())?
    }

    /// Run time of the row, s.
    pub fn t_s(&self) -> f64 {
        self.values[0]
    }

    /// The rig's values.
    pub fn values(&self) -> &[f64] {
        &self.values[..(self.len as usize).min(TELEMETRY_VALUES)]
    }
}

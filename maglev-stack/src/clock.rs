//! The three clocks a run can be driven by.

use maglev_runtime::child::ClockMode;

/// `supervisor run --clock`: what drives the rig's time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RunClock {
    /// Four processes on absolute deadlines of the monotonic clock.
    Realtime,
    /// Four processes, one tick at a time, as fast as the machine allows.
    Lockstep,
    /// One process: the same rig code stepped in the supervisor, in the
    /// lock-step order, with a recording byte-identical to `lockstep`'s.
    /// No bus: no monitor, no ctl. The mode for sweeps.
    Sim,
}

impl RunClock {
    pub fn as_str(self) -> &'static str {
        match self {
            RunClock::Realtime => "realtime",
            RunClock::Lockstep => "lockstep",
            RunClock::Sim => "sim",
        }
    }

    /// The clock the child processes run in; `None`: there are none.
    pub fn children(self) -> Option<ClockMode> {
        match self {
            RunClock::Realtime => Some(ClockMode::Realtime),
            RunClock::Lockstep => Some(ClockMode::Lockstep),
            RunClock::Sim => None,
        }
    }
}

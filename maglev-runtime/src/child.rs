//! What the three child processes of a stack share: their command line,
//! the start handshake with the supervisor, dying with it, and the
//! statistics their loops publish.
//!
//! Handshake: a child creates all its ports, prints `READY` on stdout and
//! waits for `START <epoch_ns>` on stdin. The supervisor starts the run only
//! when every child is ready, so no sample of tick 0 is lost, and hands all
//! of them one epoch on the monotonic clock for their absolute deadlines.

use maglev_bus::clock::Tick;
use maglev_bus::samples::{LoopStats, Trigger};
use maglev_bus::{BusNode, RtMode, Topic, Tx};
use std::io::{BufRead, Write};

pub const READY_LINE: &str = "READY";
pub const START_WORD: &str = "START";

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockMode {
    /// Absolute deadlines on the monotonic clock.
    Realtime,
    /// One sensor tick at a time, as fast as the machine allows.
    Lockstep,
}

impl ClockMode {
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::Realtime => "realtime",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

/// The command line every child process takes; the supervisor builds it.
#[derive(Debug, Clone, clap::Parser)]
pub struct ChildArgs {
    /// Built-in rig name or path to a rig file.
    #[arg(long, default_value = "suspension")]
    pub rig: String,
    /// Stack name: selects the iceoryx2 prefix and root path.
    #[arg(long, default_value = "maglev")]
    pub name: String,
    #[arg(long, value_enum, default_value_t = ClockMode::Realtime)]
    pub clock: ClockMode,
    /// Noise seed (sensor-proc); default: the rig file's.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Real-time setup: off, warn (say what failed and go on), strict (refuse).
    #[arg(long, default_value = "warn")]
    pub rt: RtMode,
    /// SCHED_FIFO priority of the loop thread.
    #[arg(long)]
    pub priority: Option<i32>,
    /// CPU to pin the loop thread to.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// How control-proc's loop is woken (the others run on their timer).
    #[arg(long, value_enum, default_value_t = Trigger::Event)]
    pub trigger: Trigger,
    /// Controller file (control-proc on the bearing rig).
    #[arg(long)]
    pub controller: Option<String>,
}

/// What [`start`] hands the loop.
#[derive(Debug, Clone, Copy)]
pub struct Started {
    pub epoch_ns: u64,
    /// [`maglev_bus::samples::rt_bits`] the real-time setup achieved.
    pub rt: u32,
}

/// Says, after a real-time loop, how many deadlines host stalls swallowed
/// (the rig's time stood still through them); nothing if none.
pub fn report_frozen(process: &str, frozen_ticks: u64, period_ns: u64) {
    if frozen_ticks > 0 {
        eprintln!(
            "{process}: host stalls swallowed {frozen_ticks} deadlines: the rig's time stood still for {:.1} ms",
            (frozen_ticks * period_ns) as f64 * 1e-6
        );
    }
}

/// Once all ports exist: the real-time setup of the calling (loop) thread,
/// then the handshake. Setting up first makes a refusal under `--rt strict`
/// fail the start, before the supervisor starts the run.
pub fn start(args: &ChildArgs, process: &str) -> anyhow::Result<Started> {
    let outcome = maglev_bus::rt::apply_rt_outcome(args.rt, args.priority, args.cpu)?;
    // In lock-step a refusal only makes the run slower beside other load
    // (the supervisor says so with -v); in real time it costs deadlines.
    if args.clock == ClockMode::Realtime {
        for w in &outcome.warnings {
            eprintln!("{process}: {w}");
        }
    }
    let epoch_ns = ready_and_wait_for_start()?;
    Ok(Started {
        epoch_ns,
        rt: outcome.achieved,
    })
}

/// A loop's statistics and their publisher: the loop records into
/// [`StatsPublisher::stats`] every tick and calls [`StatsPublisher::tick`],
/// which publishes every `every` ticks (a few times a second) and never
/// allocates.
pub struct StatsPublisher {
    tx: Tx<LoopStats>,
    pub stats: Box<LoopStats>,
    every: u64,
    ticks: u64,
}

impl StatsPublisher {
    pub fn new(
        node: &BusNode,
        topic: Topic<LoopStats>,
        trigger: Trigger,
        every: u64,
    ) -> anyhow::Result<Self> {
        Ok(StatsPublisher {
            tx: node.publisher(topic)?,
            stats: Box::new(LoopStats::new(trigger)),
            every: every.max(1),
            ticks: 0,
        })
    }

    pub fn tick(&mut self) -> anyhow::Result<()> {
        self.ticks += 1;
        if self.ticks.is_multiple_of(self.every) {
            self.publish()?;
        }
        Ok(())
    }

    /// A timer loop woke for `t`: its wake-up latency, and the deadlines
    /// it swallowed as misses.
    pub fn woke(&mut self, t: &Tick) {
        self.stats
            .wakeup
            .record(t.woke_ns.saturating_sub(t.scheduled_ns));
        self.stats.wakeup.misses += t.missed;
    }

    /// A timer loop finished the work of `t`: its compute time, a miss if
    /// it ran past the next deadline; publishes when due.
    pub fn done(&mut self, t: &Tick, period_ns: u64) -> anyhow::Result<()> {
        let now = maglev_bus::monotonic_ns();
        self.stats.compute.record(now.saturating_sub(t.woke_ns));
        if now > t.scheduled_ns + period_ns {
            self.stats.compute.record_miss();
        }
        self.tick()
    }

    pub fn publish(&mut self) -> anyhow::Result<()> {
        self.stats.seq += 1;
        self.tx.send(&self.stats)?;
        Ok(())
    }
}

/// Asks the kernel to kill this process when the supervisor dies, so that
/// no child outlives its stack: SIGKILL, which also ends a child that is
/// stopped (SIGSTOP, a debugger) and could never act on a SIGTERM. What
/// it leaves in shared memory the next start of the name, or `clean`,
/// reclaims.
pub fn die_with_parent() {
    // SAFETY: prctl with PR_SET_PDEATHSIG takes a signal number only.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong);
    }
}

/// Prints `READY` and blocks until the supervisor sends `START <epoch_ns>`.
pub fn ready_and_wait_for_start() -> anyhow::Result<u64> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{READY_LINE}")?;
    out.flush()?;
    let mut line = String::new();
    let n = std::io::stdin().lock().read_line(&mut line)?;
    if n == 0 {
        anyhow::bail!("the supervisor closed stdin before starting the run: nothing to do");
    }
    parse_start(&line)
}

pub fn parse_start(line: &str) -> anyhow::Result<u64> {
    let mut words = line.split_whitespace();
    match (
        words.next(),
        words.next().map(str::parse::<u64>),
        words.next(),
    ) {
        (Some(START_WORD), Some(Ok(epoch)), None) => Ok(epoch),
        _ => anyhow::bail!(
            "expected '{START_WORD} <epoch_ns>' from the supervisor, got '{}'",
            line.trim()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn start_line_parses_and_garbage_is_refused() {
        assert_eq!(parse_start("START 123\n").unwrap(), 123);
        assert!(parse_start("START\n").is_err());
        assert!(parse_start("GO 1\n").is_err());
        assert!(parse_start("START 1 2\n").is_err());
        assert!(parse_start("START -1\n").is_err());
    }
}

//! `supervisor run`: checks every input, starts the three children, drives
//! the run in real time or lock-step, records it, serves `ctl` and the
//! monitors, restarts what dies, and removes every file of the stack when
//! it ends, however it ends. One driver for every rig.

use crate::clock::RunClock;
use crate::ctl::{decide, Change, Limits};
use crate::exit::{Exit, WithExit};
use crate::launch::{check_binaries, ChildConfig, Children, CHILDREN};
use crate::output::json_number;
use crate::placement::{
    allowed_cpus, check_cores, choose_cores, cores_of_others, lockstep_placement, placement,
    PinnedThread, Placement,
};
pub use crate::record::{events_path, RowObserver};
use crate::record::{Delivery, Recorder, RunInfo};
use crate::switching::Running;
use crate::watch::{Action, Watch};
use anyhow::{bail, Context};
use maglev::rig::SupervisionSection;
use maglev::rigs::reference::{InProcess, TickSamples};
use maglev::rigs::{CommandSample, ControllerChoice, Rig, Sample};
use maglev::spec::{duration_ticks, Dimension, Profile};
use maglev_bus::bus::{
    CONTROLLER_SWITCH, CONTROL_STATS, DRIVE, PLANT_STATS, SENSOR_STATS, TELEMETRY,
};
use maglev_bus::ctl::{CtlResponse, CtlServer};
use maglev_bus::hops::Hops;
use maglev_bus::join::{Joiner, Row, MAX_COLUMNS};
use maglev_bus::samples::{proc_state, LatencyBrief, ProcInfo, Telemetry};
use maglev_bus::stats::LatencyHistogram;
use maglev_bus::Tx;
use maglev_bus::{
    monotonic_ns, BusNode, Drive, FixedRate, LoopStats, RtMode, StackName, Trigger, Wake,
};
use maglev_runtime::child::ClockMode;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The command line of `supervisor run`, before checking.
#[derive(Debug, Clone)]
pub struct RunArgs {
    pub rig: String,
    pub name: String,
    pub clock: RunClock,
    pub duration: Option<f64>,
    pub reference: Option<String>,
    pub force: Option<String>,
    pub record: Option<PathBuf>,
    pub seed: Option<u64>,
    pub rt: RtMode,
    pub bin_dir: PathBuf,
    /// How control-proc is woken in real time.
    pub trigger: Trigger,
    /// `--cores`: overrides the rig file's `realtime.cores`.
    pub cores: Option<Vec<usize>>,
    /// `--priority`: overrides the rig file's `realtime.priority`.
    pub priority: Option<i32>,
    /// `--controller`: the controller file control-proc runs, where the
    /// rig takes one.
    pub controller: Option<String>,
    /// `--controller-cmd`: a controller of one's own, a shell command the
    /// supervisor starts in control-proc's place.
    pub controller_cmd: Option<String>,
    /// `--foxglove`: a `supervisor bridge` serves the telemetry here.
    pub foxglove: Option<std::net::SocketAddr>,
    /// `--foxglove-origin`: the `supervisor bridge` flags that let other
    /// web pages open that view (the bridge's `Origins::flags`).
    pub foxglove_origins: Vec<String>,
    /// `--zenoh-listen`/`--zenoh`: a `supervisor bridge` serves the stack
    /// to remote clients, started with these flags of its own (the
    /// bridge's `ZenohArgs::flags`).
    pub zenoh: Option<Vec<String>>,
    /// `--pid-file`: written once the run holds its stack's name, removed
    /// at its end.
    pub pid_file: Option<PathBuf>,
}

/// How long the lock-step supervisor, alone on its core, polls without
/// yielding: longer than the children's work of a tick.
pub const LOCKSTEP_SPIN: Duration = Duration::from_micros(200);

/// The supervisor's loop in real time, which sends the drive: 1 kHz.
pub const REALTIME_DRIVE_PERIOD_NS: u64 = 1_000_000;

/// How long one lock-step tick may take before the run is declared stalled.
pub const LOCKSTEP_STALL: Duration = Duration::from_secs(10);

/// A run whose every input has been checked.
#[derive(Debug, Clone)]
pub struct RunPlan<R: Rig> {
    pub args: RunArgs,
    pub rig: R,
    pub stack: StackName,
    pub reference: Profile,
    pub force: Profile,
    /// Ticks to run; `None`: until stopped.
    pub ticks: Option<u64>,
    /// The cores of the run (flags, else the rig file; may be empty).
    pub cores: Vec<usize>,
    /// Where the children run in real time (lock-step ignores it).
    pub placement: Placement,
    /// How the children are watched and restarted in real time (the rig
    /// file's).
    pub supervision: SupervisionSection,
    /// Children to kill during a real-time run, in the order of their
    /// times (`supervisor soak`); none for a plain run.
    pub faults: Vec<Fault>,
    /// The subcommand running it, for the stack's info file (`run`,
    /// `latency`, `soak`).
    pub command: &'static str,
}

/// A `SIGKILL` of one child at a run time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    pub at_s: f64,
    /// Index into [`CHILDREN`].
    pub child: usize,
}

/// `--controller-cmd`: a command, in a clock with processes, instead of
/// control-proc's controller.
fn check_controller_cmd(cmd: &str, args: &RunArgs) -> anyhow::Result<()> {
    if cmd.trim().is_empty() {
        bail!("--controller-cmd: the command is empty; give the command that starts your controller, e.g. 'python3 my_controller.py'");
    }
    if args.clock == RunClock::Sim {
        bail!("--controller-cmd: a --clock sim run is one process with no bus for a controller of one's own to join; use --clock lockstep (reproducible bit for bit) or --clock realtime");
    }
    if args.controller.is_some() {
        bail!("--controller-cmd and --controller: the command runs in control-proc's place, and control-proc is what runs a controller file; give the file to your command instead");
    }
    Ok(())
}

/// Checks everything a user can get wrong, before anything starts.
pub fn plan<R: Rig>(rig: R, args: RunArgs) -> anyhow::Result<RunPlan<R>> {
    let stack = StackName::new(&args.name)?;
    let kind = R::KIND.as_str();
    // A profile faster than half the rate it is sampled at would be seen
    // as another: the rig's rate in lock-step and sim, the drive's 1 kHz
    // (the supervisor's loop) in real time.
    let rig_rate_hz = 1.0 / rig.period_s();
    let rate_hz = match args.clock {
        RunClock::Realtime => rig_rate_hz.min(1e9 / REALTIME_DRIVE_PERIOD_NS as f64),
        RunClock::Lockstep | RunClock::Sim => rig_rate_hz,
    };
    let reference = match (&args.reference, rig.reference_range()) {
        (Some(_), None) => bail!(
            "--reference: the {kind} rig takes no reference (its controller's reference is its own)"
        ),
        (Some(s), Some((lo, hi))) => {
            let p = Profile::parse(s, Dimension::Length).context("--reference")?;
            p.check_within("--reference", lo, hi, "mm", 1e-3).context(
                "the reference must lie inside the gap, between the magnet face and the support",
            )?;
            p.check_sampled(&format!("--reference {s}"), rate_hz)?;
            p
        }
        (None, _) => Profile::Const(rig.initial_drive().reference_m),
    };
    let force = match (&args.force, rig.force_limit()) {
        (Some(_), None) => {
            bail!("--force: the {kind} rig takes no external force (its disturbances are in its rig file)")
        }
        (Some(s), Some(_)) => {
            let p = Profile::parse(s, Dimension::Force).context("--force")?;
            let limits = Limits::of(&rig);
            let (min, max) = p.range();
            for v in [min, max] {
                limits
                    .check_force(v)
                    .map_err(|e| anyhow::anyhow!("--force {s}: {e}"))?;
            }
            p.check_sampled(&format!("--force {s}"), rate_hz)?;
            p
        }
        (None, _) => Profile::Const(0.0),
    };
    if let Some(p) = &args.record {
        crate::record::Format::of(p)?;
    }
    let ticks = args
        .duration
        .map(|d| duration_ticks("--duration", d, rig.period_s(), rig.period_ns()))
        .transpose()?;
    if (args.foxglove.is_some() || args.zenoh.is_some()) && args.clock == RunClock::Sim {
        let flag = if args.foxglove.is_some() {
            "--foxglove"
        } else {
            "--zenoh-listen"
        };
        bail!("{flag}: a --clock sim run has no telemetry to serve (one process, no bus); --clock lockstep records the same and serves it");
    }
    let from_rig = rig.realtime();
    let realtime = args.clock == RunClock::Realtime && args.rt != RtMode::Off;
    let cores = match (&args.cores, &from_rig) {
        (Some(c), _) => c.clone(),
        // Strict: the rig file's cores are held to what --cores is.
        (None, Some(r)) if realtime && args.rt == RtMode::Strict => {
            check_cores("the rig file's realtime.cores (--rt strict)", &r.cores)?;
            r.cores.clone()
        }
        // The rig file's cores are a wish for a typical machine: on one
        // without them, run on what there is and say so.
        (None, Some(r)) if realtime => {
            let allowed = allowed_cpus();
            let usable: Vec<usize> = r
                .cores
                .iter()
                .copied()
                .filter(|c| allowed.contains(c))
                .collect();
            if usable.len() < r.cores.len() {
                tracing::warn!(
                    "the rig's realtime.cores {:?} are not all usable here (allowed: {allowed:?}); using {usable:?}",
                    r.cores
                );
            }
            usable
        }
        _ => Vec::new(),
    };
    let priority = match args.rt {
        RtMode::Off => None,
        _ => Some(
            args.priority
                .or(from_rig.map(|r| r.priority))
                .unwrap_or(crate::placement::DEFAULT_PRIORITY),
        ),
    };
    if let Some(p) = priority.filter(|p| !(1..=99).contains(p)) {
        bail!("--priority {p} is not a SCHED_FIFO priority: use 1 to 99");
    }
    let placement = placement(&cores, priority);
    if let Some(cmd) = &args.controller_cmd {
        check_controller_cmd(cmd, &args)?;
    }
    // A controller the rig refuses (a missing or bad file) is refused
    // here, before any process starts; with the sim clock, by the loop's
    // own making of it, before its first tick (a design is made once).
    if args.clock != RunClock::Sim {
        if args.controller_cmd.is_none() {
            rig.controller(&ControllerChoice {
                file: args.controller.clone(),
            })?;
        }
        check_binaries(&args.bin_dir)?;
    }
    let supervision = rig.supervision();
    Ok(RunPlan {
        args,
        rig,
        stack,
        reference,
        force,
        ticks,
        cores,
        placement,
        supervision,
        faults: Vec::new(),
        command: "run",
    })
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// The rig file's name.
    pub rig: String,
    pub clock: Option<RunClock>,
    /// Sample period, ns (the budget of an answer).
    pub period_ns: u64,
    pub rows: u64,
    pub incomplete_rows: u64,
    /// The largest |value| of each recorded column, with its name.
    pub peaks: Vec<(&'static str, f64)>,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub overruns: u64,
    pub problems: Vec<String>,
    /// Per-hop latency from the samples' timestamps.
    pub hops: Hops,
    /// The newest statistics of plant, sensor and controller loops.
    pub loops: [Option<Box<LoopStats>>; 3],
    /// The supervisor's own 1 kHz loop (real time).
    pub supervisor_wakeup: Box<LatencyHistogram>,
    /// Faults and recoveries of the children (real time), and refused
    /// commands.
    pub events: Vec<crate::watch::Event>,
    pub refusals: Refusals,
    /// Touch-downs and lifts seen in the rows.
    pub contacts: crate::contacts::Contacts,
}

/// Commands the plant took as a request for its safe state because an
/// output was NaN or infinite ([`CommandSample::fault`], which the plant
/// checks too), seen in the supervisor's copy: an event when a run of them
/// begins and one when the controller's commands are good again.
#[derive(Debug, Clone, Default)]
pub struct Refusals {
    pub total: u64,
    /// The run under way: its first command, the field, how many.
    streak: Option<(u64, &'static str, u64)>,
}

impl Refusals {
    fn see<C: CommandSample>(
        &mut self,
        c: &C,
        period_s: f64,
        events: &mut Vec<crate::watch::Event>,
    ) {
        let seq = c.seq();
        let mut note = |what: String| {
            events.push(crate::watch::Event {
                t_s: seq as f64 * period_s,
                process: crate::launch::CHILDREN[crate::launch::CONTROL_SLOT],
                kind: crate::watch::EventKind::Refused,
                what,
            })
        };
        match (c.fault(), self.streak) {
            (Some(field), None) => {
                self.total += 1;
                self.streak = Some((seq, field, 1));
                note(format!(
                    "command {seq} refused: its {field} is NaN or infinite; the amplifier takes its safe state until a good command comes"
                ));
            }
            (Some(_), Some((first, field, n))) => {
                self.total += 1;
                self.streak = Some((first, field, n + 1));
            }
            (None, Some((first, field, n))) => {
                self.streak = None;
                note(format!(
                    "commands good again from {seq}: {n} refused since command {first} ({field})"
                ));
            }
            (None, None) => {}
        }
    }
}

/// What `supervisor ctl` set, in place of the profiles.
#[derive(Debug, Clone, Copy, Default)]
pub struct Overrides {
    pub reference: Option<f64>,
    pub force: Option<f64>,
}

fn drive<R: Rig>(plan: &RunPlan<R>, tick: u64, stop: bool, ov: &Overrides) -> Drive {
    let t = tick as f64 * plan.rig.period_s();
    Drive {
        tick,
        t_sim_ns: tick.saturating_mul(plan.rig.period_ns()),
        reference_m: ov.reference.unwrap_or_else(|| plan.reference.at(t)),
        force_n: ov.force.unwrap_or_else(|| plan.force.at(t)),
        stop: u32::from(stop),
        _pad: 0,
    }
}

/// CPU use of the children from /proc, averaged over a second: the
/// kernel counts in 10 ms ticks, too coarse for shorter windows.
#[derive(Debug, Default)]
struct CpuMeter {
    /// (pid, ticks, when) of the last look, and the percent it gave.
    last: [Option<(u32, u64, Instant)>; 3],
    percent: [f32; 3],
}

impl CpuMeter {
    fn ticks(pid: u32) -> Option<u64> {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // Fields after the command name, which is in parentheses.
        let rest = stat.rsplit_once(')')?.1;
        let f: Vec<&str> = rest.split_whitespace().collect();
        Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
    }

    fn percent(&mut self, idx: usize, pid: u32) -> f32 {
        let now = Instant::now();
        match self.last[idx] {
            Some((p, _, i0)) if p == pid && now.duration_since(i0) < Duration::from_secs(1) => {}
            Some((p, t0, i0)) if p == pid => {
                if let Some(t1) = Self::ticks(pid) {
                    // SAFETY: sysconf has no preconditions.
                    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
                    let dt = now.duration_since(i0).as_secs_f64();
                    self.percent[idx] = (t1.saturating_sub(t0) as f64 / hz / dt * 100.0) as f32;
                    self.last[idx] = Some((pid, t1, now));
                }
            }
            _ => {
                self.percent[idx] = 0.0;
                self.last[idx] = Self::ticks(pid).map(|t| (pid, t, now));
            }
        }
        self.percent[idx]
    }
}

fn brief(h: &LatencyHistogram) -> LatencyBrief {
    let s = h.summary();
    LatencyBrief {
        count: s.count,
        misses: s.misses,
        p50_us: s.p50_us as f32,
        p99_us: s.p99_us as f32,
        max_us: s.max_us as f32,
        _pad: 0,
    }
}

/// The telemetry sample of the newest row.
fn telemetry<R: Rig>(
    seq: u64,
    r: &Row,
    children: &mut Children,
    restarting: [bool; 3],
    cpu: &mut CpuMeter,
    s: &RunSummary,
) -> Telemetry {
    let mut procs = [ProcInfo::default(); 3];
    for (idx, p) in children.procs.iter_mut().enumerate() {
        let pid = p.child.id();
        p.reap();
        let exited = p.status.is_some();
        procs[idx] = ProcInfo {
            pid,
            state: if restarting[idx] {
                proc_state::RESTARTING
            } else if exited {
                proc_state::EXITED
            } else {
                proc_state::RUNNING
            },
            restarts: p.restarts,
            cpu_percent: if exited { 0.0 } else { cpu.percent(idx, pid) },
        };
    }
    let wake = |i: usize| {
        s.loops[i]
            .as_ref()
            .map_or_else(LatencyBrief::default, |l| brief(&l.wakeup))
    };
    Telemetry {
        seq,
        kind: R::KIND.code(),
        len: r.len as u32,
        values: r.values,
        run_state: 0,
        _pad: 0,
        published_unix_ns: 0,
        procs,
        latency: [
            wake(0),
            wake(1),
            wake(2),
            brief(&s.hops.sensor_to_controller),
            brief(&s.hops.sensor_to_actuator),
        ],
        ..Telemetry::default()
    }
}

/// The supervisor's side of `ctl`, of the monitors and of its terminal.
struct Console {
    server: CtlServer,
    telemetry: Tx<Telemetry>,
    /// Events and status to the terminal, off the loop.
    reporter: crate::status::Reporter,
    overrides: Overrides,
    cpu: CpuMeter,
    last: Row,
    seq: u64,
    /// `--foxglove`: the bridge process beside the stack.
    bridge: Option<crate::launch::BridgeChild>,
    /// What controller runs, and its switches.
    switching: crate::switching::Switching,
    /// The newest event as monitors get it, and how many there were then.
    event_text: String,
    events_shown: usize,
}

/// What a served request asks of the run loop.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Asked {
    Nothing,
    Stop,
    Restart(usize),
}

impl Console {
    /// Answers pending requests. Setpoint and force take effect with the
    /// next drive; stop and restart are the caller's to carry out.
    /// `restart_allowed`: whether a restart of a child may be asked for
    /// now (counting it if so), else the refusal.
    fn serve<R: Rig>(
        &mut self,
        plan: &RunPlan<R>,
        children: &mut Children,
        run_s: f64,
        restart_allowed: &mut dyn FnMut(usize) -> Result<(), String>,
    ) -> anyhow::Result<Asked> {
        let mut asked = Asked::Nothing;
        let limits = Limits::of(&plan.rig);
        let (ov, last, switching) = (&mut self.overrides, &self.last, &mut self.switching);
        // A switch asked now starts with the next measurement.
        let from_seq = (run_s / plan.rig.period_s()).round() as u64 + 1;
        let answer = |r: Result<String, String>| match r {
            Ok(text) => CtlResponse::new(true, &text),
            Err(why) => CtlResponse::new(false, &why),
        };
        self.server.serve(|req| match decide(req, &limits) {
            Err(why) => CtlResponse::new(false, &why),
            Ok(Change::Status(false)) => CtlResponse::new(true, &status_text(plan, children, ov, last, run_s)),
            Ok(Change::Status(true)) => CtlResponse::new(true, &status_json(plan, children, ov, last, run_s)),
            Ok(Change::Setpoint(x)) => {
                ov.reference = Some(x);
                CtlResponse::new(true, &format!("setpoint {:.3} mm", x * 1e3))
            }
            Ok(Change::Force(f)) => {
                ov.force = Some(f);
                CtlResponse::new(true, &format!("force {f:.2} N"))
            }
            Ok(Change::Stop) => {
                asked = Asked::Stop;
                CtlResponse::new(true, "stopping")
            }
            Ok(Change::Restart(_)) if plan.args.clock == RunClock::Lockstep => {
                CtlResponse::new(false, "refused: a lock-step run cannot restart a process (its ring would lose its place); nothing changed")
            }
            Ok(Change::Restart(i)) => match restart_allowed(i) {
                Ok(()) => {
                    asked = Asked::Restart(i);
                    CtlResponse::new(true, &format!("restarting {}", CHILDREN[i]))
                }
                Err(why) => CtlResponse::new(false, &why),
            },
            Ok(Change::Controller) => CtlResponse::new(true, &switching.status()),
            Ok(Change::ControllerLoad(path)) => {
                answer(switching.load(&plan.rig, &path, from_seq, children))
            }
            Ok(Change::Set(path, v)) => {
                answer(switching.set(&plan.rig, &path, v, from_seq, children))
            }
        })?;
        Ok(asked)
    }

    /// `events`: the run's so far, the newest last.
    fn publish<R: Rig>(
        &mut self,
        children: &mut Children,
        restarting: [bool; 3],
        s: &RunSummary,
        events: &[crate::watch::Event],
    ) -> anyhow::Result<Telemetry> {
        self.seq += 1;
        let mut t = telemetry::<R>(self.seq, &self.last, children, restarting, &mut self.cpu, s);
        if let Some(e) = events.last() {
            // Once per new event, not per sample: the text is formatted
            // only when the count moves.
            if events.len() != self.events_shown {
                self.events_shown = events.len();
                self.event_text = format!("{:.3} s {}: {}", e.t_s, e.process, e.what);
            }
            t.set_event(events.len() as u64, &self.event_text);
        }
        t.published_unix_ns = maglev_bus::clock::unix_now_ns();
        self.telemetry.send(&t)?;
        if let Some(why) = self.bridge.as_mut().and_then(|b| b.check()) {
            tracing::warn!("{why}");
        }
        self.reporter.offer(&t);
        Ok(t)
    }
}

/// A column's value as `ctl status` shows it: the name without its unit
/// suffix, the value in the unit a user reads it in.
fn show(name: &str, v: f64, flag: bool) -> String {
    let (base, text) = if flag {
        (name, if v != 0.0 { "yes" } else { "no" }.to_string())
    } else if let Some(b) = name.strip_suffix("_m_s") {
        (b, format!("{v:.4} m/s"))
    } else if let Some(b) = name.strip_suffix("_m") {
        (b, format!("{:.3} mm", v * 1e3))
    } else if let Some(b) = name.strip_suffix("_n") {
        (b, format!("{v:.2} N"))
    } else if let Some(b) = name.strip_suffix("_a") {
        (b, format!("{v:.3} A"))
    } else if let Some(b) = name.strip_suffix("_v") {
        (b, format!("{v:.2} V"))
    } else if let Some(b) = name.strip_suffix("_s") {
        (b, format!("{v:.3} s"))
    } else {
        (name, format!("{v}"))
    };
    format!("{} {text}", base.replace('_', " "))
}

/// The text `supervisor ctl status` prints.
fn status_text<R: Rig>(
    plan: &RunPlan<R>,
    children: &Children,
    ov: &Overrides,
    last: &Row,
    run_s: f64,
) -> String {
    let mut t = format!(
        "stack {}: rig {} ({}), {} clock, running for {:.1} s\n",
        plan.stack,
        plan.rig.name(),
        R::KIND.as_str(),
        plan.args.clock.as_str(),
        run_s
    );
    let values: Vec<String> = R::COLUMNS
        .iter()
        .zip(last.values())
        .skip(1)
        .map(|(name, v)| {
            let mut s = show(name, *v, R::FLAGS.contains(name));
            let set = match *name {
                "reference_m" => ov.reference.is_some(),
                "force_n" => ov.force.is_some(),
                _ => false,
            };
            if set {
                s.push_str(" (set by ctl)");
            }
            s
        })
        .collect();
    t += &values.join(", ");
    t.push('\n');
    for p in &children.procs {
        t += &format!(
            "{:<13} pid {:>7}  {}  restarts {}\n",
            p.name,
            p.child.id(),
            if p.status.is_some() {
                "exited "
            } else {
                "running"
            },
            p.restarts
        );
    }
    t
}

/// A row's values by column name, the flags as booleans.
pub fn values_json(
    columns: &[&str],
    flags: &[&str],
    values: &[f64],
) -> serde_json::Map<String, serde_json::Value> {
    columns
        .iter()
        .zip(values)
        .map(|(name, v)| {
            let value = if flags.contains(name) {
                serde_json::Value::Bool(*v != 0.0)
            } else {
                json_number(*v)
            };
            ((*name).to_string(), value)
        })
        .collect()
}

/// `supervisor ctl status --json`: the same as one JSON object.
fn status_json<R: Rig>(
    plan: &RunPlan<R>,
    children: &Children,
    ov: &Overrides,
    last: &Row,
    run_s: f64,
) -> String {
    let values = values_json(R::COLUMNS, R::FLAGS, last.values());
    let procs: Vec<serde_json::Value> = children
        .procs
        .iter()
        .map(|p| {
            serde_json::json!({
                "name": p.name,
                "pid": p.child.id(),
                "state": if p.status.is_some() { "exited" } else { "running" },
                "restarts": p.restarts,
            })
        })
        .collect();
    serde_json::json!({
        "stack": plan.stack.to_string(),
        "rig": plan.rig.name(),
        "kind": R::KIND.as_str(),
        "clock": plan.args.clock.as_str(),
        "run_s": json_number(run_s),
        "values": values,
        "set_by_ctl": { "reference_m": ov.reference, "force_n": ov.force },
        "procs": procs,
    })
    .to_string()
}

/// What an MCAP recording of `plan` says of its run: lock-step and sim
/// say the same (their samples are the same), the stack only in real time.
pub fn run_info<R: Rig>(plan: &RunPlan<R>) -> RunInfo {
    let a = &plan.args;
    let clock = match a.clock {
        RunClock::Realtime => "realtime",
        RunClock::Lockstep | RunClock::Sim => "lockstep",
    };
    let mut info = RunInfo::new(&plan.rig, "supervisor run", clock);
    info.set(
        "seed",
        a.seed.map_or("the rig file's".into(), |s| s.to_string()),
    )
    .set("reference", a.reference.as_deref().unwrap_or("the rig's"))
    .set("force", a.force.as_deref().unwrap_or("none"))
    .set("controller", a.controller.as_deref().unwrap_or("the rig's"));
    if let Some(d) = a.duration {
        info.set("duration_s", d);
    }
    if a.clock == RunClock::Realtime {
        info.set("stack", &plan.stack);
    }
    info
}

/// The plan's pid file, written now.
fn pid_file<R: Rig>(plan: &RunPlan<R>) -> anyhow::Result<Option<crate::daemon::PidFile>> {
    let path = plan.args.pid_file.clone();
    path.map(crate::daemon::PidFile::create).transpose()
}

/// Runs the plan. The stack's files are removed at the end in every case.
pub fn run<R: Rig>(plan: &RunPlan<R>) -> anyhow::Result<RunSummary> {
    run_observed(plan, None)
}

/// [`run`], with every recorded row also handed to `observe`.
pub fn run_observed<R: Rig>(
    plan: &RunPlan<R>,
    observe: Option<RowObserver<'_>>,
) -> anyhow::Result<RunSummary> {
    let Some(child_clock) = plan.args.clock.children() else {
        return run_sim(plan, observe);
    };
    // Held until after the files are removed (dropped after `_guard`).
    let _lock = crate::launch::reclaim_reporting(&plan.stack)?;
    let _pid = pid_file(plan)?;
    // Removes the stack's files also if run_inner panics.
    let _guard = maglev_bus::CleanOnDrop(&plan.stack);
    // For `supervisor list`, from now until the end.
    let _info = crate::info::publish(&crate::info::StackInfo::here(
        &plan.stack,
        plan.rig.name(),
        R::KIND.as_str(),
        plan.args.clock.as_str(),
        plan.command,
    ))?;
    let beside = match child_clock {
        ClockMode::Realtime => Some(beside_others(plan)?),
        ClockMode::Lockstep => None,
    };
    let result = run_inner(beside.as_ref().unwrap_or(plan), child_clock, observe);
    let cleaned = maglev_bus::clean(&plan.stack);
    let mut summary = result?;
    if let Err(e) = cleaned {
        summary
            .problems
            .push(format!("could not remove the stack's files: {e}"));
    }
    Ok(summary)
}

/// How [`sim_loop`] runs the rig's parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimThreads {
    /// All on the calling thread: for many runs side by side (a sweep).
    One,
    /// The plant on a second thread where that pays: where it reads few
    /// of the commands (the suspension's chopper latches one in ten) and
    /// the process has a second core.
    PlantAhead,
}

/// Steps `plan`'s rig in this process, as `--clock sim` does, with the
/// run's drive, handing each tick's number and samples to `each`; ends
/// after the run's ticks or at Ctrl-C/SIGTERM. Returns the ticks run and
/// what the controller had to say at the end.
pub fn sim_loop<R: Rig>(
    plan: &RunPlan<R>,
    threads: SimThreads,
    mut each: impl FnMut(u64, &TickSamples<R>),
) -> anyhow::Result<(u64, Option<String>)> {
    let choice = ControllerChoice {
        file: plan.args.controller.clone(),
    };
    let mut lp = InProcess::new(&plan.rig, &choice, plan.args.seed)?;
    let overrides = Overrides::default();
    // Without a duration it runs until Ctrl-C, as the others do.
    let go = |k: u64| !(k.is_multiple_of(4096) && maglev_bus::signals::poll_shutdown());
    if threads == SimThreads::PlantAhead && plant_ahead_pays(&plan.rig) {
        let drives = |k| drive(plan, k, false, &overrides);
        return Ok(lp.run_split(plan.ticks, drives, go, each));
    }
    let mut k = 0u64;
    while plan.ticks.is_none_or(|n| k < n) && go(k) {
        let samples = lp.tick(&drive(plan, k, false, &overrides));
        each(k, &samples);
        k += 1;
    }
    Ok((k, lp.report()))
}

/// Whether the plant's own thread speeds `rig` up here: its amplifier
/// reads a command only every few ticks, so the plant runs ahead between
/// them, and there is a core for each thread. Elsewhere the two threads
/// would meet every tick, and a meeting across cores costs about what
/// the tick's physics does.
fn plant_ahead_pays<R: Rig>(rig: &R) -> bool {
    let sparse = rig
        .amplifier_period_s()
        .is_some_and(|p| p >= 2.0 * rig.period_s());
    sparse && super::placement::allowed_cpus().len() >= 2
}

/// `--clock sim`: [`sim_loop`], each row recorded as lock-step records
/// the joined samples.
fn run_sim<R: Rig>(
    plan: &RunPlan<R>,
    observe: Option<RowObserver<'_>>,
) -> anyhow::Result<RunSummary> {
    let _pid = pid_file(plan)?;
    let mut recorder = Recorder::create::<R>(
        plan.args.record.as_deref(),
        &run_info(plan),
        Delivery::Inline,
    )?;
    recorder.observe = observe;
    let started = Instant::now();
    let mut row = Row {
        seq: 0,
        values: [f64::NAN; MAX_COLUMNS],
        len: R::COLUMNS.len(),
    };
    let mut contacts = crate::contacts::Contacts::default();
    let mut events = Vec::new();
    let (ticks, report) = sim_loop(plan, SimThreads::PlantAhead, |k, samples| {
        row.seq = k;
        maglev::rigs::reference::row(&plan.rig, k, samples, &mut row.values);
        contacts.see(&plan.rig, &row, &mut events);
        recorder.row(&row);
    })?;
    recorder.events(&events);
    recorder.finish()?;
    if let Some(r) = report {
        tracing::info!("controller: {r}");
    }
    let period_ns = plan.rig.period_ns();
    Ok(RunSummary {
        rig: plan.rig.name().to_string(),
        clock: Some(RunClock::Sim),
        period_ns,
        rows: recorder.rows,
        peaks: recorder.named_peaks::<R>(),
        sim_time_s: (ticks * period_ns) as f64 * 1e-9,
        wall_time_s: started.elapsed().as_secs_f64(),
        hops: Hops::new(period_ns),
        events,
        contacts,
        ..RunSummary::default()
    })
}

/// The supervisor's thread and its recorder's writer at
/// [`LOCKSTEP_PRIORITY`], as the children are (the policy of `_sched`'s
/// saving comes back after the run), the writer on the supervisor's CPU
/// `cpu` where it has one: there it runs while the supervisor waits,
/// instead of holding up the children on theirs (10 s of the suspension,
/// 15 alternated pairs: CSV 1.04x the unrecorded run against 1.14x
/// unpinned, MCAP 1.09x against 1.21x). A refusal only makes lock-step
/// slower beside other load: it is said at debug level, unless `--rt
/// strict`.
fn lockstep_priority(
    rt: RtMode,
    recorder: &Recorder<'_>,
    cpu: Option<usize>,
) -> anyhow::Result<()> {
    use crate::placement::LOCKSTEP_PRIORITY;
    let set = maglev_bus::rt::set_fifo_priority(LOCKSTEP_PRIORITY).and_then(|()| {
        match (recorder.writer_thread(), cpu) {
            (Some(t), Some(cpu)) => maglev_bus::rt::set_fifo_priority_of(t, LOCKSTEP_PRIORITY)
                .and_then(|()| maglev_bus::rt::pin_thread_to_cpu(t, cpu)),
            (Some(t), None) => maglev_bus::rt::set_fifo_priority_of(t, LOCKSTEP_PRIORITY),
            (None, _) => Ok(()),
        }
    });
    match set {
        Ok(()) => Ok(()),
        Err(e) if rt == RtMode::Strict => {
            Err(e).context("while starting the stack: the supervisor's lock-step priority")
        }
        Err(e) => {
            tracing::debug!("lock-step at the default policy: {e}");
            Ok(())
        }
    }
}

fn run_inner<R: Rig>(
    plan: &RunPlan<R>,
    child_clock: ClockMode,
    observe: Option<RowObserver<'_>>,
) -> anyhow::Result<RunSummary> {
    let delivery = match child_clock {
        ClockMode::Realtime => Delivery::Drop,
        ClockMode::Lockstep => Delivery::Wait,
    };
    let mut recorder =
        Recorder::create::<R>(plan.args.record.as_deref(), &run_info(plan), delivery)?;
    recorder.observe = observe;
    let node = BusNode::new(&plan.stack, "supervisor")?;
    let ports = Ports::<R>::open(&node, child_clock)?;
    let lockstep = match plan.args.rt {
        RtMode::Off => (Placement::default(), None),
        _ => lockstep_placement(&allowed_cpus()),
    };
    let cfg = child_config(plan, child_clock, lockstep.0)?;
    let mut console = Console::open(&node, plan, &cfg)?;
    // Before the children, so that it attaches while they start, and
    // before the supervisor pins itself, so that it does not inherit that.
    console.bridge = start_bridge(plan);
    // After the bridge, which must not inherit the real-time policy.
    let _sched = maglev_bus::rt::SchedRestore::save();
    if child_clock == ClockMode::Realtime {
        supervisor_policy(plan)?;
    }
    let children = Children::start(&plan.args.bin_dir, &cfg, Duration::from_secs(10))?;
    // After the start, so that the children do not inherit the mask.
    let pinned = match (child_clock, lockstep.1) {
        (ClockMode::Lockstep, Some(cpu)) => PinnedThread::pin(cpu),
        _ => None,
    };
    if child_clock == ClockMode::Lockstep && plan.args.rt != RtMode::Off {
        lockstep_priority(plan.args.rt, &recorder, pinned.as_ref().and(lockstep.1))?;
    }
    let stats = [
        node.subscriber(PLANT_STATS, 4)?,
        node.subscriber(SENSOR_STATS, 4)?,
        node.subscriber(CONTROL_STATS, 4)?,
    ];
    let period_ns = plan.rig.period_ns();
    let mut run = Run {
        plan,
        ports,
        stats,
        recorder,
        console,
        children,
        joiner: Joiner::new(&plan.rig),
        summary: RunSummary {
            rig: plan.rig.name().to_string(),
            clock: Some(plan.args.clock),
            period_ns,
            hops: Hops::new(period_ns),
            ..RunSummary::default()
        },
        newest: [None; 3],
        end: plan.ticks.unwrap_or(u64::MAX),
        started: Instant::now(),
    };
    run.begin()?;
    let (outcome, down_at_end) = match child_clock {
        ClockMode::Lockstep => (run.lockstep(pinned.is_some()), [false; 3]),
        ClockMode::Realtime => run.realtime(),
    };
    run.finish(outcome, down_at_end, child_clock)
}

/// The supervisor's ports on a stack's bus: the drive (and the
/// controller's laws) out, the rig's samples in.
struct Ports<R: Rig> {
    drives: maglev_bus::Tx<Drive>,
    params: Option<maglev_bus::Tx<R::Param>>,
    states: maglev_bus::Rx<R::State>,
    measurements: maglev_bus::Rx<R::Measurement>,
    commands: maglev_bus::Rx<R::Command>,
}

impl<R: Rig> Ports<R> {
    fn open(node: &BusNode, clock: ClockMode) -> anyhow::Result<Ports<R>> {
        let drives = maglev_runtime::chain_publisher(node, DRIVE, clock)?;
        let params = match maglev_runtime::param_topic::<R>() {
            Some(t) => Some(node.publisher(t)?),
            None => None,
        };
        let buffer = maglev_bus::bus::SUBSCRIBER_MAX_BUFFER;
        Ok(Ports {
            drives,
            params,
            states: node.subscriber(maglev_runtime::state_topic::<R>(), buffer)?,
            measurements: node.subscriber(maglev_runtime::measurement_topic::<R>(), buffer)?,
            commands: node.subscriber(maglev_runtime::command_topic::<R>(), buffer)?,
        })
    }
}

/// What each child starts from: copies of the rig and controller files
/// taken now (a restart runs the same rig and controller, and `--set`
/// reaches them), the clock, the seed and the placement.
fn child_config<R: Rig>(
    plan: &RunPlan<R>,
    child_clock: ClockMode,
    lockstep: Placement,
) -> anyhow::Result<ChildConfig> {
    let rig_text = maglev::rigs::registry::rig_file_text(&plan.rig)?;
    let controller = match &plan.args.controller {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read the controller file {path}"))?;
            Some(crate::launch::snapshot(
                &plan.stack,
                "controller.toml",
                &text,
            )?)
        }
        None => None,
    };
    let rig_path = crate::launch::snapshot(&plan.stack, "rig.toml", &rig_text)?;
    Ok(ChildConfig {
        name: plan.stack.to_string(),
        clock: child_clock,
        seed: plan.args.seed,
        rt: plan.args.rt.to_string(),
        placement: match child_clock {
            ClockMode::Realtime => plan.placement,
            ClockMode::Lockstep => lockstep,
        },
        trigger: plan.args.trigger,
        controller,
        controller_cmd: match &plan.args.controller_cmd {
            Some(command) => Some(controller_cmd(plan, command, &rig_path, child_clock)?),
            None => None,
        },
        rig: rig_path,
    })
}

impl Console {
    /// The supervisor's ctl server, telemetry and controller switching on
    /// `node`, for a run of `cfg`.
    fn open<R: Rig>(
        node: &BusNode,
        plan: &RunPlan<R>,
        cfg: &ChildConfig,
    ) -> anyhow::Result<Console> {
        let running = match (
            &plan.args.controller_cmd,
            &plan.args.controller,
            &cfg.controller,
        ) {
            (Some(c), _, _) => Running::Command(c.clone()),
            (None, Some(path), Some(snapshot)) => Running::File {
                what: format!("the controller file {path}"),
                snapshot: snapshot.clone(),
            },
            _ => Running::BuiltIn,
        };
        Ok(Console {
            server: CtlServer::new(node)?,
            telemetry: node.publisher(TELEMETRY)?,
            reporter: crate::status::Reporter::start::<R>(plan.args.clock),
            overrides: Overrides::default(),
            cpu: CpuMeter::default(),
            last: Row {
                seq: 0,
                values: [f64::NAN; MAX_COLUMNS],
                len: R::COLUMNS.len(),
            },
            seq: 0,
            bridge: None,
            switching: crate::switching::Switching::new(
                node.publisher(CONTROLLER_SWITCH)?,
                plan.stack.clone(),
                running,
            ),
            event_text: String::new(),
            events_shown: 0,
        })
    }
}

/// `--foxglove` and `--zenoh`: the bridge process beside the stack. One
/// that will not start is said, and the run goes on without it.
fn start_bridge<R: Rig>(plan: &RunPlan<R>) -> Option<crate::launch::BridgeChild> {
    if plan.args.foxglove.is_none() && plan.args.zenoh.is_none() {
        return None;
    }
    let mut serve = Vec::new();
    if let Some(a) = plan.args.foxglove {
        serve.extend(["--foxglove".to_string(), a.to_string()]);
        serve.extend(plan.args.foxglove_origins.iter().cloned());
    }
    serve.extend(plan.args.zenoh.iter().flatten().cloned());
    match crate::launch::BridgeChild::spawn(&plan.stack, &serve) {
        Ok(b) => Some(b),
        Err(e) => {
            tracing::warn!("{e:#}; the run goes on without its bridge");
            None
        }
    }
}

/// The supervisor's real-time policy in real time, taken before the
/// children start: they inherit it, so a restarted child gets through its
/// start ahead of ordinary load on a busy host, then takes its loop's own
/// priority.
fn supervisor_policy<R: Rig>(plan: &RunPlan<R>) -> anyhow::Result<()> {
    if let Some(p) = plan.placement.priority {
        let prio = crate::placement::supervisor_priority(p);
        let outcome = maglev_bus::rt::apply_rt_outcome(plan.args.rt, Some(prio), None)
            .context("while starting the stack: the supervisor's own real-time setup")?;
        for w in &outcome.warnings {
            tracing::warn!("{w}");
        }
    }
    Ok(())
}

/// A run of the stack's processes as the supervisor drives it: its
/// ports, the children, and what it gathers of them.
struct Run<'p, 'o, R: Rig> {
    plan: &'p RunPlan<R>,
    ports: Ports<R>,
    /// The children's loop statistics: plant, sensor, controller.
    stats: [maglev_bus::Rx<LoopStats>; 3],
    recorder: Recorder<'o>,
    console: Console,
    children: Children,
    joiner: Joiner<R>,
    summary: RunSummary,
    /// The newest sequence number seen from plant, sensor and controller.
    newest: [Option<u64>; 3],
    /// The first tick after the run (`u64::MAX`: none).
    end: u64,
    started: Instant,
}

impl<R: Rig> Run<'_, '_, R> {
    /// Every child's ports exist: what the controller starts from, then
    /// the first drive.
    fn begin(&mut self) -> anyhow::Result<()> {
        let plan = self.plan;
        let choice = ControllerChoice {
            file: plan.args.controller.clone(),
        };
        if let (Some(tx), Some(p)) = (&self.ports.params, plan.rig.initial_param(&choice)) {
            tx.send(&p)?;
        }
        self.ports
            .drives
            .send(&drive(plan, 0, false, &self.console.overrides))?;
        Ok(())
    }

    /// Takes what the children published into the joiner, the hops and
    /// the refusals, `with_stats` also their loop statistics (which change
    /// a few times a second: lock-step reads them with its telemetry); the
    /// newest sequence numbers seen.
    fn collect(&mut self, with_stats: bool) -> anyhow::Result<[Option<u64>; 3]> {
        let end = self.end;
        let period_s = self.plan.rig.period_s();
        let joiner = &mut self.joiner;
        let hops = &mut self.summary.hops;
        let seen =
            |slot: &mut Option<u64>, seq: u64| *slot = Some(slot.map_or(seq, |s| s.max(seq)));
        let [n_state, n_meas, n_cmd] = &mut self.newest;
        // The run ends at tick `end - 1`; a supervisor that fell behind
        // may find later ones queued.
        self.ports.states.drain(|s| {
            seen(n_state, s.seq());
            if s.seq() < end {
                hops.state::<R>(s);
                joiner.state(s)
            }
        })?;
        self.ports.measurements.drain(|m| {
            seen(n_meas, m.seq());
            if m.seq() < end {
                hops.measurement::<R>(m);
                joiner.measurement(m)
            }
        })?;
        let (refusals, events) = (&mut self.summary.refusals, &mut self.summary.events);
        self.ports.commands.drain(|c| {
            seen(n_cmd, c.seq());
            if c.seq() < end {
                hops.command::<R>(c);
                refusals.see(c, period_s, events);
                joiner.command(c)
            }
        })?;
        if with_stats {
            for (slot, rx) in self.summary.loops.iter_mut().zip(self.stats.iter()) {
                rx.drain(|s| match slot {
                    Some(b) => **b = *s,
                    None => *slot = Some(Box::new(*s)),
                })?;
            }
        }
        Ok(self.newest)
    }

    /// The rows the joiner has complete, but the newest `keep` ticks, to
    /// the recorder, the contacts and the console.
    fn flush(&mut self, keep: u64) {
        let rig = &self.plan.rig;
        let (console, summary, recorder) =
            (&mut self.console, &mut self.summary, &mut self.recorder);
        self.joiner.flush(keep, |r| {
            console.last = r;
            summary.contacts.see(rig, &r, &mut summary.events);
            recorder.row(&r)
        });
    }

    /// Respawned children get their start once they are ready, and a
    /// restarted controller, which starts from nothing, what the first one
    /// was sent (with the controller file it runs now: a switch changes
    /// it).
    fn start_respawned(&mut self, watch: &mut Watch, epoch: u64) -> anyhow::Result<()> {
        let now = ControllerChoice {
            file: self.console.switching.file(),
        };
        for (idx, started) in self.children.poll_started(epoch).into_iter().enumerate() {
            if !started {
                continue;
            }
            watch.started(idx);
            if let (2, Some(tx), Some(p)) =
                (idx, &self.ports.params, self.plan.rig.initial_param(&now))
            {
                tx.send(&p)?;
            }
        }
        Ok(())
    }

    /// Lock-step: one tick after another, each once its state,
    /// measurement and command are in; telemetry and ctl at 100 Hz of
    /// simulated time. `pinned`: the supervisor has a core of its own.
    fn lockstep(&mut self, pinned: bool) -> anyhow::Result<()> {
        let plan = self.plan;
        let (period_ns, period_s) = (plan.rig.period_ns(), plan.rig.period_s());
        let telemetry_every = ((0.01 / period_s).round() as u64).max(1);
        self.children.start_run(0)?;
        crate::info::mark_running(&plan.stack);
        // Alone on its core, the supervisor spins before it yields (10 s
        // of the suspension: median 0.91 s against 1.10 s); placed
        // nowhere, it shares a core and yields at once.
        let spin = if pinned {
            LOCKSTEP_SPIN
        } else {
            Duration::ZERO
        };
        let mut k = 0u64;
        while plan.ticks.is_none_or(|n| k < n) {
            if k > 0 {
                self.ports
                    .drives
                    .send(&drive(plan, k, false, &self.console.overrides))?;
            }
            let mut idle = Instant::now();
            let sent = Instant::now();
            loop {
                // Any of the three: a publisher delivers to one subscriber
                // after another, so the command of tick k may come before
                // its state.
                let ports = &self.ports;
                let woke = maglev_bus::poll_until(Duration::from_millis(50), spin, || {
                    Ok::<_, anyhow::Error>(
                        ports.commands.has_samples()
                            || ports.states.has_samples()
                            || ports.measurements.has_samples(),
                    )
                })?;
                self.collect(k.is_multiple_of(telemetry_every))?;
                if self.joiner.complete(k) {
                    break;
                }
                if woke == Wake::Interrupted || maglev_bus::shutdown_requested() {
                    return Ok(());
                }
                if idle.elapsed() > Duration::from_millis(500) {
                    if let Some((name, st)) = self.children.first_exited() {
                        bail!("{name} ended during the run ({st})");
                    }
                    // Alive but silent (stopped, or a sample lost): a
                    // lock-step run cannot go on without it.
                    if sent.elapsed() > LOCKSTEP_STALL {
                        bail!(
                            "lock-step tick {k} stalled: no {} after {:?}; is a child stopped (SIGSTOP)?",
                            self.joiner.missing(k).join(", no "),
                            LOCKSTEP_STALL
                        );
                    }
                    idle = Instant::now();
                }
            }
            self.flush(0);
            if k.is_multiple_of(telemetry_every) {
                self.console.publish::<R>(
                    &mut self.children,
                    [false; 3],
                    &self.summary,
                    &self.summary.events,
                )?;
                let run_s = k as f64 * period_s;
                // Reads the children's lines (none awaits a start in
                // lock-step): the controller's switches.
                self.children.poll_started(0);
                self.console.switching.lines(
                    period_s,
                    run_s,
                    &mut self.children,
                    &mut self.summary.events,
                );
                // Refused above, before the budget is asked.
                let mut no_restart =
                    |_| Err("a lock-step run cannot restart a process".to_string());
                if self
                    .console
                    .serve(plan, &mut self.children, run_s, &mut no_restart)?
                    == Asked::Stop
                {
                    k += 1;
                    break;
                }
            }
            k += 1;
        }
        self.summary.sim_time_s = (k * period_ns) as f64 * 1e-9;
        Ok(())
    }

    /// Real time: the children on their own deadlines from an epoch, the
    /// supervisor's loop at its drive rate, watching them; the run's
    /// outcome, and which children were down at its end.
    fn realtime(&mut self) -> (anyhow::Result<()>, [bool; 3]) {
        // Leave the children time to enter their loops before tick 0.
        let epoch = monotonic_ns() + 100_000_000;
        if let Err(e) = self.children.start_run(epoch) {
            return (Err(e), [false; 3]);
        }
        crate::info::mark_running(&self.plan.stack);
        let mut rate = match FixedRate::new(epoch, REALTIME_DRIVE_PERIOD_NS, 0) {
            Ok(r) => r,
            Err(e) => return (Err(e.into()), [false; 3]),
        };
        let mut watch = Watch::new(self.plan.supervision.clone(), epoch, monotonic_ns());
        let result = self.realtime_loop(&mut rate, &mut watch, epoch);
        self.summary.overruns = rate.overruns();
        let down_at_end = watch.restarting();
        watch.events.append(&mut self.summary.events);
        self.summary.events = std::mem::take(&mut watch.events);
        (result, down_at_end)
    }

    fn realtime_loop(
        &mut self,
        rate: &mut FixedRate,
        watch: &mut Watch,
        epoch: u64,
    ) -> anyhow::Result<()> {
        let plan = self.plan;
        let (period_ns, period_s, end) = (plan.rig.period_ns(), plan.rig.period_s(), self.end);
        let supervision = &plan.supervision;
        let mut last_check = Instant::now();
        let mut logged = 0usize;
        let mut faults = plan.faults.iter().peekable();
        // Wall-clock bound for a rig whose states count the ticks it ran:
        // its time plus start-up and host stalls.
        let give_up = plan
            .ticks
            .map(|n| self.started + Duration::from_secs_f64(n as f64 * period_s + 10.0));
        loop {
            let t = rate.wait_next();
            if t.shutdown || maglev_bus::shutdown_requested() {
                break;
            }
            self.summary
                .supervisor_wakeup
                .record(t.woke_ns.saturating_sub(t.scheduled_ns));
            self.summary.supervisor_wakeup.misses += t.missed;
            let tick = t.woke_ns.saturating_sub(epoch) / period_ns;
            self.ports
                .drives
                .send(&drive(plan, tick, false, &self.console.overrides))?;
            let seen = self.collect(true)?;
            // One list of events, in order, for the recording.
            watch.events.append(&mut self.summary.events);
            self.flush(500);
            // The run's end: its last tick by the wall clock, or (a rig
            // counting the ticks it ran) its last state.
            let done = match R::STATE_NUMBERING {
                maglev::rigs::StateNumbering::WallClock => tick >= end,
                maglev::rigs::StateNumbering::RigTicks => seen[0].is_some_and(|s| s + 1 >= end),
            };
            if done {
                self.summary.sim_time_s = (end.min(tick) * period_ns) as f64 * 1e-9;
                break;
            }
            if give_up.is_some_and(|g| Instant::now() > g) {
                bail!(
                    "the plant reached tick {} of {end} within the run's time and 10 s more: it fell behind",
                    seen[0].unwrap_or(0)
                );
            }
            let now = monotonic_ns();
            for (idx, seq) in seen.iter().enumerate() {
                if let Some(seq) = seq {
                    watch.saw(idx, *seq, now);
                }
            }
            // One late wake-up of a quarter of the stall time means the
            // host stalled us too: nobody is blamed.
            if t.missed as f64 >= supervision.stall_ms / 4.0 {
                watch.host_stalled(now);
            }
            let run_s = now.saturating_sub(epoch) as f64 * 1e-9;
            let mut budget = |idx| watch.request_restart(idx, now);
            match self
                .console
                .serve(plan, &mut self.children, run_s, &mut budget)?
            {
                Asked::Nothing => {}
                Asked::Stop => break,
                Asked::Restart(idx) => {
                    watch.note(now, idx, "restarting on request (ctl)".into());
                    match respawn(&mut self.children, watch, idx, now) {
                        Ok(true) => watch.respawned(idx, now),
                        Ok(false) => {}
                        Err(why) => {
                            self.console.reporter.events(&watch.events, &mut logged);
                            bail!("{why}");
                        }
                    }
                }
            }
            while faults.peek().is_some_and(|f| run_s >= f.at_s) {
                if let Some(f) = faults.next() {
                    watch.note(now, f.child, "killed by fault injection (SIGKILL)".into());
                    self.children.kill(f.child);
                }
            }
            // 100 Hz for monitors.
            if t.k.is_multiple_of(10) {
                let sent = self.console.publish::<R>(
                    &mut self.children,
                    watch.restarting(),
                    &self.summary,
                    &watch.events,
                )?;
                self.recorder.latency(run_s, &sent.latency, sent.seq);
            }
            // Every tick: an exit is seen within one (its pidfd), and a
            // restart never pauses the watch.
            while let Some((idx, status)) = self.children.next_exited() {
                if let Err(why) = watch.exited(idx, &status, monotonic_ns()) {
                    self.console.reporter.events(&watch.events, &mut logged);
                    bail!("{why}");
                }
            }
            self.start_respawned(watch, epoch)?;
            self.console
                .switching
                .lines(period_s, run_s, &mut self.children, &mut watch.events);
            while let Some(action) = watch.next(monotonic_ns()) {
                match action {
                    Action::Kill(idx) => self.children.kill(idx),
                    Action::Restart(idx) => {
                        let now = monotonic_ns();
                        if let Err(why) = respawn(&mut self.children, watch, idx, now) {
                            self.console.reporter.events(&watch.events, &mut logged);
                            bail!("{why}");
                        }
                    }
                }
            }
            self.recorder.events(&watch.events);
            self.console.reporter.events(&watch.events, &mut logged);
            // Dead monitors (or killed children) must not keep their port
            // slots.
            if last_check.elapsed() > Duration::from_secs(1) {
                let _ = maglev_bus::stack::remove_dead_nodes(&plan.stack);
                last_check = Instant::now();
            }
            self.summary.sim_time_s = (tick * period_ns) as f64 * 1e-9;
        }
        Ok(())
    }

    /// Stops the children (`down_at_end`: those a restart had not brought
    /// back), takes what they sent last, ends the recording, and gives
    /// the run's summary or its failure.
    fn finish(
        mut self,
        outcome: anyhow::Result<()>,
        down_at_end: [bool; 3],
        child_clock: ClockMode,
    ) -> anyhow::Result<RunSummary> {
        let plan = self.plan;
        self.console.reporter.finish();
        // Stop: tell everyone, give them a moment, then make sure.
        let _ = self
            .ports
            .drives
            .send(&drive(plan, u64::MAX, true, &self.console.overrides));
        self.summary.problems = self.children.stop(Duration::from_secs(2), down_at_end);
        let _ = self.collect(true);
        if child_clock == ClockMode::Realtime {
            let (summary, recorder) = (&mut self.summary, &mut self.recorder);
            self.joiner.finish(|r| {
                summary.contacts.see(&plan.rig, &r, &mut summary.events);
                recorder.row(&r)
            });
        }
        self.recorder.events(&self.summary.events);
        self.recorder.finish()?;
        // A failure once the run is under way is the stack's (exit 3);
        // one before (a child that would not start) is the input's.
        outcome.exit(Exit::Failed)?;
        self.summary.rows = self.recorder.rows;
        self.summary.incomplete_rows = self.joiner.incomplete;
        self.summary.peaks = self.recorder.named_peaks::<R>();
        self.summary.wall_time_s = self.started.elapsed().as_secs_f64();
        Ok(self.summary)
    }
}

/// A controller of one's own and its environment: the stack, its
/// iceoryx2 configuration, the rig and its contract, written beside the
/// rig file in the stack's root.
fn controller_cmd<R: Rig>(
    plan: &RunPlan<R>,
    command: &str,
    rig_path: &str,
    clock: ClockMode,
) -> anyhow::Result<crate::launch::ControllerCmd> {
    use maglev::rigs::contract::env;
    let contract = maglev::rigs::contract::of(&plan.rig);
    let snapshot = |name: &str, text: &str| crate::launch::snapshot(&plan.stack, name, text);
    let json = snapshot("contract.json", &serde_json::to_string_pretty(&contract)?)?;
    let python = snapshot("maglev_contract.py", &contract.python())?;
    let c = snapshot("maglev_contract.h", &contract.c_header())?;
    Ok(crate::launch::ControllerCmd {
        command: command.to_string(),
        env: vec![
            (env::STACK, plan.stack.to_string()),
            (
                env::ICEORYX2_CONFIG,
                plan.stack.iceoryx2_config_path().display().to_string(),
            ),
            (env::RIG, rig_path.to_string()),
            (env::RIG_KIND, R::KIND.as_str().to_string()),
            (env::CLOCK, clock.as_str().to_string()),
            (env::CONTRACT_JSON, json),
            (env::CONTRACT_PYTHON, python),
            (env::CONTRACT_C, c),
            (env::SERVICE_MEASUREMENT, R::TOPICS.measurement.to_string()),
            (env::SERVICE_DRIVE, DRIVE.name().to_string()),
            (env::SERVICE_COMMAND, R::TOPICS.command.to_string()),
        ],
    })
}

/// `supervisor run --json`: the summary as one object: `rig, clock,
/// period_ns, rows, incomplete_rows, sim_time_s, wall_time_s, overruns,
/// peaks` (by column), `problems`, and in real time `hops` (each with
/// `count, min_us, mean_us, p50_us, p99_us, p999_us, p9999_us, max_us,
/// misses`),
/// `late_applications, uncommanded_applications`, `loops` (`plant`,
/// `sensor`, `control`, `supervisor`: `wakeup` and `compute`) and `events`
/// (`t_s, process, kind, what`).
pub fn summary_json(s: &RunSummary) -> serde_json::Value {
    use serde_json::{json, Map, Value};
    let stat = |h: &LatencyHistogram| serde_json::to_value(h.summary()).unwrap_or(Value::Null);
    let peaks: Map<String, Value> = s
        .peaks
        .iter()
        .map(|(name, v)| ((*name).to_string(), json_number(*v)))
        .collect();
    let mut v = json!({
        "rig": s.rig,
        "clock": s.clock.map(RunClock::as_str),
        "period_ns": s.period_ns,
        "rows": s.rows,
        "incomplete_rows": s.incomplete_rows,
        "sim_time_s": json_number(s.sim_time_s),
        "wall_time_s": json_number(s.wall_time_s),
        "overruns": s.overruns,
        "refused_commands": s.refusals.total,
        "touchdowns": s.contacts.touchdowns(),
        "resting_since_s": s.contacts.resting_since().map(json_number),
        "peaks": peaks,
        "problems": s.problems,
    });
    if s.clock == Some(RunClock::Realtime) {
        let hops: Map<String, Value> = s
            .hops
            .named()
            .iter()
            .map(|(name, h)| ((*name).to_string(), stat(h)))
            .collect();
        let mut loops = Map::new();
        for (name, lp) in ["plant", "sensor", "control"].iter().zip(&s.loops) {
            if let Some(st) = lp {
                loops.insert(
                    (*name).to_string(),
                    json!({ "wakeup": stat(&st.wakeup), "compute": stat(&st.compute) }),
                );
            }
        }
        loops.insert(
            "supervisor".into(),
            json!({ "wakeup": stat(&s.supervisor_wakeup) }),
        );
        let events: Vec<Value> = s
            .events
            .iter()
            .map(|e| {
                json!({
                    "t_s": json_number(e.t_s),
                    "process": e.process,
                    "kind": format!("{:?}", e.kind).to_lowercase(),
                    "what": e.what,
                })
            })
            .collect();
        v["hops"] = Value::Object(hops);
        v["late_applications"] = json!(s.hops.late_applications);
        v["uncommanded_applications"] = json!(s.hops.uncommanded_applications);
        v["loops"] = Value::Object(loops);
        v["events"] = Value::Array(events);
    }
    v
}

/// What `supervisor run` prints when the run has ended.
pub fn summary_text(s: &RunSummary) -> String {
    let mut t = format!(
        "{}: {} ticks recorded ({} incomplete), {:.3} s simulated in {:.3} s, {} supervisor overruns\n",
        s.rig, s.rows, s.incomplete_rows, s.sim_time_s, s.wall_time_s, s.overruns
    );
    let peaks: Vec<String> = s
        .peaks
        .iter()
        .map(|(name, v)| format!("{name} {v:.4e}"))
        .collect();
    t += &format!("peak |value|: {}\n", peaks.join(", "));
    if s.refusals.total > 0 {
        t += &format!(
            "{} commands refused (an output NaN or infinite) and applied as the safe state: see the events\n",
            s.refusals.total
        );
    }
    if s.contacts.touchdowns() > 0 {
        let n = s.contacts.touchdowns();
        t += &format!("{n} touch-down{} on a stop", if n == 1 { "" } else { "s" });
        t += &match s.contacts.resting_since() {
            Some(at) => format!("; resting on its stops since {at:.3} s\n"),
            None => "; off the stops at the end\n".to_string(),
        };
    }
    if s.clock != Some(RunClock::Realtime) {
        return t;
    }
    let h = &s.hops;
    let (r, c) = (
        h.state_to_command.summary(),
        h.measurement_to_command.summary(),
    );
    t += &format!(
        "loop (state -> answering command, budget {:.0} µs): median {:.1} µs, p99 {:.1} µs, max {:.1} µs over {} commands\n\
         measurement -> command (controller wake-up and work): median {:.1} µs, p99 {:.1} µs, max {:.1} µs\n\
         late answers {} ({:.3} % of {} applications), applications without a command (start-up, watchdog, safe state) {}\n",
        s.period_ns as f64 / 1e3,
        r.p50_us,
        r.p99_us,
        r.max_us,
        r.count,
        c.p50_us,
        c.p99_us,
        c.max_us,
        h.late_applications,
        100.0 * h.late_applications as f64 / h.sensor_to_actuator.count.max(1) as f64,
        h.sensor_to_actuator.count + h.uncommanded_applications,
        h.uncommanded_applications,
    );
    for (name, lp) in CHILDREN.iter().zip(&s.loops) {
        if let Some(st) = lp {
            let (w, c) = (st.wakeup.summary(), st.compute.summary());
            t += &format!(
                "{name}: wake-up p99 {:.1} µs, max {:.1} µs, {} missed; work p99 {:.1} µs, max {:.1} µs, {} over budget\n",
                w.p99_us, w.max_us, w.misses, c.p99_us, c.max_us, c.misses
            );
        }
    }
    t
}

/// Respawns child `idx`: `Ok(true)`. A start that fails (fork, exec, a
/// binary being replaced) is one more fault of that child, which the watch
/// retries after its backoff: `Ok(false)`; `Err`: the restart budget is
/// spent, and why.
fn respawn(
    children: &mut Children,
    watch: &mut Watch,
    idx: usize,
    now_ns: u64,
) -> Result<bool, String> {
    match children.respawn(idx) {
        Ok(()) => Ok(true),
        Err(e) => watch
            .restart_failed(idx, &format!("{e:#}"), now_ns)
            .map(|()| false),
    }
}

/// `plan` with its real-time cores chosen beside the other stacks that
/// run now ([`choose_cores`]), which it then publishes for the next one;
/// says on stderr when it moved them or shares them.
fn beside_others<R: Rig>(plan: &RunPlan<R>) -> anyhow::Result<RunPlan<R>> {
    let others = cores_of_others(&plan.stack);
    let choice = choose_cores(
        &plan.placement,
        plan.args.cores.is_some(),
        &allowed_cpus(),
        &others,
    );
    if let Some(m) = &choice.moved {
        tracing::info!("{m}");
    }
    if let Some(w) = &choice.shared {
        tracing::warn!("{w}");
    }
    crate::placement::publish(&plan.stack, &choice.placement)?;
    let mut beside = plan.clone();
    beside.cores = beside
        .cores
        .iter()
        .map(|c| {
            let at = plan.placement.cpus.iter().position(|p| *p == Some(*c));
            at.and_then(|i| choice.placement.cpus[i]).unwrap_or(*c)
        })
        .collect();
    beside.placement = choice.placement;
    Ok(beside)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refused_commands_make_an_event_when_they_begin_and_one_when_they_end() {
        use maglev::rigs::suspension::SuspensionCommand;
        let mut r = Refusals::default();
        let mut events = vec![];
        for seq in 0..10 {
            let c = SuspensionCommand {
                seq,
                voltage_v: if (3..6).contains(&seq) {
                    f64::NAN
                } else {
                    20.0
                },
                // A request for the safe state is no refusal.
                safe: u32::from(seq == 8),
                ..Default::default()
            };
            r.see(&c, 0.001, &mut events);
        }
        assert_eq!(r.total, 3);
        assert_eq!(events.len(), 2, "{events:?}");
        assert!((events[0].t_s - 0.003).abs() < 1e-12);
        assert_eq!(events[0].kind, crate::watch::EventKind::Refused);
        assert_eq!(events[0].process, "control-proc");
        assert!(
            events[0]
                .what
                .starts_with("command 3 refused: its voltage_v is NaN or infinite"),
            "{}",
            events[0].what
        );
        assert_eq!(
            events[1].what,
            "commands good again from 6: 3 refused since command 3 (voltage_v)"
        );
    }

    #[test]
    fn status_values_read_in_their_units() {
        assert_eq!(show("reference_m", 0.0055, false), "reference 5.500 mm");
        assert_eq!(show("force_n", 1.5, false), "force 1.50 N");
        assert_eq!(show("velocity_m_s", 0.01, false), "velocity 0.0100 m/s");
        assert_eq!(show("current_a", 0.7, false), "current 0.700 A");
        assert_eq!(show("amp_safe", 1.0, true), "amp safe yes");
        assert_eq!(show("touchdowns", 2.0, false), "touchdowns 2");
    }

    #[test]
    fn the_json_summary_has_what_the_text_has() {
        let mut s = RunSummary {
            rig: "r".into(),
            clock: Some(RunClock::Lockstep),
            period_ns: 200_000,
            rows: 10,
            peaks: vec![("gap_m", 0.006), ("current_a", f64::NAN)],
            problems: vec!["plant-proc ended with exit status: 1".into()],
            ..RunSummary::default()
        };
        let v = summary_json(&s);
        assert_eq!(v["clock"], "lockstep");
        assert_eq!(v["rows"], 10);
        assert_eq!(v["peaks"]["gap_m"], 0.006);
        assert!(v["peaks"]["current_a"].is_null());
        assert_eq!(v["problems"][0], "plant-proc ended with exit status: 1");
        assert!(v.get("hops").is_none(), "{v}");
        s.clock = Some(RunClock::Realtime);
        s.events.push(crate::watch::Event {
            t_s: 1.5,
            process: "control-proc",
            kind: crate::watch::EventKind::Restarting,
            what: "restarting".into(),
        });
        let v = summary_json(&s);
        assert!(v["hops"]["state_to_command"]["count"].is_number(), "{v}");
        assert!(v["loops"]["supervisor"]["wakeup"].is_object(), "{v}");
        assert_eq!(v["events"][0]["kind"], "restarting");
        assert_eq!(v["events"][0]["process"], "control-proc");
    }
}

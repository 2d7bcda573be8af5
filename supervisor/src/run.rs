//! `supervisor run`: checks every input, starts the three children, drives
//! the run in real time or lock-step, records it, and removes every file
//! of the stack when it ends, however it ends.

use crate::ctl::{decide, Change};
use crate::launch::{check_binaries, ChildConfig, Children, CHILDREN};
use crate::watch::{Action, Event, Watch};
use anyhow::{bail, Context};
use maglev::record::{header, Row};
use maglev::rig::RigFile;
use maglev::spec::{Dimension, Profile};
use maglev_bus::bus::TELEMETRY;
use maglev_bus::bus::{
    COMMAND, CONTROL_STATS, DRIVE, MEASUREMENT, PLANT_STATE, PLANT_STATS, SENSOR_STATS,
};
use maglev_runtime::child::ClockMode;
use maglev_bus::ctl::{CtlResponse, CtlServer};
use maglev_bus::hops::Hops;
use maglev_bus::join::Joiner;
use maglev_bus::samples::{proc_state, LatencyBrief, ProcInfo, Telemetry};
use maglev_bus::stats::LatencyHistogram;
use maglev_bus::Tx;
use maglev_bus::{
    monotonic_ns, BusNode, Drive, FixedRate, LoopStats, RtMode, StackName, Trigger, Wake,
};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The command line of `supervisor run`, before checking.
#[derive(Debug, Clone)]
pub struct RunArgs {
    pub rig: String,
    pub name: String,
    pub clock: ClockMode,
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
}

/// Where the faults and recoveries of a recording go: `run.csv` →
/// `run.events.csv`.
pub fn events_path(record: &Path) -> PathBuf {
    record.with_extension("events.csv")
}

fn write_events(path: &Path, events: &[Event]) -> anyhow::Result<()> {
    let mut text = String::from("t_s,process,event\n");
    for e in events {
        text.push_str(&format!(
            "{},{},\"{}\"\n",
            e.t_s,
            e.process,
            e.what.replace('"', "'")
        ));
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Prints the events not printed yet.
fn log_events(events: &[Event], logged: &mut usize) {
    for e in &events[(*logged).min(events.len())..] {
        eprintln!("supervisor: {:8.3} s  {}: {}", e.t_s, e.process, e.what);
    }
    *logged = events.len();
}

/// How long one lock-step tick may take before the run is declared stalled.
pub const LOCKSTEP_STALL: Duration = Duration::from_secs(10);

/// Where and how the children's loops run in real time: one SCHED_FIFO
/// priority for all three and a CPU for each of plant, sensor, controller.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Placement {
    pub priority: Option<i32>,
    pub cpus: [Option<usize>; 3],
}

/// A run whose every input has been checked.
#[derive(Debug, Clone)]
pub struct RunPlan {
    pub args: RunArgs,
    pub rig: RigFile,
    pub stack: StackName,
    pub reference: Profile,
    pub force: Profile,
    /// Ticks to run; `None`: until stopped.
    pub ticks: Option<u64>,
    /// The cores of the run (flags, else the rig file; may be empty).
    pub cores: Vec<usize>,
    /// Where the children run in real time (lock-step ignores it).
    pub placement: Placement,
}

/// Where the children run on `cores`: the plant alone on the first, sensor
/// and controller together on the second (the controller then wakes on the
/// core that just published its measurement, without a cross-core
/// wake-up), all at one SCHED_FIFO priority.
pub fn placement(cores: &[usize], priority: Option<i32>) -> Placement {
    let first = cores.first().copied();
    let second = cores.get(1).copied().or(first);
    Placement {
        priority,
        cpus: [first, second, second],
    }
}

/// Parses `0,1` into core indices and checks them against this machine.
pub fn parse_cores(text: &str) -> anyhow::Result<Vec<usize>> {
    let mut cores = Vec::new();
    for part in text.split(',') {
        let c: usize = part.trim().parse().with_context(|| {
            format!("--cores {text}: '{part}' is not a core number (e.g. --cores 0,1)")
        })?;
        if !cores.contains(&c) {
            cores.push(c);
        }
    }
    check_cores("--cores", &cores)?;
    Ok(cores)
}

/// The CPUs this process may run on (its affinity mask, which a cgroup or
/// `taskset` may have narrowed), in order.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is valid; sched_getaffinity fills it and
    // CPU_ISSET only reads it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let rc =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        let n = std::thread::available_parallelism().map_or(1, |n| n.get());
        return (0..n).collect();
    }
    (0..libc::CPU_SETSIZE as usize)
        .filter(|c| unsafe { libc::CPU_ISSET(*c, &set) })
        .collect()
}

fn check_cores(what: &str, cores: &[usize]) -> anyhow::Result<()> {
    let allowed = allowed_cpus();
    if let Some(c) = cores.iter().find(|c| !allowed.contains(c)) {
        bail!("{what}: this process may not run on core {c}; it may use {allowed:?}");
    }
    Ok(())
}

/// Checks everything a user can get wrong, before anything starts.
pub fn plan(args: RunArgs) -> anyhow::Result<RunPlan> {
    let rig = RigFile::load(&args.rig)?;
    let stack = StackName::new(&args.name)?;
    let reference = match &args.reference {
        Some(s) => Profile::parse(s, Dimension::Length).context("--reference")?,
        None => Profile::Const(rig.magnet.nominal_gap_m),
    };
    reference
        .check_within(
            "--reference",
            rig.mechanics.min_gap_m,
            rig.mechanics.rest_gap_m,
            "mm",
            1e-3,
        )
        .context(
            "the reference must lie inside the gap, between the magnet face and the support",
        )?;
    let force = match &args.force {
        Some(s) => Profile::parse(s, Dimension::Force).context("--force")?,
        None => Profile::Const(0.0),
    };
    let ticks = match args.duration {
        None => None,
        Some(d) if d.is_finite() && d > 0.0 => Some((d * rig.sensors.rate_hz).round() as u64),
        Some(d) => bail!("--duration {d} must be a positive number of seconds"),
    };
    let from_rig = rig.realtime.clone();
    let realtime = args.clock == ClockMode::Realtime && args.rt != RtMode::Off;
    let cores = match (&args.cores, &from_rig) {
        (Some(c), _) => c.clone(),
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
                eprintln!(
                    "supervisor: the rig file's realtime.cores {:?} are not all usable here (allowed: {allowed:?}); using {usable:?}",
                    r.cores
                );
            }
            usable
        }
        _ => Vec::new(),
    };
    let priority = match args.rt {
        RtMode::Off => None,
        _ => args.priority.or(from_rig.map(|r| r.priority)),
    };
    if let Some(p) = priority.filter(|p| !(1..=99).contains(p)) {
        bail!("--priority {p} is not a SCHED_FIFO priority: use 1 to 99");
    }
    let placement = placement(&cores, priority);
    check_binaries(&args.bin_dir)?;
    Ok(RunPlan {
        args,
        rig,
        stack,
        reference,
        force,
        ticks,
        cores,
        placement,
    })
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    pub rows: u64,
    pub incomplete_rows: u64,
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
    /// Faults and recoveries of the children (real time).
    pub events: Vec<crate::watch::Event>,
}

struct Recorder {
    out: Option<BufWriter<File>>,
    line: String,
    rows: u64,
}

impl Recorder {
    fn create(path: Option<&Path>) -> anyhow::Result<Recorder> {
        let out = match path {
            Some(p) => {
                let mut w = BufWriter::new(
                    File::create(p)
                        .with_context(|| format!("cannot create the recording {}", p.display()))?,
                );
                w.write_all(header().as_bytes())?;
                Some(w)
            }
            None => None,
        };
        Ok(Recorder {
            out,
            line: String::new(),
            rows: 0,
        })
    }

    fn row(&mut self, r: Row) {
        self.rows += 1;
        if let Some(w) = &mut self.out {
            self.line.clear();
            r.write_csv(&mut self.line);
            // A full disk is reported at the end, by flush.
            let _ = w.write_all(self.line.as_bytes());
        }
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        if let Some(w) = &mut self.out {
            w.flush().context("cannot write the recording")?;
        }
        Ok(())
    }
}

/// What `supervisor ctl` set, in place of the profiles.
#[derive(Debug, Clone, Copy, Default)]
pub struct Overrides {
    pub reference: Option<f64>,
    pub force: Option<f64>,
}

fn drive(plan: &RunPlan, tick: u64, stop: bool, ov: &Overrides) -> Drive {
    let period_ns = plan.rig.sensor_period_ns();
    let t = plan.rig.tick_time(tick);
    Drive {
        tick,
        t_sim_ns: tick.saturating_mul(period_ns),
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
fn telemetry(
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
        let exited = p.status.is_some() || matches!(p.child.try_wait(), Ok(Some(_)));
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
        t_s: r.t_s,
        gap_m: r.gap_m,
        velocity_m_s: r.velocity_m_s,
        current_a: r.current_a,
        voltage_v: r.voltage_v,
        reference_m: r.reference_m,
        force_n: r.force_n,
        gap_meas_m: r.gap_meas_m,
        velocity_meas_m_s: r.velocity_meas_m_s,
        current_meas_a: r.current_meas_a,
        command_v: r.command_v,
        amp_mean_v: r.amp_mean_v,
        amp_safe: r.amp_safe as u32,
        run_state: 0,
        procs,
        latency: [
            wake(0),
            wake(1),
            wake(2),
            brief(&s.hops.sensor_to_controller),
            brief(&s.hops.sensor_to_actuator),
        ],
    }
}

/// The supervisor's side of `ctl` and of the monitors.
struct Console {
    server: CtlServer,
    telemetry: Tx<Telemetry>,
    overrides: Overrides,
    cpu: CpuMeter,
    last: Row,
    seq: u64,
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
    fn serve(&mut self, plan: &RunPlan, children: &Children, run_s: f64) -> anyhow::Result<Asked> {
        let mut asked = Asked::Nothing;
        let (ov, last) = (&mut self.overrides, &self.last);
        self.server.serve(|req| match decide(req, &plan.rig) {
            Err(why) => CtlResponse::new(false, &why),
            Ok(Change::Status) => CtlResponse::new(true, &status_text(plan, children, ov, last, run_s)),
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
            Ok(Change::Restart(_)) if plan.args.clock == ClockMode::Lockstep => {
                CtlResponse::new(false, "refused: a lock-step run cannot restart a process (its ring would lose its place); nothing changed")
            }
            Ok(Change::Restart(i)) => {
                asked = Asked::Restart(i);
                CtlResponse::new(true, &format!("restarting {}", CHILDREN[i]))
            }
        })?;
        Ok(asked)
    }

    fn publish(
        &mut self,
        children: &mut Children,
        restarting: [bool; 3],
        s: &RunSummary,
    ) -> anyhow::Result<()> {
        self.seq += 1;
        let t = telemetry(self.seq, &self.last, children, restarting, &mut self.cpu, s);
        self.telemetry.send(&t)?;
        Ok(())
    }
}

/// The text `supervisor ctl status` prints.
fn status_text(
    plan: &RunPlan,
    children: &Children,
    ov: &Overrides,
    last: &Row,
    run_s: f64,
) -> String {
    let mut t = format!(
        "stack {}: rig {}, {} clock, running for {:.1} s\n",
        plan.stack,
        plan.rig.rig.name,
        plan.args.clock.as_str(),
        run_s
    );
    t += &format!(
        "gap {:.3} mm, reference {:.3} mm{}, force {:.2} N{}, coil {:.3} A, chopper {}\n",
        last.gap_m * 1e3,
        last.reference_m * 1e3,
        if ov.reference.is_some() {
            " (set by ctl)"
        } else {
            ""
        },
        last.force_n,
        if ov.force.is_some() {
            " (set by ctl)"
        } else {
            ""
        },
        last.current_a,
        if last.amp_safe != 0.0 {
            "SAFE (off)"
        } else {
            "on"
        }
    );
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

/// Runs the plan. The stack's files are removed at the end in every case.
pub fn run(plan: &RunPlan) -> anyhow::Result<RunSummary> {
    crate::launch::reclaim_reporting(&plan.stack)?;
    // Removes the stack's files also if run_inner panics.
    let _guard = maglev_bus::CleanOnDrop(&plan.stack);
    let result = run_inner(plan);
    let cleaned = maglev_bus::clean(&plan.stack);
    let mut summary = result?;
    if let Err(e) = cleaned {
        summary
            .problems
            .push(format!("could not remove the stack's files: {e}"));
    }
    Ok(summary)
}

fn run_inner(plan: &RunPlan) -> anyhow::Result<RunSummary> {
    let mut recorder = Recorder::create(plan.args.record.as_deref())?;
    let node = BusNode::new(&plan.stack, "supervisor")?;
    let drives = node.publisher(DRIVE)?;
    let buffer = maglev_bus::bus::SUBSCRIBER_MAX_BUFFER;
    let states = node.subscriber(PLANT_STATE, buffer)?;
    let measurements = node.subscriber(MEASUREMENT, buffer)?;
    let commands = node.subscriber(COMMAND, buffer)?;
    let cfg = ChildConfig {
        rig: plan.args.rig.clone(),
        name: plan.stack.to_string(),
        clock: plan.args.clock,
        seed: plan.args.seed,
        rt: plan.args.rt.to_string(),
        // Lock-step has no deadlines: no priorities, no pinning.
        placement: match plan.args.clock {
            ClockMode::Realtime => plan.placement,
            ClockMode::Lockstep => Placement::default(),
        },
        trigger: plan.args.trigger,
        controller: None,
    };
    let mut console = Console {
        server: CtlServer::new(&node)?,
        telemetry: node.publisher(TELEMETRY)?,
        overrides: Overrides::default(),
        cpu: CpuMeter::default(),
        last: Row::default(),
        seq: 0,
    };
    let mut children = Children::start(&plan.args.bin_dir, &cfg, Duration::from_secs(10))?;
    let stats_rx = [
        node.subscriber(PLANT_STATS, 4)?,
        node.subscriber(SENSOR_STATS, 4)?,
        node.subscriber(CONTROL_STATS, 4)?,
    ];
    let mut joiner = Joiner::new(plan.rig.sensor_period_s());
    let mut summary = RunSummary {
        hops: Hops::new(plan.rig.sensor_period_ns()),
        ..RunSummary::default()
    };
    let started = Instant::now();
    drives.send(&drive(plan, 0, false, &console.overrides))?;
    let period_ns = plan.rig.sensor_period_ns();
    // The newest sequence number seen from plant, sensor and controller.
    let mut newest: [Option<u64>; 3] = [None; 3];
    let (states, measurements, commands_rx, stats_rx) =
        (&states, &measurements, &commands, &stats_rx);
    let mut collect =
        move |joiner: &mut Joiner, summary: &mut RunSummary| -> anyhow::Result<[Option<u64>; 3]> {
            let hops = &mut summary.hops;
            let seen =
                |slot: &mut Option<u64>, seq: u64| *slot = Some(slot.map_or(seq, |s| s.max(seq)));
            let [n_state, n_meas, n_cmd] = &mut newest;
            states.drain(|s| {
                seen(n_state, s.seq);
                hops.state(s);
                joiner.state(s)
            })?;
            measurements.drain(|m| {
                seen(n_meas, m.seq);
                hops.measurement(m);
                joiner.measurement(m)
            })?;
            commands_rx.drain(|c| {
                seen(n_cmd, c.seq);
                hops.command(c);
                joiner.command(c)
            })?;
            for (slot, rx) in summary.loops.iter_mut().zip(stats_rx.iter()) {
                rx.drain(|s| match slot {
                    Some(b) => **b = *s,
                    None => *slot = Some(Box::new(*s)),
                })?;
            }
            Ok(newest)
        };
    let outcome: anyhow::Result<()> = (|| {
        match plan.args.clock {
            ClockMode::Lockstep => {
                children.start_run(0)?;
                let mut k = 0u64;
                while plan.ticks.is_none_or(|n| k < n) {
                    if k > 0 {
                        drives.send(&drive(plan, k, false, &console.overrides))?;
                    }
                    let mut idle = Instant::now();
                    let sent = Instant::now();
                    loop {
                        let woke = commands.wait(Duration::from_millis(50))?;
                        collect(&mut joiner, &mut summary)?;
                        if joiner.complete(k) {
                            break;
                        }
                        if woke == Wake::Interrupted || maglev_bus::shutdown_requested() {
                            return Ok(());
                        }
                        if idle.elapsed() > Duration::from_millis(500) {
                            if let Some((name, st)) = children.first_exited() {
                                bail!("{name} ended during the run ({st})");
                            }
                            // Alive but silent (stopped, or a sample lost):
                            // a lock-step run cannot go on without it.
                            if sent.elapsed() > LOCKSTEP_STALL {
                                bail!(
                                    "lock-step tick {k} stalled: no {} after {:?}; is a child stopped (SIGSTOP)?",
                                    joiner.missing(k).join(", no "),
                                    LOCKSTEP_STALL
                                );
                            }
                            idle = Instant::now();
                        }
                    }
                    joiner.flush(0, |r| {
                        console.last = r;
                        recorder.row(r)
                    });
                    // 100 Hz of simulated time for monitors and ctl.
                    if k.is_multiple_of(50) {
                        console.publish(&mut children, [false; 3], &summary)?;
                        let run_s = plan.rig.tick_time(k);
                        if console.serve(plan, &children, run_s)? == Asked::Stop {
                            k += 1;
                            break;
                        }
                    }
                    k += 1;
                }
                summary.sim_time_s = (k * period_ns) as f64 * 1e-9;
            }
            ClockMode::Realtime => {
                // Leave the children time to enter their loops before tick 0.
                let epoch = monotonic_ns() + 100_000_000;
                children.start_run(epoch)?;
                let mut rate = FixedRate::new(epoch, 1_000_000, 0)?;
                let mut last_check = Instant::now();
                let mut watch = Watch::new(plan.rig.supervision.clone(), epoch, monotonic_ns());
                let mut logged = 0usize;
                let mut checks = 0u64;
                let result = (|| -> anyhow::Result<()> {
                    loop {
                        let t = rate.wait_next();
                        if t.shutdown || maglev_bus::shutdown_requested() {
                            break;
                        }
                        summary
                            .supervisor_wakeup
                            .record(t.woke_ns.saturating_sub(t.scheduled_ns));
                        summary.supervisor_wakeup.misses += t.missed;
                        let tick = t.woke_ns.saturating_sub(epoch) / period_ns;
                        if plan.ticks.is_some_and(|n| tick >= n) {
                            summary.sim_time_s = (tick * period_ns) as f64 * 1e-9;
                            break;
                        }
                        drives.send(&drive(plan, tick, false, &console.overrides))?;
                        let seen = collect(&mut joiner, &mut summary)?;
                        joiner.flush(500, |r| {
                            console.last = r;
                            recorder.row(r)
                        });
                        let now = monotonic_ns();
                        for (idx, seq) in seen.iter().enumerate() {
                            if let Some(seq) = seq {
                                watch.saw(idx, *seq, now);
                            }
                        }
                        // One late wake-up of a quarter of the stall time
                        // means the host stalled us too: nobody is blamed.
                        if t.missed as f64 >= plan.rig.supervision.stall_ms / 4.0 {
                            watch.host_stalled(now);
                        }
                        let run_s = now.saturating_sub(epoch) as f64 * 1e-9;
                        match console.serve(plan, &children, run_s)? {
                            Asked::Nothing => {}
                            Asked::Stop => break,
                            Asked::Restart(idx) => {
                                watch.note(now, idx, "restarting on request (ctl)".into());
                                children.restart(idx, epoch, Duration::from_secs(10))?;
                            }
                        }
                        // 100 Hz for monitors.
                        if t.k.is_multiple_of(10) {
                            console.publish(&mut children, watch.restarting(), &summary)?;
                        }
                        if last_check.elapsed() > Duration::from_millis(100) {
                            for (idx, status) in children.newly_exited() {
                                if let Some(Action::GiveUp(_, why)) =
                                    watch.exited(idx, &status, now)
                                {
                                    log_events(&watch.events, &mut logged);
                                    bail!("{why}");
                                }
                            }
                            while let Some(action) = watch.next(monotonic_ns()) {
                                match action {
                                    Action::Kill(idx) => children.kill(idx),
                                    Action::Restart(idx) => {
                                        children.restart(idx, epoch, Duration::from_secs(10))?
                                    }
                                    Action::GiveUp(_, why) => bail!("{why}"),
                                }
                            }
                            log_events(&watch.events, &mut logged);
                            // Dead monitors (or killed children) must not
                            // keep their port slots.
                            checks += 1;
                            if checks.is_multiple_of(10) {
                                let _ = maglev_bus::stack::remove_dead_nodes(&plan.stack);
                            }
                            last_check = Instant::now();
                        }
                        summary.sim_time_s = (tick * period_ns) as f64 * 1e-9;
                    }
                    Ok(())
                })();
                summary.overruns = rate.overruns();
                summary.events = std::mem::take(&mut watch.events);
                result?;
            }
        }
        Ok(())
    })();
    // Stop: tell everyone, give them a moment, then make sure.
    let _ = drives.send(&drive(plan, u64::MAX, true, &console.overrides));
    summary.problems = children.stop(Duration::from_secs(2));
    let _ = collect(&mut joiner, &mut summary);
    if plan.args.clock == ClockMode::Realtime {
        joiner.finish(|r| recorder.row(r));
    }
    recorder.finish()?;
    if let Some(path) = plan.args.record.as_deref() {
        write_events(&events_path(path), &summary.events)?;
    }
    outcome?;
    summary.rows = recorder.rows;
    summary.incomplete_rows = joiner.incomplete;
    summary.wall_time_s = started.elapsed().as_secs_f64();
    Ok(summary)
}

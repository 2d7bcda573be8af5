//! `supervisor run --rig bearing --clock lockstep|realtime --controller
//! FILE`: the bearing as four processes, one CSV row per control period.
//!
//! Lock-step, tick k: the supervisor sends the drive, the plant publishes
//! the state sampled at k and integrates with the answer to k - 1, the
//! sensor reads it, the controller answers; the supervisor waits for that
//! answer before the next drive. The result equals
//! `maglev::bearing::run_closed_loop` with `Timing::OneStepDelay` to the
//! last bit (tested).
//!
//! Real time: the plant runs on its own deadlines at the control rate, the
//! sensor and the controller are woken by each sample, and the supervisor
//! records every state and measures the loop from the samples: the plant's
//! state at tick k to the command answering it (the budget is one control
//! period: the answer must be there for tick k + 1), and the ticks at
//! which the plant had to hold an older command.

use crate::launch::{check_binaries, ChildConfig, Children};
use crate::run::Placement;
use anyhow::{bail, Context};
use maglev::bearing::BearingRig;
use maglev_bus::bus::{
    BEARING_COMMAND, BEARING_STATE, CONTROL_STATS, DRIVE, PLANT_STATS, SENSOR_STATS,
    SUBSCRIBER_MAX_BUFFER,
};
use maglev_runtime::child::ClockMode;
use maglev_bus::samples::{BearingCommand, BearingState};
use maglev_bus::stats::LatencyHistogram;
use maglev_bus::LoopStats;
use maglev_bus::RtMode;
use maglev_bus::{monotonic_ns, BusNode, Drive, StackName, Trigger, Wake};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct BearingRunArgs {
    pub rig_arg: String,
    pub name: String,
    pub controller: String,
    pub duration_s: f64,
    pub record: Option<PathBuf>,
    pub bin_dir: PathBuf,
    pub clock: ClockMode,
    /// Real time: the children's real-time setup and placement.
    pub rt: RtMode,
    pub placement: Placement,
}

/// What a run measured.
#[derive(Debug, Clone)]
pub struct BearingRunSummary {
    pub ticks: u64,
    /// Largest |gap deviation| per axis, m.
    pub peak_gaps_m: [f64; 4],
    pub touchdowns: u64,
    /// Real time only.
    pub timing: Option<LoopTiming>,
}

/// The real-time loop as its samples tell it.
#[derive(Debug, Clone)]
pub struct LoopTiming {
    pub control_period_ns: u64,
    /// State k published → command answering k published, over every
    /// command (on time or late).
    pub round_trip: Box<LatencyHistogram>,
    /// Measurement taken → command published: the controller's wake-up
    /// and its computation.
    pub measurement_to_command: Box<LatencyHistogram>,
    /// Ticks from which the plant applied an older command than the answer
    /// to the previous tick (the loop missed its deadline), and ticks
    /// without any (none yet at start-up, or the watchdog's zero deviation).
    pub late_ticks: u64,
    pub uncommanded_ticks: u64,
    /// Deadlines the plant swallowed in host stalls (its time stood still).
    pub frozen_ticks: u64,
    /// States the supervisor did not receive (its buffer overflowed).
    pub unrecorded: u64,
    /// Each loop's own statistics (plant, sensor, controller), as it last
    /// published them (every 1000 ticks): wake-up latency and work.
    pub loops: [Option<Box<LoopStats>>; 3],
}

/// The loops' names, in [`LoopTiming::loops`] order.
pub const LOOP_NAMES: [&str; 3] = ["plant-proc", "sensor-proc", "control-proc"];

/// Where the children run in real time: `cores` (default: the first two
/// this process may use), SCHED_FIFO `priority` (default 80; none with
/// `--rt off`).
pub fn realtime_placement(
    rt: RtMode,
    cores: Option<Vec<usize>>,
    priority: Option<i32>,
) -> anyhow::Result<Placement> {
    let cores = cores.unwrap_or_else(crate::run::allowed_cpus);
    let priority = match rt {
        RtMode::Off => None,
        _ => Some(priority.unwrap_or(80)),
    };
    if let Some(p) = priority.filter(|p| !(1..=99).contains(p)) {
        bail!("--priority {p} is not a SCHED_FIFO priority: use 1 to 99");
    }
    Ok(crate::run::placement(&cores, priority))
}

/// The CSV header of a bearing recording.
pub const HEADER: &str = "t_s,g_l1_m,g_r1_m,g_l3_m,g_r3_m,i_l1_a,i_r1_a,i_l3_a,i_r3_a,\
                          e_l1_v,e_r1_v,e_l3_v,e_r3_v,touchdowns";

pub fn run(rig: &BearingRig, args: &BearingRunArgs) -> anyhow::Result<BearingRunSummary> {
    if !args.duration_s.is_finite() || args.duration_s <= 0.0 {
        bail!(
            "--duration {} must be a positive number of seconds",
            args.duration_s
        );
    }
    check_binaries(&args.bin_dir)?;
    // The controller file is checked here too, so that a bad one is
    // refused before any process starts.
    maglev::bearing::controller_file::load_for_rig(&args.controller, rig)?;
    let stack = StackName::new(&args.name)?;
    crate::launch::reclaim_reporting(&stack)?;
    let _guard = maglev_bus::CleanOnDrop(&stack);
    let result = match args.clock {
        ClockMode::Lockstep => run_lockstep(rig, args, &stack),
        ClockMode::Realtime => run_realtime(rig, args, &stack),
    };
    maglev_bus::clean(&stack).context("removing the stack's files")?;
    result
}

fn run_lockstep(
    rig: &BearingRig,
    args: &BearingRunArgs,
    stack: &StackName,
) -> anyhow::Result<BearingRunSummary> {
    let mut out = recording(args.record.as_deref())?;
    let ends = SupervisorEnds::open(stack)?;
    let (drives, states, commands) = (&ends.drives, &ends.states, &ends.commands);
    let mut children = start_children(args, stack, ClockMode::Lockstep)?;
    children.start_run(monotonic_ns())?;
    let dt = rig.control_period_s();
    let ticks = (args.duration_s / dt).round() as u64;
    let mut peak = [0.0f64; 4];
    let mut state: Option<BearingState> = None;
    let mut touchdowns = 0;
    let result = (|| -> anyhow::Result<()> {
        for k in 0..ticks {
            drives.send(&Drive {
                tick: k,
                t_sim_ns: (k as f64 * dt * 1e9).round() as u64,
                ..Drive::default()
            })?;
            wait_for(commands, k, &mut children, "command")?;
            while let Some(s) = states.try_recv()? {
                if s.seq == k {
                    state = Some(s);
                }
            }
            let Some(s) = state.filter(|s| s.seq == k) else {
                bail!("tick {k}: the plant's state never arrived");
            };
            for (p, g) in peak.iter_mut().zip(s.gaps_m) {
                *p = p.max(g.abs());
            }
            touchdowns = s.touchdowns;
            if let Some(o) = out.as_mut() {
                write_row(o, k as f64 * dt, &s)?;
            }
        }
        Ok(())
    })();
    finish(drives, &mut children, result, out)?;
    Ok(BearingRunSummary {
        ticks,
        peak_gaps_m: peak,
        touchdowns,
        timing: None,
    })
}

/// The supervisor's ends of a bearing stack, in either clock.
struct SupervisorEnds {
    node: BusNode,
    drives: maglev_bus::Tx<Drive>,
    states: maglev_bus::Rx<BearingState>,
    commands: maglev_bus::Rx<BearingCommand>,
}

impl SupervisorEnds {
    fn open(stack: &StackName) -> anyhow::Result<SupervisorEnds> {
        let node = BusNode::new(stack, "supervisor")?;
        Ok(SupervisorEnds {
            drives: node.publisher(DRIVE)?,
            states: node.subscriber(BEARING_STATE, SUBSCRIBER_MAX_BUFFER)?,
            commands: node.subscriber(BEARING_COMMAND, SUBSCRIBER_MAX_BUFFER)?,
            node,
        })
    }
}

/// Starts the three children with the controller file; in real time with
/// `args`' real-time setup and placement, in lock-step without either.
fn start_children(
    args: &BearingRunArgs,
    stack: &StackName,
    clock: ClockMode,
) -> anyhow::Result<Children> {
    let realtime = clock == ClockMode::Realtime;
    let cfg = ChildConfig {
        rig: args.rig_arg.clone(),
        name: stack.to_string(),
        clock,
        seed: None,
        rt: if realtime { args.rt } else { RtMode::Off }.to_string(),
        placement: if realtime {
            args.placement
        } else {
            Placement::default()
        },
        trigger: Trigger::Event,
        controller: Some(args.controller.clone()),
    };
    Children::start(&args.bin_dir, &cfg, Duration::from_secs(10))
}

/// Stops the children, then gives the run's `result` and flushes the
/// recording.
fn finish(
    drives: &maglev_bus::Tx<Drive>,
    children: &mut Children,
    result: anyhow::Result<()>,
    out: Option<std::io::BufWriter<std::fs::File>>,
) -> anyhow::Result<()> {
    drives.send(&Drive {
        stop: 1,
        ..Drive::default()
    })?;
    for p in children.stop(Duration::from_secs(2)) {
        eprintln!("supervisor: {p}");
    }
    result?;
    if let Some(mut o) = out {
        o.flush()?;
    }
    Ok(())
}

/// Creates the recording and writes its header.
fn recording(path: Option<&Path>) -> anyhow::Result<Option<std::io::BufWriter<std::fs::File>>> {
    let Some(p) = path else {
        return Ok(None);
    };
    let mut o = std::io::BufWriter::new(
        std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
    );
    writeln!(o, "{HEADER}")?;
    Ok(Some(o))
}

fn run_realtime(
    rig: &BearingRig,
    args: &BearingRunArgs,
    stack: &StackName,
) -> anyhow::Result<BearingRunSummary> {
    let mut out = recording(args.record.as_deref())?;
    let ends = SupervisorEnds::open(stack)?;
    let (drives, states, commands) = (&ends.drives, &ends.states, &ends.commands);
    let stats_rx = [
        ends.node.subscriber(PLANT_STATS, 4)?,
        ends.node.subscriber(SENSOR_STATS, 4)?,
        ends.node.subscriber(CONTROL_STATS, 4)?,
    ];
    let mut loops: [Option<Box<LoopStats>>; 3] = [None, None, None];
    drives.send(&Drive::default())?;
    let mut children = start_children(args, stack, ClockMode::Realtime)?;
    children.start_run(monotonic_ns() + 20_000_000)?;
    let dt = rig.control_period_s();
    let period_ns = (dt * 1e9).round() as u64;
    let ticks = (args.duration_s / dt).round() as u64;
    // Wall-clock bound: the rig's time plus start-up and host stalls.
    let deadline = Instant::now() + Duration::from_secs_f64(args.duration_s + 10.0);
    let mut peak = [0.0f64; 4];
    let mut touchdowns = 0;
    let mut received = 0u64;
    let mut last: Option<BearingState> = None;
    let mut round_trip = Box::new(LatencyHistogram::new());
    let mut control = Box::new(LatencyHistogram::new());
    // Publish times of the latest states, by seq: an answer later than
    // this many ticks has no round trip (it shows as late ticks).
    const RING: u64 = 256;
    let mut published: [Option<(u64, u64)>; RING as usize] = [None; RING as usize];
    // Commands read before the state they answer (both queues are read in
    // turn), timed once it is.
    let mut waiting: Vec<BearingCommand> = Vec::new();
    let (mut late, mut uncommanded, mut frozen, mut unrecorded) = (0u64, 0u64, 0u64, 0u64);
    let result = (|| -> anyhow::Result<()> {
        loop {
            if let Some((name, status)) = children.first_exited() {
                bail!("{name} exited ({status}) after {received} ticks");
            }
            if Instant::now() > deadline {
                bail!(
                    "{received} of {ticks} ticks within {:.0} s: the plant fell behind",
                    args.duration_s + 10.0
                );
            }
            if maglev_bus::shutdown_requested() {
                bail!("interrupted after {received} ticks");
            }
            states.wait(Duration::from_millis(50))?;
            while let Some(s) = states.try_recv()? {
                // The run ends at tick `ticks - 1`; a supervisor that fell
                // behind may find later ones queued.
                if s.seq >= ticks {
                    continue;
                }
                if let Some(p) = &last {
                    unrecorded += s.seq.saturating_sub(p.seq + 1);
                }
                if s.seq > 0 {
                    if s.applied_seq == u64::MAX {
                        uncommanded += 1;
                    } else if s.applied_seq + 1 != s.seq {
                        late += 1;
                    }
                }
                published[(s.seq % RING) as usize] = Some((s.seq, s.t_publish_ns));
                for (pk, g) in peak.iter_mut().zip(s.gaps_m) {
                    *pk = pk.max(g.abs());
                }
                touchdowns = s.touchdowns;
                frozen = s.frozen_ticks;
                if let Some(o) = out.as_mut() {
                    write_row(o, s.t_sim_ns as f64 * 1e-9, &s)?;
                }
                received += 1;
                last = Some(s);
            }
            // Every command, timed against the state it answers.
            commands.drain(|c| waiting.push(*c))?;
            let newest = last.map_or(0, |s| s.seq);
            waiting.retain(|c| {
                match published[(c.seq % RING) as usize].filter(|(seq, _)| *seq == c.seq) {
                    Some((_, t)) => {
                        round_trip.record(c.t_ctrl_publish_ns.saturating_sub(t));
                        control.record(c.t_ctrl_publish_ns.saturating_sub(c.t_sensor_sample_ns));
                        false
                    }
                    // Its state not read yet: keep it, unless it fell out
                    // of the ring.
                    None => c.seq > newest && c.seq < newest + RING,
                }
            });
            for (slot, rx) in loops.iter_mut().zip(&stats_rx) {
                rx.drain(|l| match slot {
                    Some(b) => **b = *l,
                    None => *slot = Some(Box::new(*l)),
                })?;
            }
            if last.is_some_and(|s| s.seq + 1 >= ticks) {
                return Ok(());
            }
        }
    })();
    finish(drives, &mut children, result, out)?;
    Ok(BearingRunSummary {
        ticks: received,
        peak_gaps_m: peak,
        touchdowns,
        timing: Some(LoopTiming {
            control_period_ns: period_ns,
            round_trip,
            measurement_to_command: control,
            late_ticks: late,
            uncommanded_ticks: uncommanded,
            frozen_ticks: frozen,
            unrecorded,
            loops,
        }),
    })
}

/// The summary as text.
pub fn summary_text(s: &BearingRunSummary) -> String {
    let p = s.peak_gaps_m;
    let mut t = format!(
        "bearing: {} ticks, peak gap deviations l1 {:.1} r1 {:.1} l3 {:.1} r3 {:.1} µm, {} touch-down(s)\n",
        s.ticks,
        p[0] * 1e6,
        p[1] * 1e6,
        p[2] * 1e6,
        p[3] * 1e6,
        s.touchdowns
    );
    if let Some(l) = &s.timing {
        let pct = |n: u64| 100.0 * n as f64 / s.ticks.max(1) as f64;
        let (r, c) = (l.round_trip.summary(), l.measurement_to_command.summary());
        t.push_str(&format!(
            "loop (state -> answering command, budget {:.0} µs): median {:.1} µs, p99 {:.1} µs, max {:.1} µs over {} commands\n\
             measurement -> command (controller wake-up and work): median {:.1} µs, p99 {:.1} µs, max {:.1} µs\n\
             late answers {} ({:.3} %), ticks without a command (start-up, watchdog) {}, deadlines frozen by host stalls {}, states not recorded {}\n",
            l.control_period_ns as f64 / 1e3,
            r.p50_us,
            r.p99_us,
            r.max_us,
            r.count,
            c.p50_us,
            c.p99_us,
            c.max_us,
            l.late_ticks,
            pct(l.late_ticks),
            l.uncommanded_ticks,
            l.frozen_ticks,
            l.unrecorded,
        ));
        for (name, lp) in LOOP_NAMES.iter().zip(&l.loops) {
            if let Some(st) = lp {
                let (w, c) = (st.wakeup.summary(), st.compute.summary());
                t.push_str(&format!(
                    "{name}: wake-up p99 {:.1} µs, max {:.1} µs, {} missed; work p99 {:.1} µs, max {:.1} µs, {} over budget\n",
                    w.p99_us, w.max_us, w.misses, c.p99_us, c.max_us, c.misses
                ));
            }
        }
    }
    t
}

/// Waits for the command answering tick `k`; a child that exits or a
/// ring that stays silent for 10 s ends the run, naming it.
fn wait_for(
    rx: &maglev_bus::Rx<BearingCommand>,
    k: u64,
    children: &mut Children,
    what: &str,
) -> anyhow::Result<BearingCommand> {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        while let Some(c) = rx.try_recv()? {
            if c.seq == k {
                return Ok(c);
            }
        }
        if let Some((name, status)) = children.first_exited() {
            bail!("tick {k}: {name} exited ({status})");
        }
        if Instant::now() > deadline || maglev_bus::shutdown_requested() {
            bail!("tick {k}: no {what} within 10 s");
        }
        if rx.wait(Duration::from_millis(50))? == Wake::Interrupted {
            bail!("interrupted at tick {k}");
        }
    }
}

/// One row: the state sampled at t, the current deviations, the voltages
/// applied from t on (the answer to the previous tick), touch-downs so far.
/// Rust's shortest round-trip formatting keeps every bit.
fn write_row(o: &mut impl Write, t: f64, s: &BearingState) -> anyhow::Result<()> {
    let g = s.gaps_m;
    let i = s.current_deviations_a;
    let e = s.applied_v;
    writeln!(
        o,
        "{t},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        g[0], g[1], g[2], g[3], i[0], i[1], i[2], i[3], e[0], e[1], e[2], e[3], s.touchdowns
    )?;
    Ok(())
}

/// Reads a bearing recording back: t, gaps, currents, voltages, touch-downs per row.
pub fn read_recording(path: &Path) -> anyhow::Result<Vec<[f64; 14]>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let mut row = [0.0; 14];
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != 14 {
            bail!(
                "{} line {}: {} fields, expected 14",
                path.display(),
                n + 1,
                fields.len()
            );
        }
        for (r, f) in row.iter_mut().zip(&fields) {
            *r = f
                .parse()
                .with_context(|| format!("{} line {}: '{f}'", path.display(), n + 1))?;
        }
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placement_defaults_and_refusals() {
        let p = realtime_placement(RtMode::Warn, None, None).unwrap();
        assert_eq!(p.priority, Some(80));
        assert_eq!(
            realtime_placement(RtMode::Off, None, Some(50))
                .unwrap()
                .priority,
            None
        );
        let e = realtime_placement(RtMode::Warn, None, Some(0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--priority 0"), "{e}");
        let p = realtime_placement(RtMode::Warn, Some(vec![1, 0]), None).unwrap();
        assert_eq!(p.cpus, [Some(1), Some(0), Some(0)]);
    }
}

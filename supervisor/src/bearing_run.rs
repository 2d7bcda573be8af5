//! `supervisor run --rig bearing --clock lockstep --controller FILE`: the
//! bearing as four processes in lock-step, one CSV row per control period.
//! Tick k: the supervisor sends the drive, the plant publishes the state
//! sampled at k and integrates with the answer to k - 1, the sensor reads
//! it, the controller answers; the supervisor waits for that answer before
//! the next drive. The result equals `maglev::bearing::run_closed_loop`
//! with `Timing::OneStepDelay` to the last bit (tested).

use crate::launch::{check_binaries, ChildConfig, Children};
use anyhow::{bail, Context};
use maglev::bearing::BearingRig;
use maglev_bus::bus::{BEARING_COMMAND, BEARING_STATE, DRIVE, SUBSCRIBER_MAX_BUFFER};
use maglev_bus::child::ClockMode;
use maglev_bus::samples::{BearingCommand, BearingState};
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
}

/// What a run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct BearingRunSummary {
    pub ticks: u64,
    /// Largest |gap deviation| per axis, m.
    pub peak_gaps_m: [f64; 4],
    pub touchdowns: u64,
}

/// The CSV header of a bearing recording.
pub const HEADER: &str = "t_s,g_l1_m,g_r1_m,g_l3_m,g_r3_m,i_l1_a,i_r1_a,i_l3_a,i_r3_a,\
                          e_l1_v,e_r1_v,e_l3_v,e_r3_v,touchdowns";

pub fn run(rig: &BearingRig, args: &BearingRunArgs) -> anyhow::Result<BearingRunSummary> {
    if !args.duration_s.is_finite() || args.duration_s <= 0.0 {
        bail!(
            "--duration {} must be a positive number of seconds (the bearing runs lock-step)",
            args.duration_s
        );
    }
    check_binaries(&args.bin_dir)?;
    // The controller file is checked here too, so that a bad one is
    // refused before any process starts.
    maglev::bearing::controller_file::load_for_rig(&args.controller, rig)?;
    let stack = StackName::new(&args.name)?;
    maglev_bus::reclaim(&stack)?;
    struct CleanOnDrop<'a>(&'a StackName);
    impl Drop for CleanOnDrop<'_> {
        fn drop(&mut self) {
            let _ = maglev_bus::clean(self.0);
        }
    }
    let _guard = CleanOnDrop(&stack);
    let result = run_inner(rig, args, &stack);
    maglev_bus::clean(&stack).context("removing the stack's files")?;
    result
}

fn run_inner(
    rig: &BearingRig,
    args: &BearingRunArgs,
    stack: &StackName,
) -> anyhow::Result<BearingRunSummary> {
    let mut out = match &args.record {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    if let Some(o) = out.as_mut() {
        writeln!(o, "{HEADER}")?;
    }
    let node = BusNode::new(stack, "supervisor")?;
    let drives = node.publisher(DRIVE)?;
    let states = node.subscriber(BEARING_STATE, SUBSCRIBER_MAX_BUFFER)?;
    let commands = node.subscriber(BEARING_COMMAND, SUBSCRIBER_MAX_BUFFER)?;
    let cfg = ChildConfig {
        rig: args.rig_arg.clone(),
        name: stack.to_string(),
        clock: ClockMode::Lockstep,
        seed: None,
        rt: "off".to_string(),
        placement: crate::run::Placement::default(),
        trigger: Trigger::Event,
        controller: Some(args.controller.clone()),
    };
    let mut children = Children::start(&args.bin_dir, &cfg, Duration::from_secs(10))?;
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
            let answer = wait_for(&commands, k, &mut children, "command")?;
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
                write_row(o, k as f64 * dt, &s, &answer)?;
            }
        }
        Ok(())
    })();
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
    Ok(BearingRunSummary {
        ticks,
        peak_gaps_m: peak,
        touchdowns,
    })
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
fn write_row(
    o: &mut impl Write,
    t: f64,
    s: &BearingState,
    _answer: &BearingCommand,
) -> anyhow::Result<()> {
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

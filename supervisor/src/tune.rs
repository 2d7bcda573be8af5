//! `supervisor tune`: a rig's auto-tuning sequence (its folder's
//! `RigTuning`, the push-pull axis's of seed 001 for one), in lock-step in
//! this process or against the rig's processes in real time, and what is
//! made of it: one line per stage, the summary or JSON, the plot, the
//! recording and the tuned law's controller file.

use anyhow::Context;
use maglev::rigs::tuning::{RigTuning, StageEnd, TuneOutcome, Tuner};
use maglev::rigs::Sample;
use maglev_bus::bus::DRIVE;
use maglev_bus::{monotonic_ns, BusNode, Drive, StackName, Trigger};
use maglev_runtime::child::ClockMode;
use maglev_stack::launch::{check_binaries, ChildConfig, Children};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Which clock the sequence runs in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Clock {
    Realtime,
    Lockstep,
}

impl Clock {
    fn as_str(self) -> &'static str {
        match self {
            Clock::Lockstep => "lockstep",
            Clock::Realtime => "realtime",
        }
    }
}

/// Where and how `supervisor tune` runs.
#[derive(Debug, Clone)]
pub struct TuneOptions {
    /// The rig as the user named it (the children load it the same way).
    pub rig_arg: String,
    pub name: String,
    pub clock: Clock,
    /// `--json-out FILE`: the report's JSON written there.
    pub json_out: Option<PathBuf>,
    /// `--json`: the report's JSON on stdout, in place of the summary;
    /// the progress lines go to stderr.
    pub json_stdout: bool,
    pub plot: Option<PathBuf>,
    pub bin_dir: PathBuf,
    /// `--record`: every stage's ticks in one file, CSV or MCAP.
    pub record: Option<PathBuf>,
}

/// Runs the sequence; prints one line per stage and a summary (with
/// `json_stdout`: the lines on stderr, the JSON in place of the summary).
/// Returns the outcome (a failed stage is an outcome with `succeeded ==
/// false`).
pub fn run<R: RigTuning>(
    rig: &R,
    tune: &R::TuneOptions,
    opts: &TuneOptions,
) -> anyhow::Result<TuneOutcome> {
    // Made first, whichever the clock: it refuses bad options before
    // anything starts (lock-step then runs the rig's own in-process loop).
    let tuner = rig.tuner(tune)?;
    if let Some(p) = &opts.record {
        maglev_stack::record::Format::of(p)?;
    }
    // The stage under way on a terminal's stderr; each stage's line once
    // it ended: on stdout, or on stderr when stdout carries the JSON (to
    // a closed stdout it is dropped, the run goes on).
    let stages = rig.tune_stages();
    let progress = maglev_stack::progress::Progress::steps(stages.len() as u64, "stages");
    if let Some(first) = stages.first() {
        progress.message(first);
    }
    let mut print = |end: &StageEnd| {
        progress.suspend(|| {
            if opts.json_stdout {
                use std::io::Write as _;
                let _ = writeln!(std::io::stderr(), "{}", end.line);
            } else {
                let _ = maglev_stack::output::println(&end.line);
            }
        });
        progress.inc();
        if let Some(next) = end.next {
            progress.message(next);
        }
    };
    let outcome = match opts.clock {
        Clock::Lockstep => rig.tune_lockstep(tune, &mut print)?,
        Clock::Realtime => {
            let stack = StackName::new(&opts.name)?;
            run_realtime(rig, tuner, opts, &stack, &mut print)?
        }
    };
    drop(progress);
    let mut json = outcome.json.clone();
    json["clock"] = serde_json::json!(opts.clock.as_str());
    if let Some(path) = &opts.json_out {
        std::fs::write(path, serde_json::to_string_pretty(&json)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &opts.plot {
        crate::plot::draw_figure(path, &outcome.figure)
            .with_context(|| format!("drawing {}", path.display()))?;
    }
    if let Some(path) = &opts.record {
        record(path, rig, tune, opts, &outcome)?;
    }
    if opts.json_stdout {
        maglev_stack::output::json(&json)?;
    } else {
        maglev_stack::output::print(&outcome.summary)?;
    }
    Ok(outcome)
}

/// Writes the sequence's ticks as the rig's recording, every stage in one
/// file (the columns the sequence does not trace are NaN, null in MCAP).
/// Each stage's end is an event (kind `stage`, child `tuner`) at its last
/// tick.
fn record<R: RigTuning>(
    path: &Path,
    rig: &R,
    tune: &R::TuneOptions,
    opts: &TuneOptions,
    outcome: &TuneOutcome,
) -> anyhow::Result<()> {
    use maglev_bus::join::{Row, MAX_COLUMNS};
    use maglev_stack::record::{Delivery, EventRecord, Recorder, RunInfo};
    let mut info = RunInfo::new(rig, "supervisor tune", opts.clock.as_str());
    for (key, v) in R::tune_info(tune) {
        info.set(key, v);
    }
    if opts.clock == Clock::Realtime {
        info.set("stack", &opts.name);
    }
    let mut recorder = Recorder::create::<R>(Some(path), &info, Delivery::Inline)?;
    let mut row = Row {
        seq: 0,
        values: [f64::NAN; MAX_COLUMNS],
        len: R::COLUMNS.len(),
    };
    let stage_event = |line: &str, t_s: f64| EventRecord {
        t_s,
        kind: "stage".into(),
        child: "tuner".into(),
        text: line.split_whitespace().collect::<Vec<_>>().join(" "),
    };
    for (k, values) in outcome.rows.iter().enumerate() {
        row.seq = k as u64;
        for (slot, v) in row.values.iter_mut().zip(values) {
            *slot = *v;
        }
        recorder.row(&row);
        for (_, line) in outcome.stage_ends.iter().filter(|(e, _)| *e == Some(k)) {
            recorder.event(stage_event(line, values[0]));
        }
    }
    // A stage with no tick of its own (none so far) is still told.
    let last_t = outcome.rows.last().map_or(0.0, |r| r[0]);
    for (_, line) in outcome.stage_ends.iter().filter(|(e, _)| e.is_none()) {
        recorder.event(stage_event(line, last_t));
    }
    recorder.finish()
}

/// The sequence against the rig's three processes in real time: the
/// children run the plant, the sensor and the law on their own deadlines;
/// the supervisor reads every measurement, decides, and sends each new
/// law to control-proc over the bus.
fn run_realtime<R: RigTuning>(
    rig: &R,
    tuner: R::Tuner,
    opts: &TuneOptions,
    stack: &StackName,
    on_stage: &mut dyn FnMut(&StageEnd),
) -> anyhow::Result<TuneOutcome> {
    check_binaries(&opts.bin_dir)?;
    let _lock = maglev_stack::launch::reclaim_reporting(stack)?;
    let _guard = maglev_bus::CleanOnDrop(stack);
    let _info = maglev_stack::info::publish(&maglev_stack::info::StackInfo::here(
        stack,
        rig.name(),
        R::KIND.as_str(),
        "realtime",
        "tune",
    ))?;
    let result = realtime_inner(rig, tuner, opts, stack, on_stage);
    maglev_bus::clean(stack).context("removing the stack's files")?;
    result
}

fn realtime_inner<R: RigTuning>(
    rig: &R,
    mut tuner: R::Tuner,
    opts: &TuneOptions,
    stack: &StackName,
    on_stage: &mut dyn FnMut(&StageEnd),
) -> anyhow::Result<TuneOutcome> {
    let node = BusNode::new(stack, "supervisor")?;
    let drives = node.publisher(DRIVE)?;
    let Some(law_topic) = maglev_runtime::param_topic::<R>() else {
        anyhow::bail!(
            "the {} rig has no param topic to send its tuned laws on",
            R::KIND.as_str()
        );
    };
    let laws = node.publisher(law_topic)?;
    let buffer = maglev_bus::bus::SUBSCRIBER_MAX_BUFFER;
    let measurements = node.subscriber(maglev_runtime::measurement_topic::<R>(), buffer)?;
    let states = node.subscriber(maglev_runtime::state_topic::<R>(), buffer)?;
    drives.send(&Drive::default())?;
    let cores = maglev_stack::placement::allowed_cpus();
    let cfg = ChildConfig {
        rig: opts.rig_arg.clone(),
        name: stack.to_string(),
        clock: ClockMode::Realtime,
        seed: None,
        rt: "warn".to_string(),
        placement: maglev_stack::placement::placement(
            &cores,
            Some(maglev_stack::placement::DEFAULT_PRIORITY),
        ),
        trigger: Trigger::Event,
        controller: None,
        controller_cmd: None,
    };
    let mut children = Children::start(&opts.bin_dir, &cfg, Duration::from_secs(10))?;
    // The tuner reads every measurement: below the loops, above the rest
    // of the machine, so that a busy host does not overflow its buffer.
    match maglev_bus::rt::apply_rt_outcome(
        maglev_bus::RtMode::Warn,
        Some(maglev_stack::placement::supervisor_priority(
            maglev_stack::placement::DEFAULT_PRIORITY,
        )),
        None,
    ) {
        Ok(o) => o.warnings.iter().for_each(|w| tracing::warn!("{w}")),
        Err(e) => tracing::warn!("real-time setup of the tuner: {e}"),
    }
    children.start_run(monotonic_ns() + 20_000_000)?;
    maglev_stack::info::mark_running(stack);
    let dt = rig.period_s();
    // Wall-clock bound on the sequence, as in lock-step plus start-up.
    let max_s = rig.tune_bound_s() + 2.0;
    let started = std::time::Instant::now();
    let mut seq0: Option<u64> = None;
    let mut next_seq = 0u64;
    let mut lost = 0u64;
    let mut last_state = R::State::default();
    let mut hold_until: Option<u64> = None;
    let mut problem: Option<String> = None;
    loop {
        if started.elapsed().as_secs_f64() > max_s {
            problem = Some(format!(
                "stage {} did not finish within {max_s:.1} s",
                tuner.stage()
            ));
            break;
        }
        if let Some((name, status)) = children.first_exited() {
            problem = Some(format!(
                "{name} exited ({status}) during stage {}",
                tuner.stage()
            ));
            break;
        }
        if maglev_bus::shutdown_requested() {
            problem = Some("interrupted".into());
            break;
        }
        measurements.wait(Duration::from_millis(100))?;
        while let Some(s) = states.try_recv()? {
            last_state = s;
        }
        while let Some(m) = measurements.try_recv()? {
            let base = *seq0.get_or_insert(m.seq());
            if m.seq() < base + next_seq {
                continue;
            }
            // Deadlines the sensor skipped (host stalls, in which the
            // plant's time stood still too), or samples the buffer lost
            // while the tuner lagged.
            let missing = m.seq() - (base + next_seq);
            if missing > 0 {
                lost += missing;
                tuner.note_gap(missing);
            }
            next_seq = m.seq() - base + 1;
            let law = tuner.step(m.seq() - base, &m, &last_state);
            for end in tuner.ended() {
                on_stage(&end);
            }
            if let Some(law) = law {
                laws.send(&law)?;
            }
            if tuner.finished() && hold_until.is_none() {
                hold_until = Some(m.seq() + (0.2 / dt) as u64);
            }
        }
        if hold_until.is_some_and(|h| base_seq(seq0, next_seq) >= h) {
            break;
        }
    }
    drives.send(&Drive {
        stop: 1,
        ..Drive::default()
    })?;
    let problems = children.stop(Duration::from_secs(2), [false; 3]);
    if lost > 0 {
        tracing::warn!(
            "{lost} measurement number(s) never reached the tuner (deadlines the sensor skipped in host stalls, or its buffer overflowed)"
        );
    }
    for p in problems {
        tracing::warn!("{p}");
    }
    tuner.outcome(problem)
}

/// The sequence number of the newest measurement read.
fn base_seq(seq0: Option<u64>, next: u64) -> u64 {
    seq0.map_or(0, |b| b + next.saturating_sub(1))
}

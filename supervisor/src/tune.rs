//! `supervisor tune`: the auto-tuning sequence of seed 001 on the push-pull
//! rig, its summary, JSON and plot (the paper's Figs. 5-7).

use anyhow::Context;
use maglev::figure::{Cell, Corner, Figure, Line, Panel, PALETTE};
use maglev::rigs::pushpull::tune::Tuner;
use maglev::rigs::pushpull::tune::{
    run_lockstep_reporting, Report, Stage, StageOutcome, Targets, TraceRow,
};
use maglev::rigs::pushpull::PushPullRig;
use maglev::rigs::pushpull::{PushPullState, TuneLaw};
use maglev_bus::bus::DRIVE;
use maglev_bus::{monotonic_ns, BusNode, Drive, StackName, Trigger};
use maglev_runtime::child::ClockMode;
use maglev_stack::launch::{check_binaries, ChildConfig, Children};
use serde_json::json;
use std::f64::consts::PI;
use std::path::Path;
use std::path::PathBuf;
use std::time::Duration;

/// Which clock the sequence runs in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Clock {
    Realtime,
    Lockstep,
}

/// The JSON of a tuning run: the report's fields and the model's wn0.
pub fn report_json(rig: &PushPullRig, report: &Report, clock: Clock) -> serde_json::Value {
    let mut v = serde_json::to_value(report).unwrap_or_else(|e| json!({ "error": e.to_string() }));
    if let Some(o) = v.as_object_mut() {
        o.insert("rig".into(), json!(rig.rig.name));
        o.insert(
            "clock".into(),
            json!(match clock {
                Clock::Lockstep => "lockstep",
                Clock::Realtime => "realtime",
            }),
        );
        o.insert(
            "model_wn0_hz".into(),
            json!(rig.params().wn0() / (2.0 * PI)),
        );
    }
    v
}

fn progress_line(o: &StageOutcome) -> String {
    format!(
        "{:<26} {:>7.3} s  {}  {}",
        o.stage.label(),
        o.duration_s,
        if o.ok { "ok    " } else { "FAILED" },
        o.message
    )
}

/// Where and how `supervisor tune` runs.
#[derive(Debug, Clone)]
pub struct TuneOptions {
    /// The rig as the user named it (the children load it the same way).
    pub rig_arg: String,
    pub name: String,
    pub clock: Clock,
    pub targets: Targets,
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
/// Returns the report (a failed stage is a report with `succeeded ==
/// false`).
pub fn run(rig: &PushPullRig, opts: &TuneOptions) -> anyhow::Result<Report> {
    opts.targets.validate().map_err(anyhow::Error::msg)?;
    if let Some(p) = &opts.record {
        maglev_stack::record::Format::of(p)?;
    }
    // The stage under way on a terminal's stderr; each stage's line once
    // it ended: on stdout, or on stderr when stdout carries the JSON (to
    // a closed stdout it is dropped, the run goes on).
    let progress = maglev_stack::progress::Progress::steps(Stage::ALL.len() as u64, "stages");
    progress.message(Stage::ALL[0].label());
    let mut print = |o: &StageOutcome| {
        progress.suspend(|| {
            if opts.json_stdout {
                use std::io::Write as _;
                let _ = writeln!(std::io::stderr(), "{}", progress_line(o));
            } else {
                let _ = maglev_stack::output::println(&progress_line(o));
            }
        });
        progress.inc();
        let next = Stage::ALL.iter().skip_while(|s| **s != o.stage).nth(1);
        if let Some(next) = next {
            progress.message(next.label());
        }
    };
    let (report, rows) = match opts.clock {
        Clock::Lockstep => run_lockstep_reporting(rig, opts.targets, 0.2, &mut print),
        Clock::Realtime => {
            let stack = StackName::new(&opts.name)?;
            run_realtime(rig, opts, &stack, &mut print)?
        }
    };
    drop(progress);
    let v = report_json(rig, &report, opts.clock);
    if let Some(path) = &opts.json_out {
        std::fs::write(path, serde_json::to_string_pretty(&v)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &opts.plot {
        plot(path, &rows, &report).with_context(|| format!("drawing {}", path.display()))?;
    }
    if let Some(path) = &opts.record {
        record(path, rig, opts, &rows, &report)?;
    }
    if opts.json_stdout {
        maglev_stack::output::json(&v)?;
    } else {
        maglev_stack::output::print(&summary(rig, &report))?;
    }
    Ok(report)
}

/// Writes the sequence's ticks as the push-pull rig's recording, every
/// stage in one file: the tuner's trace fills `x_m`, `x_meas_m` (its
/// calibrated reading), `reference_m`, `current_p_a` and `current_n_a`;
/// the columns it does not trace are NaN (null in MCAP). Each stage's end
/// is an event (kind `stage`, child `tuner`) at its last tick.
pub fn record(
    path: &Path,
    rig: &PushPullRig,
    opts: &TuneOptions,
    rows: &[TraceRow],
    report: &Report,
) -> anyhow::Result<()> {
    use maglev::rigs::Rig;
    use maglev_bus::join::{Row, MAX_COLUMNS};
    use maglev_stack::record::{Delivery, EventRecord, Recorder, RunInfo};
    let clock = match opts.clock {
        Clock::Lockstep => "lockstep",
        Clock::Realtime => "realtime",
    };
    let mut info = RunInfo::new(rig, "supervisor tune", clock);
    info.set("zeta", opts.targets.zeta)
        .set("wn_star", opts.targets.wn_star);
    if opts.clock == Clock::Realtime {
        info.set("stack", &opts.name);
    }
    let mut recorder = Recorder::create::<PushPullRig>(Some(path), &info, Delivery::Inline)?;
    let col = |name: &str| PushPullRig::COLUMNS.iter().position(|c| *c == name);
    let cols = [
        col("t_s"),
        col("x_m"),
        col("x_meas_m"),
        col("reference_m"),
        col("current_p_a"),
        col("current_n_a"),
    ];
    // The row at which each stage ended: its last tick.
    let ends: Vec<Option<usize>> = report
        .stages
        .iter()
        .map(|o| rows.iter().rposition(|r| r.stage == o.stage))
        .collect();
    let mut row = Row {
        seq: 0,
        values: [f64::NAN; MAX_COLUMNS],
        len: PushPullRig::COLUMNS.len(),
    };
    let stage_event = |o: &StageOutcome, t_s: f64| EventRecord {
        t_s,
        kind: "stage".into(),
        child: "tuner".into(),
        text: progress_line(o)
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" "),
    };
    for (k, r) in rows.iter().enumerate() {
        row.seq = k as u64;
        let v = [r.t_s, r.x_m, r.x_meas_m, r.reference_m, r.ip_a, r.in_a];
        for (c, x) in cols.iter().zip(v) {
            if let Some(i) = c {
                row.values[*i] = x;
            }
        }
        recorder.row(&row);
        for (o, _) in report
            .stages
            .iter()
            .zip(&ends)
            .filter(|(_, e)| **e == Some(k))
        {
            recorder.event(stage_event(o, r.t_s));
        }
    }
    // A stage with no tick of its own (none so far) is still told.
    let last_t = rows.last().map_or(0.0, |r| r.t_s);
    for (o, _) in report.stages.iter().zip(&ends).filter(|(_, e)| e.is_none()) {
        recorder.event(stage_event(o, last_t));
    }
    recorder.finish()
}

/// The sequence against the rig's three processes in real time: the
/// children run the plant, the sensor and the law on their own deadlines;
/// the supervisor reads every measurement, decides, and sends each new
/// law to control-proc over the bus.
fn run_realtime(
    rig: &PushPullRig,
    opts: &TuneOptions,
    stack: &StackName,
    on_stage: &mut dyn FnMut(&StageOutcome),
) -> anyhow::Result<(Report, Vec<TraceRow>)> {
    check_binaries(&opts.bin_dir)?;
    let _lock = maglev_stack::launch::reclaim_reporting(stack)?;
    let _guard = maglev_bus::CleanOnDrop(stack);
    let _info = maglev_stack::info::publish(&maglev_stack::info::StackInfo::here(
        stack,
        &rig.rig.name,
        "pushpull",
        "realtime",
        "tune",
    ))?;
    let result = realtime_inner(rig, opts, stack, on_stage);
    maglev_bus::clean(stack).context("removing the stack's files")?;
    result
}

fn realtime_inner(
    rig: &PushPullRig,
    opts: &TuneOptions,
    stack: &StackName,
    on_stage: &mut dyn FnMut(&StageOutcome),
) -> anyhow::Result<(Report, Vec<TraceRow>)> {
    let node = BusNode::new(stack, "supervisor")?;
    let drives = node.publisher(DRIVE)?;
    let Some(law_topic) = maglev_runtime::param_topic::<PushPullRig>() else {
        anyhow::bail!("the push-pull rig has no law topic");
    };
    let laws = node.publisher(law_topic)?;
    let buffer = maglev_bus::bus::SUBSCRIBER_MAX_BUFFER;
    let measurements =
        node.subscriber(maglev_runtime::measurement_topic::<PushPullRig>(), buffer)?;
    let states = node.subscriber(maglev_runtime::state_topic::<PushPullRig>(), buffer)?;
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
    let mut tuner = Tuner::new(rig, opts.targets);
    let dt = rig.sensor_period_s();
    // Wall-clock bound on the sequence, as in lock-step plus start-up.
    let max_s = maglev::rigs::pushpull::tune::sequence_bound_s(rig) + 2.0;
    let started = std::time::Instant::now();
    let mut rows = Vec::new();
    let mut seq0: Option<u64> = None;
    let mut next_seq = 0u64;
    let mut law_seq = 0u64;
    let mut lost = 0u64;
    let mut last_state = PushPullState::default();
    let mut hold_until: Option<u64> = None;
    let mut problem: Option<String> = None;
    loop {
        if started.elapsed().as_secs_f64() > max_s {
            problem = Some(format!(
                "stage {} did not finish within {max_s:.1} s",
                tuner.stage().label()
            ));
            break;
        }
        if let Some((name, status)) = children.first_exited() {
            problem = Some(format!(
                "{name} exited ({status}) during stage {}",
                tuner.stage().label()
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
            let base = *seq0.get_or_insert(m.seq);
            if m.seq < base + next_seq {
                continue;
            }
            // Deadlines the sensor skipped (host stalls, in which the
            // plant's time stood still too), or samples the buffer lost
            // while the tuner lagged.
            let missing = m.seq - (base + next_seq);
            if missing > 0 {
                lost += missing;
                tuner.note_gap(missing);
            }
            next_seq = m.seq - base + 1;
            let ended = tuner.report.stages.len();
            let step = tuner.step(m.x_m);
            for o in &tuner.report.stages[ended..] {
                on_stage(o);
            }
            if let Some(ch) = tuner.take_change() {
                // In measurement numbers: as many after this one as the
                // tuner's ticks say (deadlines the sensor skipped in host
                // stalls are no time for the rig, nor for the tuner).
                let this_tick = tuner.ticks() - 1;
                let from_seq = m.seq + ch.from_tick.saturating_sub(this_tick);
                law_seq += 1;
                laws.send(&TuneLaw::new(law_seq, from_seq, &ch.law, &ch.calibration))?;
            }
            let (ip, in_) = (last_state.current_p_a, last_state.current_n_a);
            rows.push(TraceRow {
                t_s: (m.seq - base) as f64 * dt,
                stage: step.stage,
                x_m: last_state.x_m,
                x_meas_m: step.x,
                reference_m: step.reference,
                ip_a: ip,
                in_a: in_,
                in_contact: last_state.x_m.abs() >= rig.rotor.touchdown_m,
            });
            if tuner.finished() && hold_until.is_none() {
                hold_until = Some(m.seq + (0.2 / dt) as u64);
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
    let mut report = tuner.report;
    if lost > 0 {
        tracing::warn!(
            "{lost} measurement number(s) never reached the tuner (deadlines the sensor skipped in host stalls, or its buffer overflowed)"
        );
    }
    if let Some(p) = problem {
        report.succeeded = false;
        report.failure.get_or_insert(p);
    }
    for p in problems {
        tracing::warn!("{p}");
    }
    Ok((report, rows))
}

/// The sequence number of the newest measurement read.
fn base_seq(seq0: Option<u64>, next: u64) -> u64 {
    seq0.map_or(0, |b| b + next.saturating_sub(1))
}

pub fn summary(rig: &PushPullRig, r: &Report) -> String {
    let model = rig.params().wn0() / (2.0 * PI);
    let o = |v: Option<f64>, scale: f64, prec: usize| match v {
        Some(x) => format!("{:.*}", prec, x * scale),
        None => "-".to_string(),
    };
    let mut s = String::new();
    s += &format!(
        "wn0: identified {} Hz, model {model:.2} Hz\n",
        o(r.identified_wn0_hz, 1.0, 2)
    );
    s += &format!(
        "offset: {} µm -> {} µm; bias of magnet p {} A -> {} A\n",
        o(r.offset_before_m, 1e6, 3),
        o(r.offset_after_m, 1e6, 3),
        o(r.bias_before_a, 1.0, 4),
        o(r.bias_after_a, 1.0, 4)
    );
    s += &format!(
        "PD: Kp* = {}, Kd* = {}: zeta = {} (target {}), wn* = {} (target {})\n",
        o(r.kp_star, 1.0, 3),
        o(r.kd_star, 1.0, 3),
        o(r.measured_zeta, 1.0, 3),
        r.target_zeta,
        o(r.measured_wn_star, 1.0, 3),
        r.target_wn_star
    );
    match &r.failure {
        Some(f) => s += &format!("tuning FAILED: {f}; the coils are off\n"),
        None => s += "tuning succeeded: levitating with the tuned gains\n",
    }
    s
}

/// Three panels: the relay oscillation (Fig. 5), the offset during the
/// bias adjustment (Fig. 6), the first and the last initial-value
/// response of the PD tuning (Fig. 7).
pub fn plot(path: &Path, rows: &[TraceRow], report: &Report) -> anyhow::Result<()> {
    crate::plot::draw_figure(path, &figure(rows, report))
}

/// The figure [`plot`] draws.
fn figure(rows: &[TraceRow], report: &Report) -> Figure {
    let in_stage = |s: Stage| -> Vec<(f64, f64)> {
        rows.iter()
            .filter(|r| r.stage == s && r.x_meas_m.is_finite())
            .map(|r| (r.t_s, r.x_meas_m * 1e6))
            .collect()
    };
    // The relay's last 100 ms, as in Fig. 5.
    let relay = in_stage(Stage::Relay);
    let relay_end = relay.last().map(|p| p.0).unwrap_or(0.0);
    let relay: Vec<(f64, f64)> = relay
        .into_iter()
        .filter(|p| p.0 >= relay_end - 0.1)
        .map(|(t, x)| ((t - relay_end + 0.1) * 1e3, x))
        .collect();
    let relay =
        Panel::new("(b) relay oscillation", "t (ms)", "x (µm)").lines(lines(vec![("x", relay)]));
    let bias = in_stage(Stage::BiasAdjustment);
    let smooth = moving_mean(&bias, 50);
    let bias = Panel::new("(d) bias adjustment", "t (s)", "x (µm)")
        .legend(Corner::LowerRight)
        .lines(lines(vec![("x", bias), ("10 ms mean", smooth)]));
    // Responses of stage (e): segments between reference changes.
    let tuning: Vec<&TraceRow> = rows.iter().filter(|r| r.stage == Stage::PdTuning).collect();
    let mut segments: Vec<Vec<&TraceRow>> = Vec::new();
    for r in tuning {
        match segments.last_mut() {
            Some(seg) if seg.last().is_some_and(|l| l.reference_m == r.reference_m) => seg.push(r),
            _ => segments.push(vec![r]),
        }
    }
    let normalised = |seg: &[&TraceRow]| -> Vec<(f64, f64)> {
        let Some(first) = seg.first() else {
            return Vec::new();
        };
        // As a unit step: from the mean before the step to the final value.
        let t0 = first.t_s;
        let x0 = first.x_meas_m;
        let tail = &seg[seg.len() - seg.len() / 5..];
        let fin = tail.iter().map(|r| r.x_meas_m).sum::<f64>() / tail.len().max(1) as f64;
        seg.iter()
            .map(|r| ((r.t_s - t0) * 1e3, (r.x_meas_m - x0) / (fin - x0)))
            .collect()
    };
    let mut series = Vec::new();
    if let Some(first) = segments.first() {
        series.push(("before tuning", normalised(first)));
    }
    if segments.len() > 1 {
        if let Some(last) = segments.last() {
            series.push(("after tuning", normalised(last)));
        }
    }
    let title = match (report.measured_zeta, report.measured_wn_star) {
        (Some(z), Some(w)) => format!("(e) responses: zeta {z:.2}, wn* {w:.2}"),
        _ => "(e) responses".to_string(),
    };
    let mut responses = Panel::new(title, "t after the step (ms)", "x, normalised");
    if series.len() > 1 {
        responses = responses.legend(Corner::LowerRight);
    }
    let responses = responses.lines(lines(series));
    Figure {
        width: 1500,
        height: 500,
        columns: 3,
        cells: vec![
            Cell::Panel(relay),
            Cell::Panel(bias),
            Cell::Panel(responses),
        ],
    }
}

/// Mean of each point's last `n` values (fewer at the start).
fn moving_mean(pts: &[(f64, f64)], n: usize) -> Vec<(f64, f64)> {
    let mut sum = 0.0;
    pts.iter()
        .enumerate()
        .map(|(k, &(t, y))| {
            sum += y;
            if k >= n {
                sum -= pts[k - n].1;
            }
            (t, sum / (k + 1).min(n) as f64)
        })
        .collect()
}

/// The lines of a panel, blue then red.
fn lines(series: Vec<(&str, Vec<(f64, f64)>)>) -> Vec<Line> {
    let colours = [PALETTE[0], PALETTE[3]];
    series
        .into_iter()
        .zip(colours.into_iter().cycle())
        .map(|((name, points), colour)| Line::new(name, points, colour))
        .collect()
}

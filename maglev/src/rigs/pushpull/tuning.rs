//! `supervisor tune` of the push-pull axis: the auto-tuning sequence of
//! seed 001 (`tune`) as the stack runs it, its flags, and what is made of
//! its result: the report's JSON and summary, the recording's rows, the
//! figure of Figs. 5-7 and the tuned PD law as a controller file.

use super::tune::{
    run_lockstep_reporting, sequence_bound_s, Report, Stage, StageOutcome, Targets, TraceRow, Tuner,
};
use super::{Gains, PushPullMeasurement, PushPullRig, PushPullState, TuneLaw};
use crate::figure::{Cell, Corner, Figure, Line, Panel, PALETTE};
use crate::rigs::tuning::{RigTuning, StageEnd, TuneOutcome};
use crate::rigs::{KindOptions, RigRecording};
use serde_json::json;
use std::f64::consts::PI;

/// `supervisor tune`'s flags of the push-pull axis: the reference model.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
#[group(skip)]
pub struct PushPullTuneOptions {
    /// Push-pull: damping ratio of the reference model (default 0.5).
    #[arg(long, allow_hyphen_values = true)]
    pub zeta: Option<f64>,
    /// Push-pull: natural frequency of the reference model, in units of
    /// the identified wn0 (default 1).
    #[arg(long, allow_hyphen_values = true)]
    pub wn_star: Option<f64>,
}

impl KindOptions for PushPullTuneOptions {
    fn given(&self) -> Vec<&'static str> {
        [("--zeta", self.zeta), ("--wn-star", self.wn_star)]
            .into_iter()
            .filter_map(|(flag, v)| v.map(|_| flag))
            .collect()
    }
}

impl PushPullTuneOptions {
    /// The reference model asked for, the defaults where a flag is not
    /// given.
    fn chosen(&self) -> Targets {
        Targets {
            zeta: self.zeta.unwrap_or(0.5),
            wn_star: self.wn_star.unwrap_or(1.0),
        }
    }

    /// The reference model asked for, checked.
    pub fn targets(&self) -> anyhow::Result<Targets> {
        let targets = self.chosen();
        targets.validate().map_err(anyhow::Error::msg)?;
        Ok(targets)
    }
}

/// The measurements the result is held for after the sequence, s.
const HOLD_S: f64 = 0.2;

impl RigTuning for PushPullRig {
    type TuneOptions = PushPullTuneOptions;
    type Tuner = PushPullTuner;
    const TUNES: bool = true;

    fn tuner(&self, options: &PushPullTuneOptions) -> anyhow::Result<PushPullTuner> {
        Ok(PushPullTuner {
            tuner: Tuner::new(self, options.targets()?),
            rig: self.clone(),
            rows: Vec::new(),
            law_seq: 0,
            told: 0,
        })
    }

    fn tune_lockstep(
        &self,
        options: &PushPullTuneOptions,
        on_stage: &mut dyn FnMut(&StageEnd),
    ) -> anyhow::Result<TuneOutcome> {
        let targets = options.targets()?;
        let (report, rows) =
            run_lockstep_reporting(self, targets, HOLD_S, &mut |o| on_stage(&stage_end(o)));
        Ok(outcome(self, report, &rows))
    }

    fn tune_stages(&self) -> &'static [&'static str] {
        const LABELS: [&str; Stage::ALL.len()] = {
            let mut labels = [""; Stage::ALL.len()];
            let mut i = 0;
            while i < labels.len() {
                labels[i] = Stage::ALL[i].label();
                i += 1;
            }
            labels
        };
        &LABELS
    }

    fn tune_bound_s(&self) -> f64 {
        sequence_bound_s(self)
    }

    fn tune_info(options: &PushPullTuneOptions) -> Vec<(&'static str, f64)> {
        let t = options.chosen();
        vec![("zeta", t.zeta), ("wn_star", t.wn_star)]
    }
}

/// The sequence against the axis's processes: it reads every measurement
/// and sends each new law to control-proc.
pub struct PushPullTuner {
    tuner: Tuner,
    rig: PushPullRig,
    rows: Vec<TraceRow>,
    law_seq: u64,
    /// The stages already told.
    told: usize,
}

impl crate::rigs::tuning::Tuner<PushPullRig> for PushPullTuner {
    fn stage(&self) -> &'static str {
        self.tuner.stage().label()
    }

    fn note_gap(&mut self, missing: u64) {
        self.tuner.note_gap(missing)
    }

    fn step(&mut self, k: u64, m: &PushPullMeasurement, state: &PushPullState) -> Option<TuneLaw> {
        let step = self.tuner.step(m.x_m);
        let law = self.tuner.take_change().map(|ch| {
            // In measurement numbers: as many after this one as the
            // tuner's ticks say (deadlines the sensor skipped in host
            // stalls are no time for the rig, nor for the tuner).
            let this_tick = self.tuner.ticks() - 1;
            let from_seq = m.seq + ch.from_tick.saturating_sub(this_tick);
            self.law_seq += 1;
            TuneLaw::new(self.law_seq, from_seq, &ch.law, &ch.calibration)
        });
        self.rows.push(TraceRow {
            t_s: k as f64 * self.rig.sensor_period_s(),
            stage: step.stage,
            x_m: state.x_m,
            x_meas_m: step.x,
            reference_m: step.reference,
            ip_a: state.current_p_a,
            in_a: state.current_n_a,
            in_contact: state.x_m.abs() >= self.rig.rotor.touchdown_m,
        });
        law
    }

    fn ended(&mut self) -> Vec<StageEnd> {
        let stages = &self.tuner.report.stages[self.told..];
        self.told = self.tuner.report.stages.len();
        stages.iter().map(stage_end).collect()
    }

    fn finished(&self) -> bool {
        self.tuner.finished()
    }

    fn outcome(self, problem: Option<String>) -> anyhow::Result<TuneOutcome> {
        let mut report = self.tuner.report;
        if let Some(p) = problem {
            report.succeeded = false;
            report.failure.get_or_insert(p);
        }
        Ok(outcome(&self.rig, report, &self.rows))
    }
}

fn stage_end(o: &StageOutcome) -> StageEnd {
    StageEnd {
        line: stage_line(o),
        next: Stage::ALL
            .iter()
            .skip_while(|s| **s != o.stage)
            .nth(1)
            .map(|s| s.label()),
    }
}

/// A stage's line: its name, how long it took, whether it succeeded, and
/// what it found.
fn stage_line(o: &StageOutcome) -> String {
    format!(
        "{:<26} {:>7.3} s  {}  {}",
        o.stage.label(),
        o.duration_s,
        if o.ok { "ok    " } else { "FAILED" },
        o.message
    )
}

/// What `supervisor tune` makes of a finished sequence.
fn outcome(rig: &PushPullRig, report: Report, rows: &[TraceRow]) -> TuneOutcome {
    let controller_file = Gains::from_report(rig, &report).map(|g| {
        let header = "The push-pull axis's PD law as `supervisor tune --out FILE` found it\n\
                      (seed 001, Fig. 1): run it with `supervisor run --rig pushpull --controller FILE`.";
        let method = "auto-tuning of seed 001: sensor calibration, relay feedback, bias \
                      integrator, initial-value responses (eq. 19)";
        g.to_controller_file(rig, method).to_toml(header)
    });
    // The row at which each stage ended: its last tick.
    let stage_ends = report
        .stages
        .iter()
        .map(|o| (rows.iter().rposition(|r| r.stage == o.stage), stage_line(o)))
        .collect();
    TuneOutcome {
        succeeded: report.succeeded,
        failure: report.failure.clone(),
        json: report_json(rig, &report),
        summary: summary(rig, &report),
        rows: recording_rows(rows),
        stage_ends,
        figure: figure(rows, &report),
        controller_file,
    }
}

/// The report's fields, the rig's name and the model's wn0.
fn report_json(rig: &PushPullRig, report: &Report) -> serde_json::Value {
    let mut v = serde_json::to_value(report).unwrap_or_else(|e| json!({ "error": e.to_string() }));
    if let Some(o) = v.as_object_mut() {
        o.insert("rig".into(), json!(rig.rig.name));
        o.insert(
            "model_wn0_hz".into(),
            json!(rig.params().wn0() / (2.0 * PI)),
        );
    }
    v
}

/// The ticks as the axis's recording: the trace fills `x_m`, `x_meas_m`
/// (the tuner's calibrated reading), `reference_m`, `current_p_a` and
/// `current_n_a`; the columns it does not trace are NaN.
fn recording_rows(rows: &[TraceRow]) -> Vec<Vec<f64>> {
    let col = |name: &str| PushPullRig::COLUMNS.iter().position(|c| *c == name);
    let cols = [
        col("t_s"),
        col("x_m"),
        col("x_meas_m"),
        col("reference_m"),
        col("current_p_a"),
        col("current_n_a"),
    ];
    rows.iter()
        .map(|r| {
            let mut row = vec![f64::NAN; PushPullRig::COLUMNS.len()];
            let v = [r.t_s, r.x_m, r.x_meas_m, r.reference_m, r.ip_a, r.in_a];
            for (c, x) in cols.iter().zip(v) {
                if let Some(i) = c {
                    row[*i] = x;
                }
            }
            row
        })
        .collect()
}

/// The lines printed at the end of a tuning.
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

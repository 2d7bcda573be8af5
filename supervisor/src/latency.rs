//! `supervisor latency`: runs the stack in real time, then, in the same
//! invocation and on the same cores and priority, the baselines (cyclictest
//! or the project's own timer loop, and a raw two-process iceoryx2 hop),
//! and reports every loop and hop against the budgets and its baseline.

use crate::baseline::{self, Baseline, CpuLoad};
use anyhow::bail;
use maglev::rigs::registry::RigVisitor;
use maglev::rigs::Rig;
use maglev_bus::stats::{LatencyHistogram, Summary, HIST_BUCKETS};
use maglev_bus::RtMode;
use maglev_bus::{LoopStats, Trigger};
use maglev_stack::run::{self, RunArgs, RunSummary};
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Duration;

/// The processes whose loops report statistics, in `RunSummary::loops` order.
pub const LOOPS: [&str; 3] = ["plant", "sensor", "control"];

/// Which baseline a row is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Against {
    /// Wake-up of a timer loop: cyclictest's wake-up latency.
    Cyclictest,
    /// A hop between processes, or an event wake-up: the raw iceoryx2 hop.
    Iceoryx2Hop,
    /// Work inside a loop: no baseline; shown against the sensor period.
    Budget,
}

/// One row of the report.
#[derive(Debug, Clone)]
pub struct Row {
    /// `loops.control.wakeup`, `hops.sensor_to_actuator`, …
    pub path: String,
    pub histogram: LatencyHistogram,
    pub against: Against,
}

/// Everything the report is made of.
pub struct Measured {
    pub rows: Vec<Row>,
    pub cyclictest: Baseline,
    pub iceoryx2_hop: Baseline,
    pub trigger: Trigger,
    pub sensor_period_us: f64,
    pub chopper_period_us: f64,
    pub meta: Value,
}

/// The rows of a real-time run: each loop's wake-up and compute, the
/// supervisor's loop, then the hops in path order.
pub fn rows(summary: &RunSummary) -> Vec<Row> {
    let mut rows = loop_rows(&summary.loops);
    rows.push(Row {
        path: "loops.supervisor.wakeup".into(),
        histogram: *summary.supervisor_wakeup,
        against: Against::Cyclictest,
    });
    for (name, h) in summary.hops.named() {
        let against = if name == "controller_compute" {
            Against::Budget
        } else {
            Against::Iceoryx2Hop
        };
        rows.push(Row {
            path: format!("hops.{name}"),
            histogram: *h,
            against,
        });
    }
    rows
}

/// Each loop's wake-up (against cyclictest for a timer loop, the raw hop
/// for an event-woken one) and its work.
fn loop_rows(loops: &[Option<Box<LoopStats>>; 3]) -> Vec<Row> {
    let mut rows = Vec::new();
    for (name, stats) in LOOPS.iter().zip(loops) {
        let Some(s) = stats else { continue };
        let trigger = Trigger::from_u32(s.trigger).unwrap_or(Trigger::Timer);
        let wake_against = if trigger == Trigger::Timer {
            Against::Cyclictest
        } else {
            Against::Iceoryx2Hop
        };
        rows.push(Row {
            path: format!("loops.{name}.wakeup"),
            histogram: s.wakeup,
            against: wake_against,
        });
        rows.push(Row {
            path: format!("loops.{name}.compute"),
            histogram: s.compute,
            against: Against::Budget,
        });
    }
    rows
}

/// The trigger the controller's loop reported, if it reported.
pub fn control_trigger(loops: &[Option<Box<LoopStats>>; 3]) -> Option<Trigger> {
    loops[2].as_ref().and_then(|s| Trigger::from_u32(s.trigger))
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (a.is_finite() && b.is_finite() && b > 0.0).then(|| a / b)
}

fn stat_json(s: &Summary) -> Value {
    json!({
        "count": s.count,
        "min_us": s.min_us,
        "mean_us": s.mean_us,
        "p50_us": s.p50_us,
        "p99_us": s.p99_us,
        "p999_us": s.p999_us,
        "p9999_us": s.p9999_us,
        "max_us": s.max_us,
        "misses": s.misses,
    })
}

impl Measured {
    fn baseline_of(&self, a: Against) -> Option<(&'static str, Summary)> {
        match a {
            Against::Cyclictest => Some(("cyclictest", self.cyclictest.histogram.summary())),
            Against::Iceoryx2Hop => Some(("iceoryx2_hop", self.iceoryx2_hop.histogram.summary())),
            Against::Budget => None,
        }
    }

    /// The JSON report: `loops`, `hops`, `baseline`, each statistic with
    /// `count, min_us, mean_us, p50_us, p99_us, p999_us, p9999_us, max_us, misses`; a row also
    /// names its baseline and its p50/p99 ratios to it.
    pub fn json(&self) -> Value {
        let mut loops = serde_json::Map::new();
        let mut hops = serde_json::Map::new();
        for r in &self.rows {
            let s = r.histogram.summary();
            let mut v = stat_json(&s);
            match self.baseline_of(r.against) {
                Some((name, b)) => {
                    v["baseline"] = json!(name);
                    v["p50_ratio"] = json!(ratio(s.p50_us, b.p50_us));
                    v["p99_ratio"] = json!(ratio(s.p99_us, b.p99_us));
                }
                None => {
                    v["baseline"] = json!("sensor_period");
                    v["p99_of_budget"] = json!(ratio(s.p99_us, self.sensor_period_us));
                }
            }
            let mut parts = r.path.split('.');
            match (parts.next(), parts.next(), parts.next()) {
                (Some("loops"), Some(process), Some(what)) => {
                    let entry = loops
                        .entry(process.to_string())
                        .or_insert_with(|| json!({}));
                    entry[what] = v;
                }
                (Some("hops"), Some(hop), None) => {
                    hops.insert(hop.to_string(), v);
                }
                _ => {}
            }
        }
        let mut cyc = stat_json(&self.cyclictest.histogram.summary());
        cyc["source"] = json!(self.cyclictest.label);
        let mut hop = stat_json(&self.iceoryx2_hop.histogram.summary());
        hop["source"] = json!(self.iceoryx2_hop.label);
        json!({
            "trigger": self.trigger.as_str(),
            "budgets_us": { "sensor_period": self.sensor_period_us, "chopper_period": self.chopper_period_us },
            "run": self.meta,
            "loops": loops,
            "hops": hops,
            "baseline": { "cyclictest": cyc, "iceoryx2_hop": hop },
        })
    }

    /// The table printed at the end of `supervisor latency`.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{:<30} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>7}  {:<26}",
            "loop / hop (µs)",
            "count",
            "min",
            "mean",
            "p50",
            "p99",
            "p99.9",
            "p99.99",
            "max",
            "misses",
            "p50 / p99 ratio to"
        );
        let line = |out: &mut String, name: &str, s: &Summary, cmp: String| {
            let _ = writeln!(
                out,
                "{:<30} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>7}  {}",
                name,
                s.count,
                s.min_us,
                s.mean_us,
                s.p50_us,
                s.p99_us,
                s.p999_us,
                s.p9999_us,
                s.max_us,
                s.misses,
                cmp
            );
        };
        for r in &self.rows {
            let s = r.histogram.summary();
            let cmp = match self.baseline_of(r.against) {
                Some((name, b)) => format!(
                    "{} / {} {name}",
                    fmt_ratio(ratio(s.p50_us, b.p50_us)),
                    fmt_ratio(ratio(s.p99_us, b.p99_us))
                ),
                None => format!(
                    "p99 = {} of the {:.0} µs period",
                    fmt_percent(ratio(s.p99_us, self.sensor_period_us)),
                    self.sensor_period_us
                ),
            };
            line(&mut out, &r.path, &s, cmp);
        }
        line(
            &mut out,
            "baseline.cyclictest",
            &self.cyclictest.histogram.summary(),
            self.cyclictest.label.clone(),
        );
        line(
            &mut out,
            "baseline.iceoryx2_hop",
            &self.iceoryx2_hop.histogram.summary(),
            self.iceoryx2_hop.label.clone(),
        );
        // The bearing has no chopper: its amplifiers follow each command.
        let chopper = if self.chopper_period_us.is_finite() {
            format!(", chopper period {:.0} µs", self.chopper_period_us)
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "budgets: sensor period {:.0} µs{chopper}; controller trigger: {}",
            self.sensor_period_us,
            self.trigger.as_str()
        );
        out
    }

    /// Every series of the report, for the histogram file and the plot.
    pub fn series(&self) -> Vec<(&str, &LatencyHistogram)> {
        let mut v: Vec<(&str, &LatencyHistogram)> = self
            .rows
            .iter()
            .map(|r| (r.path.as_str(), &r.histogram))
            .collect();
        v.push(("baseline.cyclictest", &self.cyclictest.histogram));
        v.push(("baseline.iceoryx2_hop", &self.iceoryx2_hop.histogram));
        v
    }
}

fn fmt_ratio(r: Option<f64>) -> String {
    r.map_or("-".to_string(), |r| format!("{r:.2}"))
}

fn fmt_percent(r: Option<f64>) -> String {
    r.map_or("-".to_string(), |r| format!("{:.1} %", r * 100.0))
}

/// cyclictest's histogram format: `# Histogram`, one row per µs bucket with
/// a column per series (up to the last non-empty bucket), then the totals,
/// minima, averages, maxima and overflows; a comment names the columns.
pub fn histogram_text(series: &[(&str, &LatencyHistogram)]) -> String {
    let mut out = String::new();
    let names: Vec<&str> = series.iter().map(|(n, _)| *n).collect();
    let _ = writeln!(
        out,
        "# maglev latency histogram, 1 us buckets; columns: {}",
        names.join(" ")
    );
    let _ = writeln!(out, "# Histogram");
    let last = series
        .iter()
        .filter_map(|(_, h)| h.buckets.iter().rposition(|n| *n > 0))
        .max()
        .unwrap_or(0)
        .min(HIST_BUCKETS - 1);
    for us in 0..=last {
        let _ = write!(out, "{us:06}");
        for (_, h) in series {
            let _ = write!(out, "\t{:06}", h.buckets[us]);
        }
        out.push('\n');
    }
    let row = |out: &mut String, label: &str, f: &dyn Fn(&LatencyHistogram) -> String| {
        let _ = write!(out, "# {label}:");
        for (_, h) in series {
            let _ = write!(out, " {}", f(h));
        }
        out.push('\n');
    };
    row(&mut out, "Total", &|h| format!("{:09}", h.count));
    row(&mut out, "Min Latencies", &|h| {
        format!("{:05}", if h.count == 0 { 0 } else { h.min_ns / 1000 })
    });
    row(&mut out, "Avg Latencies", &|h| {
        format!("{:05}", h.sum_ns.checked_div(h.count).unwrap_or(0) / 1000)
    });
    row(&mut out, "Max Latencies", &|h| {
        format!("{:05}", h.max_ns / 1000)
    });
    row(&mut out, "Histogram Overflows", &|h| {
        format!("{:05}", h.overflows)
    });
    out
}

/// Optional load while measuring.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Load {
    None,
    /// `stress-ng --cpu` on the measured cores.
    Cpu,
}

/// The command line of `supervisor latency`.
#[derive(Debug, Clone)]
pub struct LatencyArgs {
    pub rig: String,
    pub name: String,
    pub duration_s: f64,
    pub load: Load,
    /// `--cores`; default the rig file's, else every core.
    pub cores: Option<Vec<usize>>,
    pub trigger: Trigger,
    pub rt: RtMode,
    /// `--priority`; default the rig file's, else [`maglev_stack::placement::DEFAULT_PRIORITY`].
    pub priority: Option<i32>,
    pub bin_dir: PathBuf,
    /// The controller file control-proc runs.
    pub controller: Option<String>,
    /// A controller of one's own in control-proc's place (measured as it is).
    pub controller_cmd: Option<String>,
    /// `--record`: the stack's run, CSV or MCAP.
    pub record: Option<PathBuf>,
}

/// Runs the stack, then the baselines, under the same load, cores and priority.
pub fn measure(a: &LatencyArgs) -> anyhow::Result<Measured> {
    if !(a.duration_s.is_finite() && a.duration_s > 0.0 && a.duration_s <= 3600.0) {
        bail!(
            "--duration {} must be between 0 and 3600 seconds",
            a.duration_s
        );
    }
    maglev::rigs::registry::AnyRig::load(&a.rig)?.visit(Measure { a })
}

struct Measure<'a> {
    a: &'a LatencyArgs,
}

impl RigVisitor for Measure<'_> {
    type Output = anyhow::Result<Measured>;

    fn visit<R: Rig>(self, rig: R) -> anyhow::Result<Measured> {
        measure_rig(self.a, rig)
    }
}

fn measure_rig<R: Rig>(a: &LatencyArgs, rig: R) -> anyhow::Result<Measured> {
    let all_cores: Vec<usize> =
        (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect();
    let plan = run::plan(
        rig.clone(),
        RunArgs {
            rig: a.rig.clone(),
            name: a.name.clone(),
            clock: maglev_stack::clock::RunClock::Realtime,
            duration: Some(a.duration_s),
            reference: None,
            force: None,
            record: a.record.clone(),
            seed: None,
            rt: a.rt,
            bin_dir: a.bin_dir.clone(),
            trigger: a.trigger,
            cores: a.cores.clone(),
            priority: a.priority,
            controller: a.controller.clone(),
            controller_cmd: a.controller_cmd.clone(),
            foxglove: None,
            foxglove_origins: Vec::new(),
            zenoh: None,
            pid_file: None,
        },
    )?;
    // Measure on the cores the stack used; a rig without any runs on all.
    let plan = if plan.cores.is_empty() {
        run::plan(
            rig,
            RunArgs {
                cores: Some(all_cores),
                ..plan.args.clone()
            },
        )?
    } else {
        plan
    };
    let cores = plan.cores.clone();
    let priority = plan
        .placement
        .priority
        .or((a.rt != RtMode::Off).then_some(maglev_stack::placement::DEFAULT_PRIORITY));
    let plan = run::RunPlan {
        placement: maglev_stack::placement::placement(&cores, priority),
        command: "latency",
        ..plan
    };
    let load = match a.load {
        Load::None => None,
        Load::Cpu => Some(CpuLoad::start(&cores)?),
    };
    let duration = Duration::from_secs_f64(a.duration_s);
    let progress = maglev_stack::progress::Progress::steps(3, "phases");
    progress.step(&format!(
        "latency: the {} stack, {:.0} s in real time ...",
        R::KIND.as_str(),
        a.duration_s
    ));
    let summary = run::run(&plan)?;
    if !summary.problems.is_empty() {
        return Err(maglev_stack::Exit::Failed.error(format!(
            "the stack's run failed: {}",
            summary.problems.join("; ")
        )));
    }
    progress.inc();
    progress.step(&format!(
        "latency: the timer baseline, {:.0} s ...",
        a.duration_s
    ));
    let period_ns = plan.rig.period_ns();
    let cyclictest =
        baseline::cyclictest(duration, &cores, priority.unwrap_or(0), period_ns / 1000)?;
    progress.inc();
    progress.step(&format!(
        "latency: the iceoryx2 hop baseline, {:.0} s ...",
        a.duration_s
    ));
    let hop_name: String = a.name.chars().take(20).collect::<String>() + "-hop";
    // Both ends on the core where the stack's event hop (sensor →
    // controller) runs, so that the ratio compares like with like.
    let hop_core = [plan.placement.cpus[2].unwrap_or(0)];
    let iceoryx2_hop = baseline::iceoryx2_hop(
        &hop_name,
        duration,
        &hop_core,
        priority,
        1e9 / period_ns as f64,
    )?;
    let load_label = load.as_ref().map(|l| l.label().to_string());
    drop(load);
    let trigger = control_trigger(&summary.loops).unwrap_or(a.trigger);
    let rt_bits: Vec<u32> = summary
        .loops
        .iter()
        .map(|l| l.as_ref().map_or(0, |s| s.rt))
        .collect();
    Ok(Measured {
        rows: rows(&summary),
        cyclictest,
        iceoryx2_hop,
        trigger,
        sensor_period_us: period_ns as f64 / 1000.0,
        chopper_period_us: plan.rig.amplifier_period_s().map_or(f64::NAN, |p| p * 1e6),
        meta: json!({
            "rig": plan.rig.name(),
            "kind": R::KIND.as_str(),
            "controller": a.controller,
            "duration_s": a.duration_s,
            "load": load_label,
            "cores": cores,
            "rt": a.rt.to_string(),
            "priority": priority,
            "placement": { "plant": plan.placement.cpus[0], "sensor": plan.placement.cpus[1], "control": plan.placement.cpus[2] },
            "rt_achieved": { "plant": rt_bits[0], "sensor": rt_bits[1], "control": rt_bits[2] },
            "rows_recorded": summary.rows,
            "supervisor_overruns": summary.overruns,
            "late_applications": summary.hops.late_applications,
            "uncommanded_applications": summary.hops.uncommanded_applications,
        }),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hist(samples_us: &[u64]) -> LatencyHistogram {
        let mut h = LatencyHistogram::new();
        for us in samples_us {
            h.record(us * 1000 + 500);
        }
        h
    }

    fn measured() -> Measured {
        let mut summary = RunSummary::default();
        let mut plant = LoopStats::new(Trigger::Timer);
        plant.wakeup = hist(&[10, 20, 30, 40]);
        plant.wakeup.misses = 3;
        summary.loops[0] = Some(Box::new(plant));
        let mut control = LoopStats::new(Trigger::Event);
        control.wakeup = hist(&[40, 80]);
        summary.loops[2] = Some(Box::new(control));
        Measured {
            rows: rows(&summary),
            cyclictest: Baseline {
                label: "test timer".into(),
                histogram: hist(&[5, 10, 15, 20]),
            },
            iceoryx2_hop: Baseline {
                label: "test hop".into(),
                histogram: hist(&[20, 40]),
            },
            trigger: Trigger::Event,
            sensor_period_us: 200.0,
            chopper_period_us: 2000.0,
            meta: json!({"duration_s": 1.0}),
        }
    }

    #[test]
    fn json_has_the_schema_and_the_ratios() {
        let v = measured().json();
        let plant = &v["loops"]["plant"]["wakeup"];
        for key in [
            "count", "min_us", "mean_us", "p50_us", "p99_us", "p999_us", "p9999_us", "max_us",
            "misses",
        ] {
            assert!(
                plant.get(key).is_some(),
                "loops.plant.wakeup lacks {key}: {plant}"
            );
            assert!(v["baseline"]["cyclictest"].get(key).is_some());
            assert!(v["baseline"]["iceoryx2_hop"].get(key).is_some());
            assert!(v["hops"]["sensor_to_actuator"].get(key).is_some());
        }
        assert_eq!(plant["count"], 4);
        assert_eq!(plant["misses"], 3);
        assert_eq!(plant["baseline"], "cyclictest");
        // p50 of 10,20,30,40 (+0.5) µs is the bucket edge 21; of 5..20 it is 11.
        assert_eq!(plant["p50_us"], 21.0);
        // The mean of 10.5, 20.5, 30.5 and 40.5 µs.
        assert_eq!(plant["mean_us"], 25.5);
        assert!((plant["p50_ratio"].as_f64().unwrap() - 21.0 / 11.0).abs() < 1e-12);
        // The event-woken controller compares with the iceoryx2 hop.
        assert_eq!(v["loops"]["control"]["wakeup"]["baseline"], "iceoryx2_hop");
        assert_eq!(
            v["loops"]["control"]["compute"]["baseline"],
            "sensor_period"
        );
        assert!(
            v["loops"].get("sensor").is_none(),
            "a loop that did not report is absent"
        );
        assert_eq!(v["baseline"]["cyclictest"]["source"], "test timer");
        assert_eq!(v["trigger"], "event");
        assert_eq!(v["budgets_us"]["chopper_period"], 2000.0);
    }

    #[test]
    fn table_lists_every_row_and_both_baselines() {
        let m = measured();
        let t = m.table();
        for r in &m.rows {
            assert!(t.contains(&r.path), "{} missing:\n{t}", r.path);
        }
        assert!(t.contains("baseline.cyclictest") && t.contains("baseline.iceoryx2_hop"));
        assert!(t.contains("1.91 /"), "plant wake-up p50 ratio 21/11:\n{t}");
        let header: Vec<&str> = t.lines().next().unwrap_or("").split_whitespace().collect();
        assert!(header.contains(&"mean"), "{t}");
        assert!(t.contains("25.5"), "the plant wake-up's mean:\n{t}");
    }

    #[test]
    fn histogram_file_is_in_cyclictest_format() {
        let a = hist(&[0, 2, 2]);
        let b = hist(&[1]);
        let text = histogram_text(&[("a", &a), ("b", &b)]);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[1], "# Histogram");
        assert_eq!(lines[2], "000000\t000001\t000000");
        assert_eq!(lines[3], "000001\t000000\t000001");
        assert_eq!(lines[4], "000002\t000002\t000000");
        assert_eq!(lines[5], "# Total: 000000003 000000001");
        assert!(lines[6].starts_with("# Min Latencies: 00000 00001"));
        assert!(text.contains("# Max Latencies: 00002 00001"));
        assert!(text.contains("# Histogram Overflows: 00000 00000"));
    }
}

//! `supervisor sweep`: one rig file over a grid or a seeded random set of
//! values at any of its TOML paths (mass, gap, supply, sensor noise,
//! controller gains, ...), each case run with `--clock sim` in this
//! process, the cases in parallel on every core, each scored by
//! [`maglev::rigs::judge`] into one summary row.

use anyhow::{bail, Context};
use maglev::rigs::judge::{Judge, Score};
use maglev::rigs::registry::{describe_values, AnyRig, RigVisitor};
use maglev::rigs::Rig;
use maglev::spec::show;
use maglev_bus::{RtMode, Trigger};
use maglev_stack::clock::RunClock;
use maglev_stack::run::{self, RunArgs};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Points of a `LO..HI` range in a grid when no `xN` is given.
pub const DEFAULT_POINTS: usize = 5;
/// More cases than this is a typo, not a sweep.
pub const MAX_CASES: usize = 1_000_000;

/// The values one TOML path takes.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    /// `1.5,2,2.5`
    List(Vec<f64>),
    /// `1.5..2.5` or `1.5..2.5x9`: evenly spaced in a grid (both ends
    /// included), uniform in a random set.
    Range { lo: f64, hi: f64, points: usize },
}

/// `--set PATH=VALUES`.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub path: String,
    pub values: Values,
}

impl Axis {
    /// Parses `magnet.mass_kg=1.5..2.5x5` (or `=1.5,2,2.5`).
    pub fn parse(text: &str) -> anyhow::Result<Axis> {
        let (path, spec) = text.split_once('=').with_context(|| {
            format!("--set {text}: expected PATH=VALUES, e.g. magnet.mass_kg=1.5..2.5x5 or magnet.mass_kg=1.5,2,2.5")
        })?;
        let path = path.trim();
        let valid = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '.';
        if path.is_empty() || !path.chars().all(valid) || path.split('.').any(str::is_empty) {
            bail!("--set {text}: '{path}' is not a dotted TOML path (e.g. magnet.mass_kg)");
        }
        let number = |w: &str| -> anyhow::Result<f64> {
            let v: f64 = w
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("--set {text}: '{w}' is not a number"))?;
            if !v.is_finite() {
                bail!("--set {text}: '{w}' is not a finite number");
            }
            Ok(v)
        };
        let values = match spec.split_once("..") {
            Some((lo, rest)) => {
                let (hi, points) = match rest.split_once('x') {
                    Some((hi, n)) => {
                        let n: usize = n.trim().parse().map_err(|_| {
                            anyhow::anyhow!("--set {text}: 'x{n}' is not a count of points")
                        })?;
                        if n == 0 {
                            bail!("--set {text}: a range needs at least one point");
                        }
                        (hi, n)
                    }
                    None => (rest, DEFAULT_POINTS),
                };
                let (lo, hi) = (number(lo)?, number(hi)?);
                if lo > hi {
                    bail!("--set {text}: the range's low end {lo} is above its high end {hi}");
                }
                Values::Range { lo, hi, points }
            }
            None => Values::List(spec.split(',').map(number).collect::<anyhow::Result<_>>()?),
        };
        Ok(Axis {
            path: path.to_string(),
            values,
        })
    }

    /// `run --set PATH=VALUE`: one path, one value, parsed as a sweep's
    /// axis is.
    pub fn parse_single(text: &str) -> anyhow::Result<(String, f64)> {
        match Axis::parse(text)? {
            Axis {
                path,
                values: Values::List(v),
            } if v.len() == 1 => Ok((path, v[0])),
            _ => bail!(
                "--set {text}: a run takes one value per path (PATH=VALUE); lists and \
                 ranges are for `supervisor sweep`"
            ),
        }
    }

    /// The `--set` text of this axis: [`Axis::parse`] reads it back to
    /// the same values.
    pub fn spec(&self) -> String {
        let values = match &self.values {
            Values::List(v) => v.iter().map(|x| show(*x)).collect::<Vec<_>>().join(","),
            Values::Range { lo, hi, points } => format!("{}..{}x{points}", show(*lo), show(*hi)),
        };
        format!("{}={values}", self.path)
    }

    /// The grid's values of this path.
    fn grid(&self) -> Vec<f64> {
        match &self.values {
            Values::List(v) => v.clone(),
            Values::Range { lo, hi, points: 1 } => vec![(lo + hi) / 2.0],
            Values::Range { lo, hi, points } => (0..*points)
                .map(|i| lo + (hi - lo) * i as f64 / (*points - 1) as f64)
                .collect(),
        }
    }

    fn draw(&self, rng: &mut impl Rng) -> f64 {
        match &self.values {
            Values::List(v) => v[rng.random_range(0..v.len())],
            Values::Range { lo, hi, .. } if lo == hi => *lo,
            Values::Range { lo, hi, .. } => rng.random_range(*lo..=*hi),
        }
    }
}

/// How the cases are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Design {
    /// Every combination of the paths' values.
    Grid,
    /// This many cases, each path drawn at random from a seeded generator.
    Random { cases: usize, seed: u64 },
}

/// The values of every case: one (path, value) per axis.
pub fn cases(axes: &[Axis], design: Design) -> anyhow::Result<Vec<Vec<(String, f64)>>> {
    if axes.is_empty() {
        bail!("give at least one --set PATH=VALUES to sweep");
    }
    match design {
        Design::Grid => {
            let grids: Vec<Vec<f64>> = axes.iter().map(Axis::grid).collect();
            let n = grids
                .iter()
                .try_fold(1usize, |n, g| n.checked_mul(g.len()))
                .filter(|n| *n <= MAX_CASES)
                .with_context(|| format!("the grid has more than {MAX_CASES} cases"))?;
            Ok((0..n)
                .map(|mut i| {
                    // The last axis varies fastest.
                    let mut case = vec![(String::new(), 0.0); axes.len()];
                    for (slot, (axis, g)) in case.iter_mut().zip(axes.iter().zip(&grids)).rev() {
                        *slot = (axis.path.clone(), g[i % g.len()]);
                        i /= g.len();
                    }
                    case
                })
                .collect())
        }
        Design::Random { cases, seed } => {
            if cases == 0 || cases > MAX_CASES {
                bail!("--random {cases}: give 1 to {MAX_CASES} cases");
            }
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            Ok((0..cases)
                .map(|_| {
                    axes.iter()
                        .map(|a| (a.path.clone(), a.draw(&mut rng)))
                        .collect()
                })
                .collect())
        }
    }
}

/// The command line of `supervisor sweep`, parsed.
#[derive(Debug, Clone)]
pub struct SweepArgs {
    pub rig: String,
    pub axes: Vec<Axis>,
    pub design: Design,
    pub duration_s: f64,
    pub reference: Option<String>,
    pub force: Option<String>,
    pub controller: Option<String>,
    pub seed: Option<u64>,
    /// Worker threads (default: every core this process may use).
    pub jobs: Option<usize>,
    /// Show a progress bar on stderr (when it is a terminal).
    pub progress: bool,
}

/// One case's row of the summary.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    pub case: usize,
    pub values: Vec<(String, f64)>,
    /// `None` when the case was refused (its rig file or its run).
    pub score: Option<Score>,
    pub error: Option<String>,
}

/// What a sweep did.
#[derive(Debug, Clone, Serialize)]
pub struct SweepSummary {
    pub rig: String,
    pub duration_s: f64,
    pub threads: usize,
    pub wall_time_s: f64,
    pub cases: Vec<CaseResult>,
}

impl SweepSummary {
    pub fn stable(&self) -> usize {
        self.cases
            .iter()
            .filter(|c| c.score.is_some_and(|s| s.stable))
            .count()
    }

    pub fn refused(&self) -> usize {
        self.cases.iter().filter(|c| c.score.is_none()).count()
    }

    /// One line for the terminal.
    pub fn brief(&self) -> String {
        let n = self.cases.len();
        let (stable, refused) = (self.stable(), self.refused());
        format!(
            "{n} cases of {}, {:.3} s each: {stable} stable, {} unstable, {refused} refused; {:.2} s on {} threads",
            self.rig,
            self.duration_s,
            n - stable - refused,
            self.wall_time_s,
            self.threads
        )
    }

    /// The summary as CSV: the case, its values, then its figures.
    pub fn csv(&self) -> String {
        let mut out = String::from("case");
        if let Some(first) = self.cases.first() {
            for (path, _) in &first.values {
                out.push(',');
                out.push_str(path);
            }
        }
        out.push_str(",overshoot_pct,settling_s,peak_error_m,final_error_m,peak_position_m,touchdowns,stable,error\n");
        for c in &self.cases {
            out.push_str(&c.case.to_string());
            for (_, v) in &c.values {
                out.push_str(&format!(",{}", show(*v)));
            }
            match &c.score {
                Some(s) => out.push_str(&format!(
                    ",{},{},{},{},{},{},{},",
                    s.overshoot_pct,
                    s.settling_s,
                    s.peak_error_m,
                    s.final_error_m,
                    s.peak_position_m,
                    s.touchdowns,
                    s.stable
                )),
                None => out.push_str(",,,,,,,false,"),
            }
            if let Some(e) = &c.error {
                out.push('"');
                out.push_str(&e.replace('"', "'"));
                out.push('"');
            }
            out.push('\n');
        }
        out
    }

    /// The summary as JSON (NaN as null).
    pub fn json(&self) -> serde_json::Value {
        let cases: Vec<serde_json::Value> = self
            .cases
            .iter()
            .map(|c| {
                let values: serde_json::Map<String, serde_json::Value> = c
                    .values
                    .iter()
                    .map(|(p, v)| (p.clone(), maglev_stack::output::json_number(*v)))
                    .collect();
                let score = c.score.map(|s| {
                    serde_json::json!({
                        "overshoot_pct": maglev_stack::output::json_number(s.overshoot_pct),
                        "settling_s": maglev_stack::output::json_number(s.settling_s),
                        "peak_error_m": maglev_stack::output::json_number(s.peak_error_m),
                        "final_error_m": maglev_stack::output::json_number(s.final_error_m),
                        "peak_position_m": maglev_stack::output::json_number(s.peak_position_m),
                        "touchdowns": s.touchdowns,
                        "stable": s.stable,
                    })
                });
                serde_json::json!({
                    "case": c.case,
                    "values": values,
                    "score": score,
                    "error": c.error,
                })
            })
            .collect();
        serde_json::json!({
            "rig": self.rig,
            "duration_s": self.duration_s,
            "threads": self.threads,
            "wall_time_s": self.wall_time_s,
            "stable": self.stable(),
            "refused": self.refused(),
            "cases": cases,
        })
    }
}

/// Runs one case: the rig file with `values`, as `run --clock sim` would.
pub fn run_case(args: &SweepArgs, values: &[(String, f64)]) -> anyhow::Result<Score> {
    let rig = AnyRig::load_with(&args.rig, values)?;
    rig.visit(Case { args, values })
}

struct Case<'a> {
    args: &'a SweepArgs,
    values: &'a [(String, f64)],
}

impl RigVisitor for Case<'_> {
    type Output = anyhow::Result<Score>;

    fn visit<R: Rig>(self, rig: R) -> anyhow::Result<Score> {
        let a = self.args;
        let plan = run::plan(
            rig,
            RunArgs {
                rig: a.rig.clone(),
                name: "sweep".into(),
                clock: RunClock::Sim,
                duration: Some(a.duration_s),
                reference: a.reference.clone(),
                force: a.force.clone(),
                record: None,
                seed: a.seed,
                rt: RtMode::Off,
                bin_dir: PathBuf::new(),
                trigger: Trigger::Event,
                cores: None,
                priority: None,
                controller: a.controller.clone(),
                controller_cmd: None,
                foxglove: None,
                foxglove_origins: Vec::new(),
                zenoh: None,
                pid_file: None,
            },
        )
        .with_context(|| describe_values(self.values))?;
        let ticks = plan.ticks.unwrap_or(0);
        let mut judge = Judge::new(plan.rig.period_s(), ticks);
        // The cases fill every core already.
        run::sim_loop(&plan, run::SimThreads::One, |_, s| {
            judge.tick(&plan.rig.tracking(&s.state, &s.command))
        })?;
        Ok(judge.score())
    }
}

/// Runs every case on `args.jobs` threads (default: every core), in any
/// order, and returns them in case order. Each case's refusal is its row's
/// error and the sweep goes on; if every case is refused, the sweep is.
pub fn run(args: &SweepArgs) -> anyhow::Result<SweepSummary> {
    maglev::spec::check_seconds("--duration", args.duration_s)?;
    let all = cases(&args.axes, args.design)?;
    let rig_name = AnyRig::load(&args.rig)?.visit(RigName)?;
    let threads = args
        .jobs
        .unwrap_or_else(|| maglev_stack::placement::allowed_cpus().len())
        .clamp(1, all.len());
    let bar = if args.progress {
        maglev_stack::progress::Progress::bar(all.len() as u64, "cases")
    } else {
        maglev_stack::progress::Progress::hidden()
    };
    let started = Instant::now();
    let next = AtomicUsize::new(0);
    let (tx, rx) = crossbeam::channel::unbounded::<CaseResult>();
    let mut results: Vec<Option<CaseResult>> = vec![None; all.len()];
    let mut started_threads = 0;
    let mut refused: Option<std::io::Error> = None;
    std::thread::scope(|s| {
        for _ in 0..threads {
            let (tx, next, all) = (tx.clone(), &next, &all);
            let spawned = std::thread::Builder::new().spawn_scoped(s, move || loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(values) = all.get(i) else { break };
                if maglev_bus::shutdown_requested() {
                    break;
                }
                let (score, error) = match run_case(args, values) {
                    Ok(s) => (Some(s), None),
                    Err(e) => (None, Some(format!("{e:#}"))),
                };
                let r = CaseResult {
                    case: i,
                    values: values.clone(),
                    score,
                    error,
                };
                if tx.send(r).is_err() {
                    break;
                }
            });
            // A --jobs beyond what the system lets this process start:
            // the threads that did start do the work.
            match spawned {
                Ok(_) => started_threads += 1,
                Err(e) => {
                    refused = Some(e);
                    break;
                }
            }
        }
        drop(tx);
        for r in rx.iter() {
            bar.inc();
            let i = r.case;
            results[i] = Some(r);
        }
    });
    drop(bar);
    if let Some(e) = refused {
        if started_threads == 0 {
            bail!("cannot start a thread for the sweep ({e}): the system lets this process start no more");
        }
        tracing::warn!(
            "--jobs {threads}: only {started_threads} threads could be started ({e}); the sweep ran on those"
        );
    }
    let threads = started_threads;
    let cases: Vec<CaseResult> = results.into_iter().flatten().collect();
    if cases.len() < all.len() {
        bail!("interrupted after {} of {} cases", cases.len(), all.len());
    }
    // Every case refused: a misspelt path or an argument no case can
    // take, not a finding of the sweep.
    if let Some(e) = cases
        .iter()
        .all(|c| c.score.is_none())
        .then(|| cases.first().and_then(|c| c.error.clone()))
        .flatten()
    {
        bail!("every case was refused; the first: {e}");
    }
    Ok(SweepSummary {
        rig: rig_name,
        duration_s: args.duration_s,
        threads,
        wall_time_s: started.elapsed().as_secs_f64(),
        cases,
    })
}

struct RigName;

impl RigVisitor for RigName {
    type Output = anyhow::Result<String>;
    fn visit<R: Rig>(self, rig: R) -> anyhow::Result<String> {
        Ok(rig.name().to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_specs_parse_and_bad_ones_are_named() {
        let a = Axis::parse("magnet.mass_kg=1.5..2.5x3").unwrap();
        assert_eq!(a.grid(), vec![1.5, 2.0, 2.5]);
        let b = Axis::parse("sensors.seed=1,2,7").unwrap();
        assert_eq!(b.values, Values::List(vec![1.0, 2.0, 7.0]));
        assert_eq!(
            Axis::parse("a.b=0..1").unwrap().grid().len(),
            DEFAULT_POINTS
        );
        for (bad, names) in [
            ("magnet.mass_kg", "PATH=VALUES"),
            ("=1,2", "dotted TOML path"),
            ("a..b=1", "dotted TOML path"),
            ("a.b=1,x", "'x' is not a number"),
            ("a.b=2..1", "above its high end"),
            ("a.b=1..2x0", "at least one point"),
            ("a.b=1..2xq", "count of points"),
            ("a.b=nan", "finite"),
        ] {
            let e = Axis::parse(bad).unwrap_err().to_string();
            assert!(e.contains(names), "{bad}: {e}");
        }
    }

    #[test]
    fn grids_are_every_combination_and_random_sets_repeat_by_seed() {
        let axes = [
            Axis::parse("a.x=1,2").unwrap(),
            Axis::parse("a.y=10..30x3").unwrap(),
        ];
        let g = cases(&axes, Design::Grid).unwrap();
        assert_eq!(g.len(), 6);
        assert_eq!(g[0], vec![("a.x".into(), 1.0), ("a.y".into(), 10.0)]);
        assert_eq!(g[5], vec![("a.x".into(), 2.0), ("a.y".into(), 30.0)]);
        let r1 = cases(&axes, Design::Random { cases: 50, seed: 3 }).unwrap();
        let r2 = cases(&axes, Design::Random { cases: 50, seed: 3 }).unwrap();
        let r3 = cases(&axes, Design::Random { cases: 50, seed: 4 }).unwrap();
        assert_eq!(r1, r2);
        assert_ne!(r1, r3);
        for c in &r1 {
            assert!(c[0].1 == 1.0 || c[0].1 == 2.0);
            assert!((10.0..=30.0).contains(&c[1].1));
        }
        assert!(cases(&[], Design::Grid).is_err());
        assert!(cases(&axes, Design::Random { cases: 0, seed: 1 }).is_err());
    }
}

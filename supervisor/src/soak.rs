//! `supervisor soak`: a real-time run in which a random child is killed
//! (SIGKILL) at seeded random times, and what it takes the stack to come
//! back. Per kill: the time until the position is back within the rig's
//! recovery band of its reference (the suspension: 0.3 mm) and stays there
//! for [`HOLD_S`]; over the
//! run: the children the supervisor killed itself (healthy ones it
//! blamed; there must be none), the touches of a stop the rig must never
//! reach (the suspension's magnet face), and the files the stack left.

use anyhow::{bail, Context};
use maglev::rigs::{Rig, Tracking};
use maglev_bus::join::Row;
use maglev_bus::{RtMode, Trigger};
use maglev_stack::clock::RunClock;
use maglev_stack::run::{self, Fault, RunArgs, RunPlan};
use maglev_stack::watch::{Event, EventKind};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::PathBuf;

/// Back: within the rig's band of the reference for this long without a
/// break (s).
pub const HOLD_S: f64 = 0.25;
/// The error a rig held before a kill is its mean over this long (s).
pub const BEFORE_S: f64 = 0.2;
/// Rows further apart than this are a break (the plant was down).
const ROW_GAP_S: f64 = 0.05;
/// The goal for the recovery time's p99 (s).
pub const RECOVERY_GOAL_S: f64 = 1.0;
/// The first kill comes once the rig has lifted off and settled (s).
pub const WARM_UP_S: f64 = 3.0;

/// What `supervisor soak` is asked to do.
#[derive(Debug, Clone)]
pub struct SoakArgs {
    pub rig: String,
    pub name: String,
    pub kills: u32,
    pub seed: u64,
    /// Seconds between kills, drawn uniformly from this range.
    pub interval_s: (f64, f64),
    pub rt: RtMode,
    pub bin_dir: PathBuf,
    pub record: Option<PathBuf>,
    /// The controller file control-proc runs.
    pub controller: Option<String>,
    /// A controller of one's own in control-proc's place (killed as it is).
    pub controller_cmd: Option<String>,
}

/// Parses `--interval 4..6` (seconds).
pub fn parse_interval(text: &str) -> anyhow::Result<(f64, f64)> {
    let parse = |w: &str| -> anyhow::Result<f64> {
        let v: f64 = w
            .trim()
            .trim_end_matches('s')
            .parse()
            .with_context(|| format!("--interval {text}: '{w}' is not a number of seconds"))?;
        Ok(v)
    };
    let (lo, hi) = match text.split_once("..") {
        Some((lo, hi)) => (parse(lo)?, parse(hi)?),
        None => {
            let v = parse(text)?;
            (v, v)
        }
    };
    // Shorter than a recovery could take, no kill could be judged.
    if !(lo.is_finite() && hi.is_finite()) || lo < HOLD_S + 1.0 || hi < lo || hi > 3600.0 {
        bail!(
            "--interval {text}: give LO..HI seconds with {} <= LO <= HI <= 3600 (e.g. 4..6)",
            HOLD_S + 1.0
        );
    }
    Ok((lo, hi))
}

/// The kills: the first at [`WARM_UP_S`], then one every `interval_s`
/// (uniform), each of a child drawn uniformly; the same for the same seed.
pub fn schedule(kills: u32, seed: u64, interval_s: (f64, f64)) -> Vec<Fault> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut at_s = WARM_UP_S;
    (0..kills)
        .map(|i| {
            if i > 0 {
                at_s += if interval_s.0 < interval_s.1 {
                    rng.random_range(interval_s.0..interval_s.1)
                } else {
                    interval_s.0
                };
            }
            Fault {
                at_s,
                child: rng.random_range(0..maglev_stack::launch::CHILDREN.len()),
            }
        })
        .collect()
}

/// Judges recoveries row by row: each kill is recovered at the first row
/// (at or after it, before the next kill) from which the position's error
/// stays within `band_m` of the error it held before the kill (its mean
/// over [`BEFORE_S`]: none for a rig that holds its reference, the offset
/// of a law without integral action) for [`HOLD_S`]; also counts the
/// landings on the face.
#[derive(Debug, Clone)]
pub struct Recoveries {
    band_m: f64,
    kills_s: Vec<f64>,
    /// The next kill not reached yet.
    next: usize,
    /// The errors of the last [`BEFORE_S`], and what was held before the
    /// kill being recovered from.
    recent: std::collections::VecDeque<(f64, f64)>,
    held_m: f64,
    /// The kill being recovered from, and since when the position has
    /// been within the band.
    open: Option<usize>,
    since_s: Option<f64>,
    last_s: Option<f64>,
    /// The newest reference a row carried, and when: a row whose command
    /// came late (a late answer, now and then) is judged by it.
    reference: Option<(f64, f64)>,
    pub recovery_s: Vec<Option<f64>>,
    pub face_hits: u64,
    on_face: bool,
}

impl Recoveries {
    pub fn new(band_m: f64, kills_s: Vec<f64>) -> Recoveries {
        let n = kills_s.len();
        Recoveries {
            band_m,
            kills_s,
            next: 0,
            recent: std::collections::VecDeque::new(),
            held_m: 0.0,
            open: None,
            since_s: None,
            last_s: None,
            reference: None,
            recovery_s: vec![None; n],
            face_hits: 0,
            on_face: false,
        }
    }

    /// The row of run time `t_s`.
    pub fn row(&mut self, t_s: f64, tr: &Tracking) {
        if tr.face && !self.on_face {
            self.face_hits += 1;
        }
        self.on_face = tr.face;
        let unbroken = self.last_s.is_some_and(|l| t_s - l <= ROW_GAP_S);
        self.last_s = Some(t_s);
        if tr.reference_m.is_finite() {
            self.reference = Some((t_s, tr.reference_m));
        }
        // A row whose command came late is judged by the reference before
        // it; NaN (no command for a while) is outside.
        let error = match self.reference {
            Some((at, r)) if t_s - at <= ROW_GAP_S => tr.position_m - r,
            _ => f64::NAN,
        };
        // A kill not recovered from before the next one stays unrecovered.
        while self.kills_s.get(self.next).is_some_and(|k| t_s >= *k) {
            // After an unrecovered kill, what was held before that one.
            if self.open.is_none() && !self.recent.is_empty() {
                let sum: f64 = self.recent.iter().map(|(_, e)| e).sum();
                self.held_m = sum / self.recent.len() as f64;
            }
            self.open = Some(self.next);
            self.since_s = None;
            self.next += 1;
        }
        if error.is_finite() {
            self.recent.push_back((t_s, error));
        }
        while self.recent.front().is_some_and(|(t, _)| t_s - t > BEFORE_S) {
            self.recent.pop_front();
        }
        let Some(i) = self.open else {
            return;
        };
        if (error - self.held_m).abs() <= self.band_m {
            let since = match self.since_s {
                Some(s) if unbroken => s,
                _ => t_s,
            };
            self.since_s = Some(since);
            if t_s - since >= HOLD_S {
                self.recovery_s[i] = Some(since - self.kills_s[i]);
                self.open = None;
            }
        } else {
            self.since_s = None;
        }
    }
}

/// One kill and how long the stack took to come back from it.
#[derive(Debug, Clone, Serialize)]
pub struct Kill {
    pub at_s: f64,
    pub child: &'static str,
    /// `None`: not back before the next kill (or the end).
    pub recovery_s: Option<f64>,
}

/// What a soak found.
#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    pub rig: String,
    pub seed: u64,
    pub duration_s: f64,
    /// Back: within this of the reference (m).
    pub band_m: f64,
    pub kills: Vec<Kill>,
    /// Children the supervisor killed itself, as stalled: a soak kills
    /// only with SIGKILL, so each of these was blamed wrongly.
    pub supervisor_kills: Vec<String>,
    pub face_hits: u64,
    /// What the stack left in /dev/shm and its root after it ended.
    pub files_left: Vec<String>,
    /// Restarts per child.
    pub restarts: Vec<(&'static str, u32)>,
}

impl SoakReport {
    pub fn recovered(&self) -> usize {
        self.kills.iter().filter(|k| k.recovery_s.is_some()).count()
    }

    /// The `q` quantile of the recovery times (nearest rank), counting an
    /// unrecovered kill as infinitely long; NaN without kills.
    pub fn recovery_quantile(&self, q: f64) -> f64 {
        let mut v: Vec<f64> = self
            .kills
            .iter()
            .map(|k| k.recovery_s.unwrap_or(f64::INFINITY))
            .collect();
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
        v[rank - 1]
    }

    /// Every kill recovered, nobody blamed wrongly, no face touched,
    /// nothing left behind. The recovery time's goal is reported, not
    /// required: it is a timing on a shared machine.
    pub fn passed(&self) -> bool {
        self.recovered() == self.kills.len()
            && self.supervisor_kills.is_empty()
            && self.face_hits == 0
            && self.files_left.is_empty()
    }

    pub fn text(&self) -> String {
        let n = self.kills.len();
        let r = self.recovered();
        let p99 = self.recovery_quantile(0.99);
        let restarts: Vec<String> = self
            .restarts
            .iter()
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        let mut out = format!(
            "soak: {n} kills of the {} rig over {:.1} s (seed {})\n\
             recovered                {r} of {n} ({:.1} %)\n\
             recovery (back within {:.3} mm for {:.2} s)  p50 {:.3} s, p99 {:.3} s, max {:.3} s; goal p99 <= {RECOVERY_GOAL_S:.1} s: {}\n\
             healthy children killed  {}\n\
             face hits                {}\n\
             files left               {}\n\
             restarts                 {}\n",
            self.rig,
            self.duration_s,
            self.seed,
            100.0 * r as f64 / n.max(1) as f64,
            self.band_m * 1e3,
            HOLD_S,
            self.recovery_quantile(0.5),
            p99,
            self.recovery_quantile(1.0),
            if p99 <= RECOVERY_GOAL_S { "met" } else { "missed" },
            self.supervisor_kills.len(),
            self.face_hits,
            self.files_left.len(),
            restarts.join(", "),
        );
        for what in self.supervisor_kills.iter().chain(&self.files_left) {
            out.push_str(&format!("  {what}\n"));
        }
        out
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "rig": self.rig,
            "seed": self.seed,
            "duration_s": self.duration_s,
            "band_m": self.band_m,
            "kills": self.kills.len(),
            "recovered": self.recovered(),
            "recovery_p50_s": maglev_stack::output::json_number(self.recovery_quantile(0.5)),
            "recovery_p99_s": maglev_stack::output::json_number(self.recovery_quantile(0.99)),
            "recovery_max_s": maglev_stack::output::json_number(self.recovery_quantile(1.0)),
            "healthy_children_killed": self.supervisor_kills.len(),
            "face_hits": self.face_hits,
            "files_left": self.files_left,
            "passed": self.passed(),
            "each": self.kills.iter().map(|k| serde_json::json!({
                "at_s": k.at_s,
                "child": k.child,
                "recovery_s": k.recovery_s,
            })).collect::<Vec<_>>(),
        })
    }
}

/// The supervisor's own kills among a run's events.
fn supervisor_kills(events: &[Event]) -> Vec<String> {
    events
        .iter()
        .filter(|e| e.kind == EventKind::Stalled)
        .map(|e| format!("{:.3} s {}: {}", e.t_s, e.process, e.what))
        .collect()
}

/// Runs the soak on `rig`.
pub fn soak<R: Rig>(rig: R, args: &SoakArgs) -> anyhow::Result<SoakReport> {
    if args.kills == 0 {
        bail!("--kills 0: a soak needs at least one kill");
    }
    let faults = schedule(args.kills, args.seed, args.interval_s);
    let last = faults.last().map_or(WARM_UP_S, |f| f.at_s);
    let duration_s = last + args.interval_s.1;
    let mut plan: RunPlan<R> = run::plan(
        rig,
        RunArgs {
            rig: args.rig.clone(),
            name: args.name.clone(),
            clock: RunClock::Realtime,
            duration: Some(duration_s),
            reference: None,
            force: None,
            record: args.record.clone(),
            seed: None,
            rt: args.rt,
            bin_dir: args.bin_dir.clone(),
            trigger: Trigger::Event,
            cores: None,
            priority: None,
            controller: args.controller.clone(),
            controller_cmd: args.controller_cmd.clone(),
            foxglove: None,
            foxglove_origins: Vec::new(),
            zenoh: None,
            pid_file: None,
        },
    )?;
    // The soak judges recovery, not the restart budget: every kill may
    // fall on one child within one window.
    let budget = plan.supervision.max_restarts.max(args.kills);
    if budget > plan.supervision.max_restarts {
        tracing::info!(
            "soak: restart budget raised from {} to {budget} per child within {} s for the soak",
            plan.supervision.max_restarts,
            plan.supervision.restart_window_s
        );
        plan.supervision.max_restarts = budget;
    }
    plan.faults = faults.clone();
    plan.command = "soak";
    let band_m = plan.rig.recovery_band_m();
    let mut judge = Recoveries::new(band_m, faults.iter().map(|f| f.at_s).collect());
    let rig = plan.rig.clone();
    let mut observe = |r: &Row| {
        let values = &r.values[..r.len];
        judge.row(values[0], &rig.row_tracking(values));
    };
    tracing::info!(
        "soak: {} kills of the {} rig over {duration_s:.1} s, stack '{}'",
        args.kills,
        R::KIND.as_str(),
        plan.stack
    );
    let summary = run::run_observed(&plan, Some(&mut observe))
        .context("the soak's run stopped before its end")?;
    let files_left = maglev_bus::stack::leftovers(&plan.stack)
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let restarts = maglev_stack::launch::CHILDREN
        .iter()
        .map(|c| {
            let n = summary
                .events
                .iter()
                .filter(|e| e.process == *c && e.kind == EventKind::Restarting)
                .count() as u32;
            (*c, n)
        })
        .collect();
    let kills = faults
        .iter()
        .zip(&judge.recovery_s)
        .map(|(f, r)| Kill {
            at_s: f.at_s,
            child: maglev_stack::launch::CHILDREN[f.child],
            recovery_s: *r,
        })
        .collect();
    Ok(SoakReport {
        rig: plan.rig.name().to_string(),
        seed: args.seed,
        duration_s,
        band_m,
        kills,
        supervisor_kills: supervisor_kills(&summary.events),
        face_hits: judge.face_hits,
        files_left,
        restarts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(position_m: f64, reference_m: f64) -> Tracking {
        Tracking {
            position_m,
            reference_m,
            contact: false,
            face: false,
        }
    }

    #[test]
    fn the_schedule_is_seeded_spaced_and_covers_every_child() {
        let a = schedule(60, 7, (4.0, 6.0));
        assert_eq!(a, schedule(60, 7, (4.0, 6.0)));
        assert_ne!(a, schedule(60, 8, (4.0, 6.0)));
        assert_eq!(a[0].at_s, WARM_UP_S);
        for w in a.windows(2) {
            let d = w[1].at_s - w[0].at_s;
            assert!((4.0..6.0).contains(&d), "{d}");
        }
        for c in 0..3 {
            assert!(a.iter().any(|f| f.child == c));
        }
    }

    #[test]
    fn intervals_too_short_to_judge_are_refused() {
        assert_eq!(parse_interval("4..6").unwrap(), (4.0, 6.0));
        assert_eq!(parse_interval("5s").unwrap(), (5.0, 5.0));
        for bad in ["0.5..6", "6..4", "x", "4..inf", "-1..2"] {
            assert!(parse_interval(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_recovery_is_the_start_of_a_hold_within_the_band() {
        fn step(r: &mut Recoveries, t: &mut f64, until: f64, pos: f64, refm: f64) {
            while *t < until - 1e-9 {
                r.row(*t, &at(pos, refm));
                *t += 0.001;
            }
        }
        let mut r = Recoveries::new(0.3e-3, vec![1.0, 3.0, 5.0]);
        let mut t = 0.0;
        // Settled before the first kill, then it falls; back at 1.4 s,
        // 0.5 mm off from 1.5 s to 1.6 s, back for good at 1.6 s.
        step(&mut r, &mut t, 1.1, 0.006, 0.006);
        step(&mut r, &mut t, 1.4, 0.012, 0.006);
        step(&mut r, &mut t, 1.5, 0.0061, 0.006);
        step(&mut r, &mut t, 1.6, 0.0065, 0.006);
        step(&mut r, &mut t, 1.7, 0.0059, 0.006);
        // A late answer (no command in its row) breaks no hold.
        step(&mut r, &mut t, 1.701, 0.0059, f64::NAN);
        step(&mut r, &mut t, 3.0, 0.0059, 0.006);
        // Second kill: no rows for 0.2 s (the plant was down), then within
        // the band but without a command for 0.3 s, then within for 0.1 s,
        // a break of 0.2 s in the rows, and within from 3.8 s on.
        t = 3.2;
        step(&mut r, &mut t, 3.5, 0.006, f64::NAN);
        step(&mut r, &mut t, 3.6, 0.006, 0.006);
        t = 3.8;
        step(&mut r, &mut t, 5.0, 0.006, 0.006);
        // Third: never back, and once on the face.
        step(&mut r, &mut t, 6.0, 0.012, 0.006);
        r.row(
            6.0,
            &Tracking {
                face: true,
                ..at(0.0, 0.006)
            },
        );
        step(&mut r, &mut t, 7.0, 0.012, 0.006);
        let got: Vec<Option<f64>> = r.recovery_s.clone();
        assert!((got[0].unwrap() - 0.6).abs() < 2e-3, "{got:?}");
        assert!((got[1].unwrap() - 0.8).abs() < 2e-3, "{got:?}");
        assert_eq!(got[2], None);
        assert_eq!(r.face_hits, 1);
    }

    #[test]
    fn a_rig_with_an_offset_is_back_when_it_holds_that_offset_again() {
        // A law without integral action holds 27 µm off its reference.
        let mut r = Recoveries::new(12e-6, vec![1.0]);
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let x = match t {
                t if t < 1.0 => -27e-6,
                t if t < 1.3 => -120e-6,
                _ => -30e-6,
            };
            r.row(t, &at(x, 0.0));
        }
        assert!(
            (r.recovery_s[0].unwrap() - 0.3).abs() < 2e-3,
            "{:?}",
            r.recovery_s
        );
    }

    #[test]
    fn the_report_counts_unrecovered_kills_as_infinitely_long() {
        let kill = |recovery_s| Kill {
            at_s: 0.0,
            child: "plant-proc",
            recovery_s,
        };
        let mut rep = SoakReport {
            rig: "x".into(),
            seed: 1,
            duration_s: 1.0,
            band_m: 0.3e-3,
            kills: (1..=99).map(|i| kill(Some(i as f64 * 0.01))).collect(),
            supervisor_kills: vec![],
            face_hits: 0,
            files_left: vec![],
            restarts: vec![],
        };
        rep.kills.push(kill(None));
        assert_eq!(rep.recovered(), 99);
        assert!((rep.recovery_quantile(0.5) - 0.5).abs() < 1e-12);
        assert!((rep.recovery_quantile(0.99) - 0.99).abs() < 1e-12);
        assert_eq!(rep.recovery_quantile(1.0), f64::INFINITY);
        assert!(!rep.passed());
        rep.kills.pop();
        assert!(rep.passed());
        rep.face_hits = 1;
        assert!(!rep.passed());
        let text = rep.text();
        assert!(
            text.contains("recovered                99 of 99 (100.0 %)"),
            "{text}"
        );
        assert!(text.contains("face hits                1"), "{text}");
    }
}

//! What `supervisor run` tells the person at its terminal while it runs,
//! off its loop: the faults and recoveries of the children as log lines,
//! and one status line (time, the rig's position and currents, misses,
//! restarts) rewritten at most once a second.
//!
//! The loop only hands things over, never waits: events and telemetry go
//! to a thread of this module's through bounded crossbeam channels with
//! `try_send` (a full channel drops the newest telemetry, which the next
//! one replaces; a dropped event is counted and said at the end). The
//! thread logs (`tracing`) and draws the line ([`crate::progress`]); the
//! line is drawn only when stderr is a terminal and `-q` is not given.

use crate::clock::RunClock;
use crate::watch::{Event, EventKind};
use crossbeam::channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};
use maglev::rigs::{Chart, Rig};
use maglev_bus::samples::Telemetry;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// At most one status line a second.
const LINE_EVERY: Duration = Duration::from_secs(1);
/// The loop offers telemetry at most this often (it publishes at 100 Hz).
const OFFER_EVERY: Duration = Duration::from_millis(250);
/// Events that may wait for the thread: far more than a run makes in the
/// thread's 100 ms between looks.
const EVENTS_BOUND: usize = 256;

/// The status line of telemetry sample `t` of a rig drawn by `charts`
/// over `columns`: the run time, every trace of the first two charts (the
/// position, the currents) in the chart's unit, and in real time the
/// children's missed deadlines, the late commands and the restarts.
pub fn status_line(columns: &[&str], charts: &[Chart], t: &Telemetry, realtime: bool) -> String {
    let len = (t.len as usize).min(t.values.len()).min(columns.len());
    let value = |name: &str| {
        columns[..len]
            .iter()
            .position(|c| *c == name)
            .map_or(f64::NAN, |i| t.values[i])
    };
    let mut parts = vec![format!("t {:.1} s", value("t_s"))];
    for chart in charts.iter().take(2) {
        let traces: Vec<String> = chart
            .traces
            .iter()
            .map(|(col, label)| {
                format!(
                    "{label} {:.*} {}",
                    chart.decimals,
                    value(col) * chart.scale,
                    chart.unit
                )
            })
            .collect();
        parts.push(traces.join(", "));
    }
    if realtime {
        let misses: u64 = t.latency[..3].iter().map(|l| l.misses).sum();
        let restarts: u32 = t.procs.iter().map(|p| p.restarts).sum();
        parts.push(format!(
            "misses {misses}, late {}, restarts {restarts}",
            t.latency[4].misses
        ));
    }
    parts.join(" | ")
}

/// What `run` says once, on a terminal, of how to steer it: the `ctl`
/// words this rig and clock take (its first line has already said how
/// to watch it, with the monitor).
pub fn hint<R: Rig>(name: &maglev_bus::StackName, rig: &R, clock: RunClock) -> String {
    let mut words = vec!["status".to_string()];
    if rig.reference_range().is_some() {
        words.push(format!(
            "setpoint {}mm",
            rig.initial_drive().reference_m * 1e3
        ));
    }
    if rig.force_limit().is_some() {
        words.push("force 1N".into());
    }
    words.push("stop".into());
    if clock == RunClock::Realtime {
        words.push("restart control-proc".into());
    }
    format!(
        "steer it with `supervisor ctl --name {name} {}`",
        words.join("|")
    )
}

/// The loop's side: hands events and telemetry to the thread.
pub struct Reporter {
    events: Option<Sender<Event>>,
    telemetry: Option<Sender<Telemetry>>,
    thread: Option<JoinHandle<()>>,
    /// Whether a status line is drawn (else telemetry is not offered).
    line: bool,
    last_offer: Option<Instant>,
    dropped: u64,
}

impl Reporter {
    /// Starts the thread for a run of rig `R` in `clock`.
    pub fn start<R: Rig>(clock: RunClock) -> Reporter {
        let (ev_tx, ev_rx) = bounded(EVENTS_BOUND);
        let (t_tx, t_rx) = bounded(1);
        let realtime = clock == RunClock::Realtime;
        let thread = std::thread::Builder::new()
            .name("supervisor-status".into())
            .spawn(move || report(ev_rx, t_rx, R::COLUMNS, R::CHARTS, realtime))
            .ok();
        // Without its thread (none could be made) it logs nothing: the
        // events are still in the summary and the events file.
        Reporter {
            events: thread.as_ref().map(|_| ev_tx),
            telemetry: thread.as_ref().map(|_| t_tx),
            line: thread.is_some() && crate::progress::visible(),
            thread,
            last_offer: None,
            dropped: 0,
        }
    }

    /// Hands over `events[*handed..]`, the ones not handed over yet.
    pub fn events(&mut self, events: &[Event], handed: &mut usize) {
        for e in &events[(*handed).min(events.len())..] {
            if let Some(tx) = &self.events {
                if tx.try_send(e.clone()).is_err() {
                    self.dropped += 1;
                }
            }
        }
        *handed = events.len();
    }

    /// Offers the newest telemetry for the status line; most offers are
    /// passed over (see [`OFFER_EVERY`]).
    pub fn offer(&mut self, t: &Telemetry) {
        if !self.line || self.last_offer.is_some_and(|l| l.elapsed() < OFFER_EVERY) {
            return;
        }
        self.last_offer = Some(Instant::now());
        if let Some(tx) = &self.telemetry {
            // Full: the thread has not taken the last one yet; this one is
            // dropped, the next replaces it.
            if let Err(TrySendError::Disconnected(_)) = tx.try_send(*t) {
                self.line = false;
            }
        }
    }
}

impl Reporter {
    /// Ends the thread once it has logged every event handed over, and
    /// clears the status line: before the children stop, whose last
    /// words go to the same terminal. Nothing is handed over after.
    pub fn finish(&mut self) {
        self.line = false;
        self.events = None;
        self.telemetry = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if self.dropped > 0 {
            tracing::warn!(
                "{} events were not logged (the log thread fell behind); the events file and the summary have them all",
                self.dropped
            );
            self.dropped = 0;
        }
    }
}

impl Drop for Reporter {
    fn drop(&mut self) {
        self.finish();
    }
}

fn log_event(e: &Event) {
    match e.kind {
        EventKind::Exited | EventKind::Stalled | EventKind::Refused | EventKind::Contact => {
            tracing::warn!("{:8.3} s  {}: {}", e.t_s, e.process, e.what)
        }
        EventKind::Restarting
        | EventKind::Recovered
        | EventKind::Outside
        | EventKind::Controller => {
            tracing::info!("{:8.3} s  {}: {}", e.t_s, e.process, e.what)
        }
    }
}

/// The thread: logs every event as it comes, draws the newest telemetry
/// at most once a second, ends when the loop's side is dropped.
fn report(
    events: Receiver<Event>,
    telemetry: Receiver<Telemetry>,
    columns: &'static [&'static str],
    charts: &'static [Chart],
    realtime: bool,
) {
    let line = crate::progress::Progress::line();
    let mut drawn: Option<Instant> = None;
    let mut newest: Option<Telemetry> = None;
    loop {
        match events.recv_timeout(Duration::from_millis(100)) {
            Ok(e) => log_event(&e),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        while let Ok(t) = telemetry.try_recv() {
            newest = Some(t);
        }
        // Before the first joined row there is nothing to show.
        newest = newest.filter(|t| t.values[0].is_finite());
        if drawn.is_none_or(|d| d.elapsed() >= LINE_EVERY) {
            if let Some(t) = newest.take() {
                line.message(&status_line(columns, charts, &t, realtime));
                drawn = Some(Instant::now());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maglev::rigs::suspension::SuspensionRig;
    use maglev::rigs::RigRecording;
    use maglev_bus::samples::{LatencyBrief, ProcInfo};

    fn sample(values: &[f64]) -> Telemetry {
        let mut t = Telemetry {
            len: values.len() as u32,
            ..Telemetry::default()
        };
        t.values[..values.len()].copy_from_slice(values);
        t
    }

    #[test]
    fn the_status_line_shows_time_position_current_and_counts() {
        let cols = SuspensionRig::COLUMNS;
        let mut v = vec![0.0; cols.len()];
        let at = |n: &str| cols.iter().position(|c| *c == n).unwrap();
        v[at("t_s")] = 12.345;
        v[at("gap_m")] = 0.0060012;
        v[at("reference_m")] = 0.006;
        v[at("current_a")] = 0.7123;
        let mut t = sample(&v);
        t.latency[0] = LatencyBrief {
            misses: 2,
            ..LatencyBrief::default()
        };
        t.latency[2].misses = 1;
        t.latency[4].misses = 5;
        t.procs[1] = ProcInfo {
            restarts: 1,
            ..ProcInfo::default()
        };
        assert_eq!(
            status_line(cols, SuspensionRig::CHARTS, &t, true),
            "t 12.3 s | gap 6.001 mm, reference 6.000 mm | current 0.712 A | misses 3, late 5, restarts 1"
        );
        assert_eq!(
            status_line(cols, SuspensionRig::CHARTS, &t, false),
            "t 12.3 s | gap 6.001 mm, reference 6.000 mm | current 0.712 A"
        );
    }

    #[test]
    fn the_hint_names_the_stack_and_the_words_its_rig_takes() {
        let name: maglev_bus::StackName = "h1".parse().unwrap();
        let rig = SuspensionRig::load("suspension").unwrap();
        assert_eq!(
            hint(&name, &rig, RunClock::Realtime),
            "steer it with `supervisor ctl --name h1 status|setpoint 6mm|force 1N|stop|restart control-proc`"
        );
        let rig = maglev::rigs::bearing::BearingRig::built_in().unwrap();
        let bearing = hint(&name, &rig, RunClock::Lockstep);
        assert!(
            bearing.ends_with("`supervisor ctl --name h1 status|stop`"),
            "{bearing}"
        );
    }

    #[test]
    fn a_short_sample_shows_nan_not_a_panic() {
        let t = sample(&[1.0]);
        let line = status_line(SuspensionRig::COLUMNS, SuspensionRig::CHARTS, &t, false);
        assert!(line.starts_with("t 1.0 s | gap NaN mm"), "{line}");
    }
}

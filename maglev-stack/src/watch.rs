//! Watching the children of a real-time run. A child that exits is a
//! fault; so is one whose samples stop advancing for `stall_ms` while its
//! input arrives (the plant's is the supervisor's drive, the sensor's the
//! plant's states, the controller's the measurements), so that only the
//! child whose own output stopped is blamed. The restart policy decides
//! whether and when a child starts again. Pure logic on a nanosecond clock
//! the caller passes, called every tick of the supervisor's loop, so that
//! watching never pauses and is testable without processes.

use crate::launch::CHILDREN;
use maglev::rig::SupervisionSection;
use std::collections::VecDeque;

/// An input whose newest sample is older than this (or than a quarter of
/// `stall_ms`, if less) has stopped: the child it feeds is not blamed for
/// its own silence meanwhile. Every input arrives at 500 Hz or faster.
const INPUT_GAP_NS: u64 = 50_000_000;

/// A restarted child has this long (at least; `stall_ms` if longer) from
/// its spawn to its first sample: a new process maps the stack's memory,
/// locks its own and, on the bearing, designs its controller. It takes
/// about 50 ms here.
const START_ALLOWANCE_NS: u64 = 2_000_000_000;

/// Backoff doubles at most this many times.
const MAX_DOUBLINGS: u32 = 8;

/// Something that happened to a child, for the log and the recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Run time, s (wall clock since the run's epoch).
    pub t_s: f64,
    pub process: &'static str,
    pub kind: EventKind,
    pub what: String,
}

/// What kind of thing an [`Event`] is, for whoever counts them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    Exited,
    /// Restarted by the policy, after a fault.
    Restarting,
    Recovered,
    /// Killed by the watch: no new sample while its input arrived.
    Stalled,
    /// Done from outside the watch (a restart on request, an injected
    /// fault).
    Outside,
    /// A command the plant took as a request for its safe state (an
    /// output NaN or infinite), or the end of a run of them.
    Refused,
    /// The controller switched (`ctl controller load`, `ctl set`).
    Controller,
    /// The rig touched down on a stop, or lifted off it
    /// ([`crate::contacts`]).
    Contact,
}

impl EventKind {
    /// Its name in a recording's `/events` channel.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Exited => "exited",
            EventKind::Restarting => "restarting",
            EventKind::Recovered => "recovered",
            EventKind::Stalled => "stalled",
            EventKind::Outside => "outside",
            EventKind::Refused => "refused",
            EventKind::Controller => "controller",
            EventKind::Contact => "contact",
        }
    }
}

/// What the caller must do now.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Kill the stalled child (its exit then comes to [`Watch::exited`]).
    Kill(usize),
    /// Start the child again; tell [`Watch::started`] once it is ready and
    /// has been sent its start.
    Restart(usize),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    /// Its samples advance; healthy since `since_ns` (its recovery).
    Running { since_ns: u64 },
    /// Dead, waiting for its restart at this time.
    Waiting(u64),
    /// Spawned, not started yet (no `READY`, or no start sent).
    Spawned,
    /// Started, its first sample not seen yet.
    Started,
}

pub struct Watch {
    policy: SupervisionSection,
    epoch_ns: u64,
    last_seq: [Option<u64>; 3],
    /// When its newest sample came.
    last_sample_ns: [Option<u64>; 3],
    /// Since when its silence counts: its newest sample, or the last time
    /// its input stopped (or the supervisor was stalled).
    last_advance_ns: [u64; 3],
    state: [State; 3],
    /// Consecutive failures without a healthy run between: the backoff's
    /// doublings.
    failures: [u32; 3],
    /// Restarts of each child, and the times of those within the window.
    restarts: [u32; 3],
    recent: [VecDeque<u64>; 3],
    pub events: Vec<Event>,
}

impl Watch {
    pub fn new(policy: SupervisionSection, epoch_ns: u64, now_ns: u64) -> Watch {
        let window = policy.max_restarts as usize + 1;
        Watch {
            policy,
            epoch_ns,
            last_seq: [None; 3],
            last_sample_ns: [None; 3],
            last_advance_ns: [now_ns.max(epoch_ns); 3],
            state: [State::Running { since_ns: now_ns }; 3],
            failures: [0; 3],
            restarts: [0; 3],
            recent: std::array::from_fn(|_| VecDeque::with_capacity(window)),
            events: Vec::new(),
        }
    }

    /// Records something done to child `idx` from outside the watch (a
    /// restart on request, an injected fault).
    pub fn note(&mut self, now_ns: u64, idx: usize, what: String) {
        self.event(now_ns, idx, EventKind::Outside, what);
    }

    fn event(&mut self, now_ns: u64, idx: usize, kind: EventKind, what: String) {
        let t_s = now_ns.saturating_sub(self.epoch_ns) as f64 * 1e-9;
        self.events.push(Event {
            t_s,
            process: CHILDREN[idx],
            kind,
            what,
        });
    }

    /// Child `idx` published sample `seq` (plant state, measurement,
    /// command). A child not started yet publishes nothing: whatever
    /// comes then is its predecessor's, still queued.
    pub fn saw(&mut self, idx: usize, seq: u64, now_ns: u64) {
        if self.state[idx] == State::Spawned || self.last_seq[idx].is_some_and(|s| seq <= s) {
            return;
        }
        self.last_seq[idx] = Some(seq);
        self.last_sample_ns[idx] = Some(now_ns);
        self.last_advance_ns[idx] = now_ns;
        if self.state[idx] == State::Started {
            self.state[idx] = State::Running { since_ns: now_ns };
            self.event(
                now_ns,
                idx,
                EventKind::Recovered,
                format!("recovered: sample {seq}"),
            );
        }
    }

    /// The supervisor itself was stalled by the host: nobody advanced while
    /// it could not look, so nobody is blamed for it.
    pub fn host_stalled(&mut self, now_ns: u64) {
        self.last_advance_ns = [now_ns; 3];
    }

    /// Child `idx` exited with `status`: a fault, and a restart scheduled
    /// if the policy allows one; otherwise why the run must stop.
    pub fn exited(&mut self, idx: usize, status: &str, now_ns: u64) -> Result<(), String> {
        self.event(now_ns, idx, EventKind::Exited, format!("exited ({status})"));
        self.fault(idx, now_ns)
    }

    /// The restart of child `idx` failed (`why`: it could not be started,
    /// say its binary is being replaced): a fault like an exit, counted
    /// against the budget and retried after the backoff, not the run's end.
    pub fn restart_failed(&mut self, idx: usize, why: &str, now_ns: u64) -> Result<(), String> {
        self.event(
            now_ns,
            idx,
            EventKind::Exited,
            format!("could not be restarted ({why})"),
        );
        self.fault(idx, now_ns)
    }

    /// A fault of child `idx`: a restart scheduled after its backoff if the
    /// budget allows one, else why the run must stop.
    fn fault(&mut self, idx: usize, now_ns: u64) -> Result<(), String> {
        let recent = self.restarts_within_window(idx, now_ns);
        if recent >= self.policy.max_restarts as usize {
            return Err(format!(
                "{} failed {} times within {} s; the restart policy allows {} restarts in that time \
                 (supervision.max_restarts, supervision.restart_window_s)",
                CHILDREN[idx],
                recent + 1,
                self.policy.restart_window_s,
                self.policy.max_restarts
            ));
        }
        // The first failure after a healthy run restarts at once (a killed
        // or crashed child, not a crash loop); each further one before the
        // child has run healthy again waits twice as long as the last.
        let backoff_ms = match self.failures[idx] {
            0 => 0.0,
            n => self.policy.backoff_ms * f64::from(1u32 << (n - 1).min(MAX_DOUBLINGS)),
        };
        self.failures[idx] += 1;
        self.state[idx] = State::Waiting(now_ns + (backoff_ms * 1e6) as u64);
        Ok(())
    }

    /// How many restarts of child `idx` fall within the window ending at
    /// `now_ns` (older ones are forgotten).
    fn restarts_within_window(&mut self, idx: usize, now_ns: u64) -> usize {
        let window_ns = (self.policy.restart_window_s * 1e9) as u64;
        let recent = &mut self.recent[idx];
        while recent
            .front()
            .is_some_and(|t| now_ns.saturating_sub(*t) > window_ns)
        {
            recent.pop_front();
        }
        recent.len()
    }

    /// A restart of child `idx` asked for through `ctl`: it counts against
    /// the restart budget as a fault's restart does (with no backoff), so
    /// that requests cannot restart a child more often than the policy
    /// lets its faults. With the budget spent it is refused (`Err`, the
    /// answer), and nothing is counted.
    pub fn request_restart(&mut self, idx: usize, now_ns: u64) -> Result<(), String> {
        let recent = self.restarts_within_window(idx, now_ns);
        if recent >= self.policy.max_restarts as usize {
            return Err(format!(
                "refused: {} was restarted {recent} times within the last {} s, as many as the restart policy allows \
                 (supervision.max_restarts, supervision.restart_window_s); nothing changed",
                CHILDREN[idx], self.policy.restart_window_s
            ));
        }
        self.restarts[idx] += 1;
        self.recent[idx].push_back(now_ns);
        Ok(())
    }

    /// Child `idx` was restarted on request ([`Watch::request_restart`]):
    /// it counts as spawned (no fault, no backoff).
    pub fn respawned(&mut self, idx: usize, now_ns: u64) {
        self.state[idx] = State::Spawned;
        self.last_advance_ns[idx] = now_ns;
    }

    /// Child `idx`, spawned after [`Action::Restart`] or
    /// [`Watch::respawned`], is ready and has been sent its start: its next
    /// new sample is its own. A new process numbers its samples on from
    /// the current tick, past its predecessor's last.
    pub fn started(&mut self, idx: usize) {
        if self.state[idx] == State::Spawned {
            self.state[idx] = State::Started;
        }
    }

    /// The child whose output child `idx` computes from, if any.
    fn input_of(idx: usize) -> Option<usize> {
        idx.checked_sub(1)
    }

    /// Whether child `idx`'s input arrives: its upstream runs and its
    /// newest sample is recent.
    fn fed(&self, idx: usize, now_ns: u64) -> bool {
        let gap_ns = INPUT_GAP_NS.min((self.policy.stall_ms * 1e6 / 4.0) as u64);
        Self::input_of(idx).is_none_or(|u| {
            matches!(self.state[u], State::Running { .. })
                && self.last_sample_ns[u].is_some_and(|t| now_ns.saturating_sub(t) <= gap_ns)
        })
    }

    /// The next thing to do at `now_ns`, if any: a due restart, or a kill
    /// of a child that stalled while its input arrived.
    pub fn next(&mut self, now_ns: u64) -> Option<Action> {
        for idx in 0..3 {
            if let State::Waiting(at) = self.state[idx] {
                if now_ns >= at {
                    self.restarts[idx] += 1;
                    self.recent[idx].push_back(now_ns);
                    self.state[idx] = State::Spawned;
                    self.last_advance_ns[idx] = now_ns;
                    let n = self.recent[idx].len();
                    self.event(
                        now_ns,
                        idx,
                        EventKind::Restarting,
                        format!(
                            "restarting (restart {n} of {} within {} s)",
                            self.policy.max_restarts, self.policy.restart_window_s
                        ),
                    );
                    return Some(Action::Restart(idx));
                }
            }
        }
        let healthy_ns = (self.policy.healthy_s * 1e9) as u64;
        let stall_ns = (self.policy.stall_ms * 1e6) as u64;
        for idx in 0..3 {
            if let State::Running { since_ns } = self.state[idx] {
                if now_ns.saturating_sub(since_ns) >= healthy_ns {
                    self.failures[idx] = 0;
                }
            }
            // Silence counts only while the input arrives.
            if !self.fed(idx, now_ns) {
                self.last_advance_ns[idx] = now_ns;
                continue;
            }
            let allowed = match self.state[idx] {
                State::Waiting(_) => continue,
                State::Running { .. } => stall_ns,
                State::Spawned | State::Started => stall_ns.max(START_ALLOWANCE_NS),
            };
            let silent = now_ns.saturating_sub(self.last_advance_ns[idx]);
            if silent > allowed {
                let what = match self.state[idx] {
                    State::Running { .. } => "stalled: no new sample",
                    _ => "stalled while starting: no first sample",
                };
                self.event(
                    now_ns,
                    idx,
                    EventKind::Stalled,
                    format!("{what} for {:.0} ms", silent as f64 * 1e-6),
                );
                self.last_advance_ns[idx] = now_ns;
                return Some(Action::Kill(idx));
            }
        }
        None
    }

    /// Which children are down: dead, or restarted and not back yet.
    pub fn restarting(&self) -> [bool; 3] {
        self.state.map(|s| !matches!(s, State::Running { .. }))
    }

    pub fn restarts(&self, idx: usize) -> u32 {
        self.restarts[idx]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn policy() -> SupervisionSection {
        SupervisionSection {
            stall_ms: 500.0,
            max_restarts: 2,
            restart_window_s: 60.0,
            backoff_ms: 100.0,
            healthy_s: 10.0,
        }
    }

    /// All three publish every 10 ms from `from` to `to` (ms), the watch
    /// looking every ms.
    fn flow(w: &mut Watch, which: &[usize], from: u64, to: u64) -> Vec<Action> {
        let mut actions = Vec::new();
        for t in from..to {
            if t % 10 == 0 {
                for &i in which {
                    w.saw(i, t, t * MS);
                }
            }
            while let Some(a) = w.next(t * MS) {
                actions.push(a);
            }
        }
        actions
    }

    #[test]
    fn an_exit_is_restarted_after_the_backoff_then_recovers() {
        let mut w = Watch::new(policy(), 0, 0);
        w.saw(2, 10, 10 * MS);
        assert_eq!(w.exited(2, "signal 9", 20 * MS), Ok(()));
        assert_eq!(
            w.next(20 * MS),
            Some(Action::Restart(2)),
            "the first at once"
        );
        assert_eq!(w.restarting(), [false, false, true]);
        // Queued before the new one started: its predecessor's; and once
        // started, the predecessor's newest again is nothing new.
        w.saw(2, 9, 25 * MS);
        w.started(2);
        w.saw(2, 10, 30 * MS);
        assert_eq!(w.restarting(), [false, false, true]);
        w.saw(2, 700, 200 * MS);
        let whats: Vec<&str> = w.events.iter().map(|e| e.what.as_str()).collect();
        assert_eq!(
            whats,
            [
                "exited (signal 9)",
                "restarting (restart 1 of 2 within 60 s)",
                "recovered: sample 700"
            ]
        );
        assert_eq!(w.events[0].process, "control-proc");
        assert!((w.events[2].t_s - 0.2).abs() < 1e-12);
        assert_eq!(w.restarting(), [false; 3]);
    }

    /// A restart that cannot start its child is one more fault: retried
    /// after the backoff, and the budget still ends a crash loop.
    #[test]
    fn restarts_asked_for_count_against_the_budget_and_are_refused_beyond_it() {
        let p = policy();
        let mut w = Watch::new(p.clone(), 0, 0);
        for k in 0..p.max_restarts as u64 {
            assert_eq!(w.request_restart(1, k * 1_000_000_000), Ok(()));
        }
        let t = p.max_restarts as u64 * 1_000_000_000;
        let refused = w.request_restart(1, t).unwrap_err();
        assert!(
            refused.contains("max_restarts") && refused.contains("nothing changed"),
            "{refused}"
        );
        // The budget spent on requests leaves none for a fault either.
        assert!(w.restart_failed(1, "test", t).is_err());
        // Other children have their own; the window forgets old restarts.
        assert_eq!(w.request_restart(0, t), Ok(()));
        let later = t + (p.restart_window_s * 1e9) as u64 + 1_000_000_000;
        assert_eq!(w.request_restart(1, later), Ok(()));
    }

    #[test]
    fn a_failed_restart_is_retried_after_the_backoff_within_the_budget() {
        let p = policy();
        let mut w = Watch::new(p.clone(), 0, 0);
        let ms = 1_000_000;
        assert_eq!(w.exited(2, "killed by SIGKILL", 10 * ms), Ok(()));
        assert_eq!(w.next(10 * ms), Some(Action::Restart(2)));
        assert_eq!(
            w.restart_failed(2, "cannot start control-proc", 11 * ms),
            Ok(())
        );
        assert!(w.restarting()[2]);
        let retry = 11 * ms + (p.backoff_ms * 1e6) as u64;
        assert_eq!(w.next(retry - 1), None, "retried before its backoff");
        assert_eq!(w.next(retry), Some(Action::Restart(2)));
        let said = w.events.iter().any(|e| {
            e.process == "control-proc" && e.what.contains("could not be restarted (cannot start")
        });
        assert!(said, "{:?}", w.events);
        let mut now = retry;
        let mut last = Ok(());
        for _ in 0..p.max_restarts {
            now += 10_000 * ms;
            last = w.restart_failed(2, "cannot start control-proc", now);
            if last.is_err() {
                break;
            }
            while w.next(now).is_none() {
                now += ms;
            }
        }
        assert!(last.is_err_and(|why| why.contains("max_restarts")));
    }

    #[test]
    fn backoff_doubles_resets_after_a_healthy_run_and_the_budget_is_per_window() {
        // At once, then 100, 200, 400 ms while it never runs healthy.
        let mut w = Watch::new(
            SupervisionSection {
                max_restarts: 5,
                ..policy()
            },
            0,
            0,
        );
        let mut t = 0;
        for wait in [0, 100, 200, 400] {
            w.exited(0, "x", t * MS).unwrap();
            if wait > 0 {
                assert_eq!(w.next((t + wait - 1) * MS), None, "{wait} ms");
            }
            assert_eq!(w.next((t + wait) * MS), Some(Action::Restart(0)));
            w.started(0);
            t += wait + 10;
        }

        // A third failure within the window is one too many.
        let mut w = Watch::new(policy(), 0, 0);
        w.exited(0, "x", 0).unwrap();
        assert_eq!(w.next(0), Some(Action::Restart(0)));
        w.started(0);
        w.exited(0, "x", 200 * MS).unwrap();
        assert_eq!(w.next(300 * MS), Some(Action::Restart(0)));
        w.started(0);
        let why = w.exited(0, "x", 500 * MS).unwrap_err();
        assert!(
            why.contains("plant-proc failed 3 times within 60 s"),
            "{why}"
        );

        // Two failures, then 10 s healthy: the next restart is at once
        // again, and a minute later the window holds none of them: a
        // fourth failure in the run is no fourth within the window.
        let three = SupervisionSection {
            max_restarts: 3,
            ..policy()
        };
        let mut w = Watch::new(three, 0, 0);
        for t in [0, 300] {
            w.exited(1, "x", t * MS).unwrap();
            assert_eq!(w.next((t + 250) * MS), Some(Action::Restart(1)));
            w.started(1);
        }
        assert!(flow(&mut w, &[0, 1, 2], 600, 11_000).is_empty());
        w.exited(1, "x", 11_000 * MS).unwrap();
        assert_eq!(w.next(11_000 * MS), Some(Action::Restart(1)));
        w.started(1);
        assert!(flow(&mut w, &[0, 1, 2], 11_001, 61_000).is_empty());
        w.exited(1, "x", 61_000 * MS).unwrap();
        assert_eq!(w.restarts(1), 3);
    }

    #[test]
    fn only_the_child_whose_output_stopped_while_its_input_arrived_is_blamed() {
        let mut w = Watch::new(policy(), 0, 0);
        assert!(flow(&mut w, &[0, 1, 2], 0, 400).is_empty());
        // The sensor stops at 400 ms; the controller, fed by it, stops too.
        let actions = flow(&mut w, &[0], 400, 1000);
        assert_eq!(actions, [Action::Kill(1)]);
        assert!(w.events[0].what.starts_with("stalled: no new sample for 5"));
        w.exited(1, "killed", 1000 * MS).unwrap();
        // While the sensor is down and restarting, the controller is not
        // blamed, however long the sensor takes to start.
        let actions = flow(&mut w, &[0], 1000, 1900);
        assert_eq!(actions, [Action::Restart(1)]);
        w.started(1);
        assert!(flow(&mut w, &[0, 1, 2], 1900, 5000).is_empty());
        // A host stall of the supervisor resets everyone's silence.
        w.host_stalled(6000 * MS);
        assert!(flow(&mut w, &[0, 1, 2], 6001, 6100).is_empty());
    }

    #[test]
    fn a_slow_restart_is_watched_through_and_blames_only_the_slow_child() {
        let mut w = Watch::new(policy(), 0, 0);
        assert!(flow(&mut w, &[0, 1, 2], 0, 1000).is_empty());
        w.exited(2, "signal 9", 1000 * MS).unwrap();
        // The new controller takes 0.8 s to get ready; the others go on
        // and nobody is killed.
        let actions = flow(&mut w, &[0, 1], 1000, 2000);
        assert_eq!(actions, [Action::Restart(2)]);
        w.started(2);
        assert!(flow(&mut w, &[0, 1, 2], 2000, 3000).is_empty());
        assert_eq!(w.events.last().unwrap().what, "recovered: sample 2000");
        // One that never delivers its first sample is killed, alone.
        w.exited(2, "signal 9", 3000 * MS).unwrap();
        let actions = flow(&mut w, &[0, 1], 3000, 6000);
        assert_eq!(actions, [Action::Restart(2), Action::Kill(2)]);
        let last = &w.events.last().unwrap().what;
        assert!(last.starts_with("stalled while starting"), "{last}");
    }
}

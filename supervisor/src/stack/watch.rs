//! Watching the children of a real-time run: a child that exits, or whose
//! samples stop advancing for `stall_ms`, is a fault; the restart policy
//! decides whether and when it starts again. Pure logic on a nanosecond
//! clock the caller passes, so it is testable without processes.

use crate::launch::CHILDREN;
use maglev::rig::SupervisionSection;

/// Something that happened to a child, for the log and the recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Run time, s (wall clock since the run's epoch).
    pub t_s: f64,
    pub process: &'static str,
    pub what: String,
}

/// What the caller must do now.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Kill the stalled child (it is then handled as exited).
    Kill(usize),
    /// Start the child again.
    Restart(usize),
    /// The child failed more often than the policy allows: stop the run.
    GiveUp(usize, String),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Running,
    /// Dead, waiting for its restart at this time.
    Waiting(u64),
    /// Restarted, its first sample not seen yet.
    Recovering,
}

pub struct Watch {
    policy: SupervisionSection,
    epoch_ns: u64,
    last_seq: [Option<u64>; 3],
    last_advance_ns: [u64; 3],
    state: [State; 3],
    restarts: [u32; 3],
    pub events: Vec<Event>,
}

impl Watch {
    pub fn new(policy: SupervisionSection, epoch_ns: u64, now_ns: u64) -> Watch {
        Watch {
            policy,
            epoch_ns,
            last_seq: [None; 3],
            last_advance_ns: [now_ns.max(epoch_ns); 3],
            state: [State::Running; 3],
            restarts: [0; 3],
            events: Vec::new(),
        }
    }

    /// Records something that happened to child `idx` (also from outside,
    /// e.g. a restart on request).
    pub fn note(&mut self, now_ns: u64, idx: usize, what: String) {
        self.event(now_ns, idx, what);
    }

    fn event(&mut self, now_ns: u64, idx: usize, what: String) {
        let t_s = now_ns.saturating_sub(self.epoch_ns) as f64 * 1e-9;
        self.events.push(Event {
            t_s,
            process: CHILDREN[idx],
            what,
        });
    }

    /// Child `idx` published sample `seq` (plant state, measurement, command).
    pub fn saw(&mut self, idx: usize, seq: u64, now_ns: u64) {
        if self.last_seq[idx].is_some_and(|s| seq <= s) {
            return;
        }
        self.last_seq[idx] = Some(seq);
        self.last_advance_ns[idx] = now_ns;
        if self.state[idx] == State::Recovering {
            self.state[idx] = State::Running;
            self.event(now_ns, idx, format!("recovered: sample {seq}"));
        }
    }

    /// The supervisor itself was stalled by the host: nobody advanced while
    /// it could not look, so nobody is blamed for it.
    pub fn host_stalled(&mut self, now_ns: u64) {
        self.last_advance_ns = [now_ns; 3];
    }

    /// Child `idx` exited with `status`: a fault, and a restart scheduled
    /// if the policy allows one.
    pub fn exited(&mut self, idx: usize, status: &str, now_ns: u64) -> Option<Action> {
        self.event(now_ns, idx, format!("exited ({status})"));
        if self.restarts[idx] >= self.policy.max_restarts {
            let why = format!(
                "{} failed {} times; the restart policy allows {}",
                CHILDREN[idx],
                self.restarts[idx] + 1,
                self.policy.max_restarts
            );
            return Some(Action::GiveUp(idx, why));
        }
        let backoff_ms = self.policy.backoff_ms * f64::from(1u32 << self.restarts[idx].min(16));
        self.state[idx] = State::Waiting(now_ns + (backoff_ms * 1e6) as u64);
        None
    }

    /// The next thing to do at `now_ns`, if any: a due restart, or a kill
    /// of a running child that stalled. Downstream children of one that is
    /// down are not blamed for their silence.
    pub fn next(&mut self, now_ns: u64) -> Option<Action> {
        for idx in 0..3 {
            if let State::Waiting(at) = self.state[idx] {
                if now_ns >= at {
                    self.restarts[idx] += 1;
                    self.state[idx] = State::Recovering;
                    self.last_advance_ns[idx] = now_ns;
                    let n = self.restarts[idx];
                    self.event(
                        now_ns,
                        idx,
                        format!("restarting (restart {n} of {})", self.policy.max_restarts),
                    );
                    return Some(Action::Restart(idx));
                }
            }
        }
        let stall_ns = (self.policy.stall_ms * 1e6) as u64;
        for idx in 0..3 {
            let upstream_ok = (0..idx).all(|u| self.state[u] == State::Running);
            if !upstream_ok {
                self.last_advance_ns[idx] = now_ns;
                continue;
            }
            let silent = now_ns.saturating_sub(self.last_advance_ns[idx]);
            if !matches!(self.state[idx], State::Waiting(_)) && silent > stall_ns {
                self.event(
                    now_ns,
                    idx,
                    format!("stalled: no new sample for {:.0} ms", silent as f64 * 1e-6),
                );
                self.last_advance_ns[idx] = now_ns;
                return Some(Action::Kill(idx));
            }
        }
        None
    }

    /// Which children are down, waiting for their restart.
    pub fn restarting(&self) -> [bool; 3] {
        self.state.map(|s| matches!(s, State::Waiting(_)))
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
            backoff_ms: 100.0,
        }
    }

    #[test]
    fn an_exit_is_restarted_after_the_backoff_then_recovers() {
        let mut w = Watch::new(policy(), 0, 0);
        w.saw(2, 10, 10 * MS);
        assert_eq!(w.exited(2, "signal 9", 20 * MS), None);
        assert_eq!(w.next(100 * MS), None, "still in its back-off");
        assert_eq!(w.next(121 * MS), Some(Action::Restart(2)));
        w.saw(2, 10, 130 * MS); // an old sample is not a recovery
        assert!(!w.events.iter().any(|e| e.what.starts_with("recovered")));
        w.saw(2, 700, 200 * MS);
        let whats: Vec<&str> = w.events.iter().map(|e| e.what.as_str()).collect();
        assert_eq!(
            whats,
            [
                "exited (signal 9)",
                "restarting (restart 1 of 2)",
                "recovered: sample 700"
            ]
        );
        assert_eq!(w.events[0].process, "control-proc");
        assert!((w.events[2].t_s - 0.2).abs() < 1e-12);
    }

    #[test]
    fn backoff_doubles_and_the_policy_gives_up() {
        let mut w = Watch::new(policy(), 0, 0);
        w.exited(0, "x", 0);
        assert_eq!(w.next(100 * MS), Some(Action::Restart(0)));
        w.exited(0, "x", 200 * MS);
        assert_eq!(w.next(350 * MS), None, "second back-off is 200 ms");
        assert_eq!(w.next(400 * MS), Some(Action::Restart(0)));
        match w.exited(0, "x", 500 * MS) {
            Some(Action::GiveUp(0, why)) => {
                assert!(why.contains("plant-proc failed 3 times"), "{why}")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_silent_child_is_stalled_but_not_its_downstream() {
        let mut w = Watch::new(policy(), 0, 0);
        for t in 0..5 {
            w.saw(0, t, t * 100 * MS);
            w.saw(1, t, t * 100 * MS);
            w.saw(2, t, t * 100 * MS);
        }
        // The sensor stops at 400 ms; the controller, downstream, stops too.
        w.saw(0, 10, 1000 * MS);
        assert_eq!(w.next(950 * MS), Some(Action::Kill(1)));
        w.exited(1, "killed", 950 * MS);
        // While the sensor is down the controller is not blamed.
        assert_eq!(w.next(1000 * MS), None);
        assert_eq!(w.next(1051 * MS), Some(Action::Restart(1)));
        // A host stall of the supervisor resets everyone's silence.
        w.host_stalled(3000 * MS);
        assert_eq!(w.next(3100 * MS), None);
    }
}

//! Touch-downs and lifts, seen in a run's joined rows: an event when the
//! rig comes onto one of its stops (the bearing's retainer bearings, the
//! push-pull axis's touch-down bearings, the suspension's support or
//! magnet face) and one when it has left them, with how long it rested.
//! The same for every rig and clock: each rig's own `row_tracking` says
//! what contact is.
//!
//! A rig that starts on its stops (the suspension on its support) makes no
//! event until it has first been off them: lifting off at the start is
//! the run, not a touch-down. A lift counts once the rig has been off the
//! stops for [`LIFTED_S`], so a rig chattering on a stop gives one pair of
//! events, and after [`LISTED`] touch-downs the rest are counted, not
//! listed.

use maglev::rigs::Rig;
use maglev_bus::join::Row;

use crate::watch::{Event, EventKind};

/// Off the stops this long (rig time) is a lift, s.
pub const LIFTED_S: f64 = 0.05;
/// Touch-downs listed as events in one run; the rest are counted.
pub const LISTED: u64 = 100;

/// The process a contact event names: the plant's, where the stops are.
const PROCESS: &str = crate::launch::CHILDREN[0];

#[derive(Debug, Clone, Default)]
pub struct Contacts {
    /// Off the stops at least once since the start.
    airborne: bool,
    /// On a stop since this rig time, s.
    landed_at: Option<f64>,
    /// Off the stops since this rig time, s, while landed.
    off_since: Option<f64>,
    touchdowns: u64,
}

impl Contacts {
    /// Touch-downs seen so far (listed or not).
    pub fn touchdowns(&self) -> u64 {
        self.touchdowns
    }

    /// On a stop since this rig time, s, if it is now.
    pub fn resting_since(&self) -> Option<f64> {
        self.landed_at.filter(|_| self.off_since.is_none())
    }

    /// Looks at one joined row of `rig`; an event goes to `events` where
    /// the rig lands or lifts.
    pub fn see<R: Rig>(&mut self, rig: &R, row: &Row, events: &mut Vec<Event>) {
        let values = row.values();
        let Some(&t_s) = values.first() else {
            return;
        };
        let tracking = rig.row_tracking(values);
        self.step(t_s, tracking.contact, tracking.face, events);
    }

    fn step(&mut self, t_s: f64, contact: bool, face: bool, events: &mut Vec<Event>) {
        if !self.airborne {
            self.airborne = !contact;
            return;
        }
        match (self.landed_at, contact) {
            (None, true) => {
                self.landed_at = Some(t_s);
                self.touchdowns += 1;
                if self.touchdowns <= LISTED {
                    let more = if self.touchdowns == LISTED {
                        "; further touch-downs are counted in the summary, not listed"
                    } else {
                        ""
                    };
                    let stop = if face { "its magnet face" } else { "a stop" };
                    events.push(event(
                        t_s,
                        format!(
                            "touched down on {stop} (touch-down {}){more}",
                            self.touchdowns
                        ),
                    ));
                }
            }
            (Some(_), true) => self.off_since = None,
            (Some(landed), false) => {
                let off = *self.off_since.get_or_insert(t_s);
                if t_s - off >= LIFTED_S {
                    if self.touchdowns <= LISTED {
                        events.push(event(
                            off,
                            format!("lifted off its stops after {:.3} s on them", off - landed),
                        ));
                    }
                    self.landed_at = None;
                    self.off_since = None;
                }
            }
            (None, false) => {}
        }
    }
}

fn event(t_s: f64, what: String) -> Event {
    Event {
        t_s,
        process: PROCESS,
        kind: EventKind::Contact,
        what,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Contact at each 1 ms tick of `pattern` ('#': on a stop).
    fn events_of(pattern: &str) -> (Vec<Event>, Contacts) {
        let mut c = Contacts::default();
        let mut events = Vec::new();
        for (k, ch) in pattern.chars().enumerate() {
            c.step(k as f64 * 1e-3, ch == '#', false, &mut events);
        }
        (events, c)
    }

    #[test]
    fn a_start_on_the_stops_is_no_touchdown_and_a_landing_is_one() {
        let off = ".".repeat(100);
        let (events, c) = events_of(&format!("###{off}####{off}"));
        assert_eq!(events.len(), 2, "{events:?}");
        assert_eq!(events[0].kind, EventKind::Contact);
        assert!((events[0].t_s - 0.103).abs() < 1e-12, "{events:?}");
        assert!(events[0].what.contains("touched down"), "{events:?}");
        assert!((events[1].t_s - 0.107).abs() < 1e-12, "{events:?}");
        assert!(events[1].what.contains("after 0.004 s"), "{events:?}");
        assert_eq!(c.touchdowns(), 1);
        assert_eq!(c.resting_since(), None);
    }

    #[test]
    fn chatter_on_a_stop_is_one_touchdown_and_a_rest_says_since_when() {
        let chatter = "#.".repeat(200);
        let (events, c) = events_of(&format!("..{chatter}"));
        assert_eq!(events.len(), 1, "{events:?}");
        assert_eq!(c.touchdowns(), 1);
        let (_, c) = events_of("....######");
        assert_eq!(c.resting_since(), Some(0.004));
    }

    #[test]
    fn touchdowns_beyond_the_listed_are_counted() {
        let cycle = format!("#{}", ".".repeat(60));
        let (events, c) = events_of(&format!(".{}", cycle.repeat(150)));
        assert_eq!(c.touchdowns(), 150);
        let downs = events.iter().filter(|e| e.what.contains("touched")).count();
        assert_eq!(downs as u64, LISTED, "{events:?}");
        assert!(events
            .iter()
            .any(|e| e.what.contains("counted in the summary")));
    }
}

//! How a sweep scores one run, tick by tick, from each tick's
//! [`Tracking`]: how far the position overshoots and how long it takes to
//! settle after the last move of the reference (or after the start), the
//! worst error once settled, the error at the end, the touch-downs, and
//! whether the run is stable.
//!
//! The last move decides overshoot and settling: a run whose reference
//! steps several times is judged by its last step, the one whose end the
//! run shows. Its size is the distance from the position to the new
//! reference at the moment it moves; at the start, the distance from the
//! starting position (on the suspension's support, the lift).

use super::Tracking;
use serde::Serialize;

/// Settled: within this fraction of the move's size of the reference.
pub const SETTLE_BAND: f64 = 0.02;
/// A band never narrower than this (m): a move smaller than the sensors'
/// resolution has no meaningful 2 %.
pub const SETTLE_FLOOR_M: f64 = 1e-6;
/// Stable: settled, and in contact with no stop, over this last fraction
/// of the run.
pub const FINAL_WINDOW: f64 = 0.1;

/// The figures of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Score {
    /// How far the position went past the reference, in % of the move
    /// (0: it never did; NaN: a move of 50 µm or less, whose 2 % band
    /// would be narrower than the floor).
    pub overshoot_pct: f64,
    /// From the move until the position stays within the band, s; NaN:
    /// it never did.
    pub settling_s: f64,
    /// The largest |position - reference| after the position first came
    /// within the band (m): what disturbances did to a settled run; NaN:
    /// it never came within.
    pub peak_error_m: f64,
    /// RMS of position - reference over the final window (m).
    pub final_error_m: f64,
    /// The largest |position| of the run (m).
    pub peak_position_m: f64,
    /// Landings on a stop after having left one (a start on a stop is
    /// none).
    pub touchdowns: u64,
    /// Every figure finite, settled, and off the stops through the final
    /// window.
    pub stable: bool,
}

/// Scores a run as its ticks come.
#[derive(Debug, Clone)]
pub struct Judge {
    period_s: f64,
    /// The first tick of the final window.
    final_from: u64,
    k: u64,
    finite: bool,
    peak_position: f64,
    last: Option<Tracking>,
    touchdowns: u64,
    /// The last move: tick, size, direction.
    move_k: u64,
    move_size: f64,
    move_sign: f64,
    overshoot: f64,
    /// The last tick outside the band since the move (None: none yet).
    last_outside: Option<u64>,
    /// Whether the position has been within the band since the move, and
    /// the largest error from then on.
    entered: bool,
    peak_error: f64,
    /// Final window: sum of squared errors, ticks, and whether a stop was
    /// touched in it.
    final_sq: f64,
    final_n: u64,
    final_contact: bool,
}

impl Judge {
    /// A judge for a run of `ticks` ticks of `period_s`.
    pub fn new(period_s: f64, ticks: u64) -> Self {
        Judge {
            period_s,
            final_from: (ticks as f64 * (1.0 - FINAL_WINDOW)).floor() as u64,
            k: 0,
            finite: true,
            peak_position: 0.0,
            last: None,
            touchdowns: 0,
            move_k: 0,
            move_size: 0.0,
            move_sign: 0.0,
            overshoot: 0.0,
            last_outside: None,
            entered: false,
            peak_error: 0.0,
            final_sq: 0.0,
            final_n: 0,
            final_contact: false,
        }
    }

    fn band(&self) -> f64 {
        (SETTLE_BAND * self.move_size).max(SETTLE_FLOOR_M)
    }

    /// The next tick.
    pub fn tick(&mut self, t: &Tracking) {
        let k = self.k;
        self.k += 1;
        if !(t.position_m.is_finite() && t.reference_m.is_finite()) {
            self.finite = false;
            return;
        }
        self.peak_position = self.peak_position.max(t.position_m.abs());
        let moved = self
            .last
            .is_none_or(|l| l.reference_m.to_bits() != t.reference_m.to_bits());
        if moved {
            let d = t.reference_m - t.position_m;
            self.move_k = k;
            self.move_size = d.abs();
            self.move_sign = d.signum();
            self.overshoot = 0.0;
            self.last_outside = None;
            self.entered = false;
            self.peak_error = 0.0;
        }
        if self.last.is_some_and(|l| !l.contact) && t.contact {
            self.touchdowns += 1;
        }
        let error = t.position_m - t.reference_m;
        // Past the reference in the direction of the move.
        self.overshoot = self.overshoot.max(self.move_sign * error);
        if error.abs() > self.band() {
            self.last_outside = Some(k);
        } else {
            self.entered = true;
        }
        if self.entered {
            self.peak_error = self.peak_error.max(error.abs());
        }
        if k >= self.final_from {
            self.final_sq += error * error;
            self.final_n += 1;
            self.final_contact |= t.contact;
        }
        self.last = Some(*t);
    }

    /// The figures, once every tick is in.
    pub fn score(&self) -> Score {
        let nan = f64::NAN;
        let settled_at = match self.last_outside {
            None => Some(self.move_k),
            Some(k) if k + 1 < self.k => Some(k + 1),
            Some(_) => None,
        };
        let final_error = if self.final_n == 0 {
            nan
        } else {
            (self.final_sq / self.final_n as f64).sqrt()
        };
        let settling_s = settled_at.map_or(nan, |k| (k - self.move_k) as f64 * self.period_s);
        let settled_in_window = settled_at.is_some_and(|k| k <= self.final_from);
        // A move within the floor's band has no overshoot to speak of.
        let moved_beyond_floor = self.move_size * SETTLE_BAND > SETTLE_FLOOR_M;
        Score {
            overshoot_pct: if moved_beyond_floor {
                100.0 * self.overshoot / self.move_size
            } else {
                nan
            },
            settling_s,
            peak_error_m: if self.entered { self.peak_error } else { nan },
            final_error_m: final_error,
            peak_position_m: self.peak_position,
            touchdowns: self.touchdowns,
            stable: self.finite
                && self.k > 0
                && settled_in_window
                && !self.final_contact
                && final_error.is_finite(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(position_m: f64, reference_m: f64, contact: bool) -> Tracking {
        Tracking {
            position_m,
            reference_m,
            contact,
            face: false,
        }
    }

    /// A lift from 12 mm to 6 mm that overshoots by 16.4 % of the move, rings
    /// down and holds: overshoot, settling and stability as computed by
    /// hand.
    #[test]
    fn a_second_order_lift_is_scored_by_hand() {
        let n = 1000;
        let mut j = Judge::new(1e-3, n);
        for k in 0..n {
            let t = k as f64 * 1e-3;
            // 12 mm for 10 ms on the support, then a decaying cosine.
            let x = if k < 10 {
                0.012
            } else {
                let tau = t - 0.01;
                0.006 + 0.006 * (-tau / 0.05).exp() * (2.0 * std::f64::consts::PI * 5.0 * tau).cos()
            };
            j.tick(&at(x, 0.006, k < 10));
        }
        let s = j.score();
        // The first trough, where tan(10 pi tau) = -20 / (10 pi): of e^-20tau
        // cos(10 pi tau), 16.4 % of the 6 mm move.
        let tau = (std::f64::consts::PI - (20.0 / (10.0 * std::f64::consts::PI)).atan())
            / (10.0 * std::f64::consts::PI);
        let expected = -100.0 * (-tau / 0.05).exp() * (10.0 * std::f64::consts::PI * tau).cos();
        assert!((s.overshoot_pct - expected).abs() < 0.05, "{s:?}");
        // Within 2 % of 6 mm = 0.12 mm: e^(-tau/0.05) < 0.02 from tau ≈ 0.196 s,
        // reached at the last crossing before; the move is at tick 0.
        assert!(s.settling_s > 0.15 && s.settling_s < 0.22, "{s:?}");
        // After it first came within 0.12 mm (the ringing's first
        // crossing), the trough is the largest error.
        assert!(
            (s.peak_error_m - 6e-3 * expected / 100.0).abs() < 0.05e-3,
            "{s:?}"
        );
        assert_eq!(s.touchdowns, 0);
        assert!(s.stable, "{s:?}");
        assert!((s.peak_position_m - 0.012).abs() < 1e-12);
    }

    /// A run that falls back onto the support: one touch-down, unstable.
    #[test]
    fn a_fall_onto_the_stop_is_unstable() {
        let n = 100;
        let mut j = Judge::new(1e-3, n);
        for k in 0..n {
            let (x, contact) = match k {
                0..10 => (0.012, true),
                10..50 => (0.006, false),
                _ => (0.012, true),
            };
            j.tick(&at(x, 0.006, contact));
        }
        let s = j.score();
        assert_eq!(s.touchdowns, 1);
        assert!(!s.stable);
        assert!(s.settling_s.is_nan());
        assert!((s.final_error_m - 0.006).abs() < 1e-12);
    }

    /// A growing oscillation never settles; a NaN makes a run unstable.
    #[test]
    fn divergence_and_nan_are_unstable() {
        let n = 500;
        let mut j = Judge::new(1e-3, n);
        for k in 0..n {
            let e = 1e-5 * (k as f64 / 50.0).exp() * (k as f64 * 0.3).sin();
            j.tick(&at(0.006 + e, 0.006, false));
        }
        assert!(!j.score().stable);
        let mut j = Judge::new(1e-3, 10);
        for k in 0..10 {
            let x = if k == 5 { f64::NAN } else { 0.006 };
            j.tick(&at(x, 0.006, false));
        }
        assert!(!j.score().stable);
    }

    /// The last reference step decides: a square wave is judged by its
    /// last edge.
    #[test]
    fn the_last_step_of_the_reference_is_judged() {
        let n = 300;
        let mut j = Judge::new(1e-3, n);
        for k in 0..n {
            let r = if k < 200 { 0.006 } else { 0.0055 };
            // The position follows one tick late, without overshoot.
            let x = if k <= 200 { 0.006 } else { 0.0055 };
            j.tick(&at(x, r, false));
        }
        let s = j.score();
        assert_eq!(s.overshoot_pct, 0.0);
        assert!((s.settling_s - 1e-3).abs() < 1e-12, "{s:?}");
        assert!(s.stable);
    }
}

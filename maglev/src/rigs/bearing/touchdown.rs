//! What the bearing's controller does when the rotor lands on a retainer
//! bearing: the touch-down guard between the gap sensors and any linear
//! controller (the built-in `K_LSDP` or a controller file).
//!
//! A linear controller has nothing for the moment the rotor meets a stop:
//! it goes on integrating an error the stop will not let it correct, and
//! under a load near the magnets' working range (70 N at the left end for
//! `K_LSDP`) it throws the rotor from one retainer bearing to the other for
//! as long as the load stays. The guard does what magnetic-bearing drives
//! do instead:
//!
//! 1. **Landing.** A gap at the clearance is contact. The controller's
//!    state is reset (state reset, not hold: the state it had wound up
//!    against the stop is what throws the rotor across) and every axis is
//!    pressed onto the stop it is nearest, [`PIN_V`] towards it, for
//!    [`SETTLE_S`]: the rotor rests still instead of bouncing.
//! 2. **Lifting.** The controller runs again, from a zero state, on the
//!    gaps measured against a reference that starts where the rotor rests
//!    and falls to the centre over [`LIFT_S`] (a half cosine): it lifts the
//!    rotor off the stops as after a restart, never stepping it.
//! 3. **Probing the load.** While an axis is still on its stop, its load is
//!    at least what its magnets pull against it now, which the guard
//!    estimates from the magnets' force law at the stop and its own
//!    commands (each coil's current follows its voltage with the time
//!    constant L/R). Once that passes the rig file's
//!    `touchdown.lift_limit_n`, the largest load the controller is known
//!    to lift and hold, the lift is given up before that axis has left its
//!    stop, and the rotor rests again.
//! 4. **Resting.** A lift given up, one during which an axis that had
//!    left its stop (by more than [`LEFT_FRACTION`] of the clearance: a
//!    graze while the reference is still beside the stop, as a host stall
//!    in real time can cause, is not a fall) lands again, or one that ends
//!    with an axis still on its stop, leaves the rotor resting on the
//!    stops. It
//!    is lifted again after [`RETRY_S`], then twice as long after each
//!    further failure, up to [`RETRY_MAX_S`]: a load that goes away is
//!    carried again, and one that stays costs a few soft touch-downs a
//!    minute at most (the axes that had lifted are set down again), not a
//!    cycle between the stops.
//!
//! The guard runs once per control period, allocates nothing and holds no
//! lock: it is part of the controller's real-time step.

use super::BearingRig;
use crate::rigs::controller_file::LinearLaw;

/// How long the rotor rests after a landing before it is lifted, s.
pub const SETTLE_S: f64 = 0.1;
/// How long the lift's reference takes from the stops to the centre, s.
pub const LIFT_S: f64 = 0.5;
/// The voltage deviation that presses a resting axis onto its stop, V.
pub const PIN_V: f64 = 3.0;
/// How long the rotor rests after the first failed lift, s.
pub const RETRY_S: f64 = 5.0;
/// The longest rest between two lifts, s.
pub const RETRY_MAX_S: f64 = 80.0;
/// How far from its stop, as a fraction of the clearance, an axis must
/// have come during a lift for a later contact to count as landing again.
pub const LEFT_FRACTION: f64 = 0.1;

/// What the guard is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GuardMode {
    /// The controller holds the rotor.
    Levitating,
    /// On the stops, pressed onto them, until control tick `until`.
    Resting { until: u64 },
    /// Lifting since control tick `since`, from the gaps `from`; `left`
    /// says which axes have left their stop since.
    Lifting {
        since: u64,
        from: [f64; 4],
        left: [bool; 4],
    },
}

/// The guard of one controller. See the module's documentation.
#[derive(Debug, Clone)]
pub struct TouchdownGuard {
    mode: GuardMode,
    tick: u64,
    clearance_m: f64,
    period_s: f64,
    lift_limit_n: f64,
    gap_m: f64,
    resistance_ohm: f64,
    time_constant_s: f64,
    /// `k` of each coil's magnet, `f = k (i/g)^2`.
    pull: [f64; 8],
    steady_current_a: [f64; 8],
    /// Net steady force of each axis towards its primary magnet, N.
    steady_n: [f64; 4],
    /// Each axis's current deviation as its commands drive it, A.
    current_a: [f64; 4],
    failures: u32,
    landings: u64,
    lifts: u64,
}

impl TouchdownGuard {
    pub fn new(rig: &BearingRig) -> TouchdownGuard {
        let p = rig.params();
        let w = p.gap;
        TouchdownGuard {
            mode: GuardMode::Levitating,
            tick: 0,
            clearance_m: rig.touchdown.clearance_m,
            period_s: rig.control_period_s(),
            lift_limit_n: rig.touchdown.lift_limit(),
            gap_m: w,
            resistance_ohm: p.resistance,
            time_constant_s: p.inductance / p.resistance,
            pull: std::array::from_fn(|j| p.force[j] * (w / p.current[j]).powi(2)),
            steady_current_a: p.current,
            steady_n: std::array::from_fn(|a| p.force[a] - p.force[a + 4]),
            current_a: [0.0; 4],
            failures: 0,
            landings: 0,
            lifts: 0,
        }
    }

    pub fn mode(&self) -> GuardMode {
        self.mode
    }

    /// Landings recognised so far.
    pub fn landings(&self) -> u64 {
        self.landings
    }

    /// Lifts completed so far (the rotor back in the controller's hold).
    pub fn lifts(&self) -> u64 {
        self.lifts
    }

    /// One control period: the voltage deviations for the gaps `gaps_m`,
    /// from `law` (which the guard resets and feeds) or the guard's own.
    /// A non-finite gap or output gives the steady voltages (zero).
    pub fn step(&mut self, gaps_m: &[f64; 4], law: &mut LinearLaw) -> [f64; 4] {
        let u = if gaps_m.iter().all(|g| g.is_finite()) {
            self.decide(gaps_m, law)
        } else {
            [0.0; 4]
        };
        self.drive_currents(&u);
        self.tick += 1;
        u
    }

    fn decide(&mut self, y: &[f64; 4], law: &mut LinearLaw) -> [f64; 4] {
        let on_stop = |a: usize| y[a].abs() >= self.clearance_m * (1.0 - 1e-6);
        match self.mode {
            GuardMode::Levitating => {
                if (0..4).any(on_stop) {
                    self.landings += 1;
                    self.rest(law, SETTLE_S, y)
                } else {
                    run_law(law, y)
                }
            }
            GuardMode::Resting { until } => {
                if self.tick >= until {
                    self.mode = GuardMode::Lifting {
                        since: self.tick,
                        from: *y,
                        left: [false; 4],
                    };
                    self.decide(y, law)
                } else {
                    pin(y)
                }
            }
            GuardMode::Lifting {
                since,
                from,
                mut left,
            } => {
                let mut too_heavy = false;
                let mut landed_again = false;
                let clear_of_stop = self.clearance_m * (1.0 - LEFT_FRACTION);
                for a in 0..4 {
                    if !on_stop(a) {
                        left[a] |= y[a].abs() < clear_of_stop;
                    } else if left[a] {
                        landed_again = true;
                    } else if self.load_on_stop(a, y[a]) > self.lift_limit_n {
                        too_heavy = true;
                    }
                }
                let s = ((self.tick - since) as f64 * self.period_s / LIFT_S).min(1.0);
                // With the reference at the centre, an axis still down is
                // a failed lift, not a landing to retry at once.
                let still_down = s >= 1.0 && (0..4).any(on_stop);
                if too_heavy || landed_again || still_down {
                    self.failures += 1;
                    let wait = (RETRY_S * 2f64.powi(self.failures as i32 - 1)).min(RETRY_MAX_S);
                    return self.rest(law, wait, y);
                }
                let to_go = lift_to_go(s);
                let error: [f64; 4] = std::array::from_fn(|a| y[a] - from[a] * to_go);
                let u = run_law(law, &error);
                self.mode = if s >= 1.0 {
                    self.failures = 0;
                    self.lifts += 1;
                    GuardMode::Levitating
                } else {
                    GuardMode::Lifting { since, from, left }
                };
                u
            }
        }
    }

    /// Resets the controller and rests the rotor for `wait_s`.
    fn rest(&mut self, law: &mut LinearLaw, wait_s: f64, y: &[f64; 4]) -> [f64; 4] {
        law.reset();
        self.mode = GuardMode::Resting {
            until: self.tick + (wait_s / self.period_s).round() as u64,
        };
        pin(y)
    }

    /// The load pressing axis `a` onto its stop at gap deviation `g`, at
    /// least: its magnets' net pull away from that stop at the currents
    /// the commands have driven, less the steady pull that carries the
    /// rotor's weight. N, positive when it presses onto the stop.
    fn load_on_stop(&self, a: usize, g: f64) -> f64 {
        let w = self.gap_m;
        let ip = (self.steady_current_a[a] + self.current_a[a]).max(0.0);
        let io = (self.steady_current_a[a + 4] - self.current_a[a]).max(0.0);
        let primary = self.pull[a] * (ip / (w + g)).powi(2);
        let opposite = self.pull[a + 4] * (io / (w - g)).powi(2);
        g.signum() * (primary - opposite - self.steady_n[a])
    }

    /// Each coil pair's current deviation follows its voltage deviation
    /// through `L di/dt = e - R i`.
    fn drive_currents(&mut self, u: &[f64; 4]) {
        let k = self.period_s / self.time_constant_s;
        for (i, e) in self.current_a.iter_mut().zip(u) {
            *i += k * (e / self.resistance_ohm - *i);
        }
    }
}

/// The share of the way from the stops to the centre the lift's
/// reference has still to go at `s` (0 to 1) of [`LIFT_S`]: a half cosine.
fn lift_to_go(s: f64) -> f64 {
    0.5 + 0.5 * (std::f64::consts::PI * s).cos()
}

/// Every axis pressed onto the stop it is nearest: away from its primary
/// magnet when the gap to it is larger (g > 0), towards it otherwise.
fn pin(y: &[f64; 4]) -> [f64; 4] {
    y.map(|g| -g.signum() * PIN_V)
}

fn run_law(law: &mut LinearLaw, inputs: &[f64; 4]) -> [f64; 4] {
    law.step(inputs, f64::NAN)
        .map_or([0.0; 4], |u| [u[0], u[1], u[2], u[3]])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The built-in rig's guard and `K_LSDP`, with the rotor landed on the
    /// primary magnets' stops and the rest over: the guard lifting, at
    /// the tick the lift began; `lift_limit_n` replaces the rig file's.
    fn lifting(lift_limit_n: Option<f64>) -> (TouchdownGuard, LinearLaw, f64, u64) {
        let mut rig = BearingRig::built_in().expect("the built-in rig");
        rig.touchdown.lift_limit_n = lift_limit_n.or(rig.touchdown.lift_limit_n);
        let (_, k) = rig.built_in_controller().expect("K_LSDP");
        let mut law = LinearLaw::new(&k);
        let mut guard = TouchdownGuard::new(&rig);
        let c = rig.touchdown.clearance_m;
        let down = [-c; 4];
        guard.step(&down, &mut law);
        assert_eq!(guard.landings(), 1);
        while matches!(guard.mode(), GuardMode::Resting { .. }) {
            guard.step(&down, &mut law);
        }
        let GuardMode::Lifting { since, .. } = guard.mode() else {
            panic!("not lifting after the rest: {:?}", guard.mode());
        };
        (guard, law, c, since)
    }

    /// The gaps of a lift that follows its reference exactly, `k` ticks in.
    fn on_reference(guard: &TouchdownGuard, c: f64, k: u64) -> [f64; 4] {
        [-c * lift_to_go((k as f64 * guard.period_s / LIFT_S).min(1.0)); 4]
    }

    fn retry_ticks(guard: &TouchdownGuard) -> u64 {
        (RETRY_S / guard.period_s).round() as u64
    }

    #[test]
    fn a_graze_beside_the_stop_does_not_end_the_lift_but_a_fall_does() {
        let (mut guard, mut law, c, since) = lifting(None);
        let ticks = (LIFT_S / guard.period_s) as u64;
        // Early in the lift, axis 0 is still within a tenth of the
        // clearance from its stop: touching it there is a graze.
        let mut k = 1;
        while on_reference(&guard, c, k)[0].abs() > c * (1.0 - LEFT_FRACTION / 2.0) {
            guard.step(&on_reference(&guard, c, k), &mut law);
            k += 1;
        }
        let mut graze = on_reference(&guard, c, k);
        graze[0] = -c;
        guard.step(&graze, &mut law);
        assert!(
            matches!(guard.mode(), GuardMode::Lifting { .. }),
            "a graze ended the lift: {:?}",
            guard.mode()
        );
        // Half way up, the same contact is a fall.
        while k < ticks / 2 {
            k += 1;
            guard.step(&on_reference(&guard, c, k), &mut law);
        }
        let mut fall = on_reference(&guard, c, k);
        fall[0] = -c;
        let tick = since + k + 1;
        guard.step(&fall, &mut law);
        assert_eq!(
            guard.mode(),
            GuardMode::Resting {
                until: tick + retry_ticks(&guard)
            }
        );
        assert_eq!((guard.landings(), guard.lifts()), (1, 0));
    }

    #[test]
    fn a_lift_that_ends_with_an_axis_down_rests_before_the_next() {
        // A load limit the probe never reaches: axis 0 is held on its stop
        // by a load the probe does not see, the others follow the lift.
        let (mut guard, mut law, c, since) = lifting(Some(f64::MAX));
        let ticks = (LIFT_S / guard.period_s).ceil() as u64 + 1;
        for k in 1..=ticks {
            let mut y = on_reference(&guard, c, k);
            y[0] = -c;
            guard.step(&y, &mut law);
            if let GuardMode::Resting { until } = guard.mode() {
                assert!(k >= ticks - 1, "given up at tick {k} of {ticks}");
                assert_eq!(until, since + k + retry_ticks(&guard));
                assert_eq!((guard.landings(), guard.lifts()), (1, 0));
                return;
            }
        }
        panic!("still {:?} after the lift's end", guard.mode());
    }
}

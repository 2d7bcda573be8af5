//! The plant side of one sensor tick: the chopper latches at its period
//! boundaries and the physics is integrated with a fixed fine step, split
//! exactly at the chopper's switching instant. Time is counted in whole
//! ticks so that every process agrees on it bit for bit.

use super::amplifier::{Amplifier, CommandIn, Period};
use super::model::{Limits, Magnet, Plant, State};
use super::SuspensionRig;

#[derive(Debug, Clone)]
pub struct SuspensionSim {
    pub plant: Plant,
    pub amplifier: Amplifier,
    pub period: Period,
    /// The newest command received, for the next period boundary.
    pub newest: Option<CommandIn>,
    /// The tick whose start the state is at.
    pub tick: u64,
    tick_s: f64,
    steps_per_tick: u64,
    ticks_per_period: u64,
}

impl SuspensionSim {
    pub fn new(rig: &SuspensionRig) -> SuspensionSim {
        let limits = Limits {
            rest_gap: rig.mechanics.rest_gap_m,
            min_gap: rig.mechanics.min_gap_m,
        };
        let tick_s = rig.sensor_period_s();
        SuspensionSim {
            plant: Plant::at_rest(Magnet::from_rig(rig), limits),
            amplifier: Amplifier::from_rig(rig),
            period: Amplifier::off(0.0),
            newest: None,
            tick: 0,
            tick_s,
            steps_per_tick: (tick_s / rig.mechanics.internal_step_s).round() as u64,
            ticks_per_period: rig.ticks_per_chopper_period(),
        }
    }

    /// Simulated time of tick `k`, s.
    pub fn time_of(&self, k: u64) -> f64 {
        k as f64 * self.tick_s
    }

    pub fn now(&self) -> f64 {
        self.time_of(self.tick)
    }

    /// Whether the current tick starts a chopper period.
    pub fn at_period_boundary(&self) -> bool {
        self.latches_at(self.tick)
    }

    /// Whether tick `k` starts a chopper period, where the newest command
    /// is latched.
    pub fn latches_at(&self, k: u64) -> bool {
        k.is_multiple_of(self.ticks_per_period)
    }

    /// A command arrives now; it replaces any earlier one.
    pub fn receive(&mut self, voltage: f64, safe: bool) {
        self.newest = Some(CommandIn {
            voltage,
            t_received: self.now(),
            safe,
        });
    }

    /// At a period boundary, latch the newest command; returns the new
    /// period, or `None` between boundaries.
    pub fn latch(&mut self) -> Option<Period> {
        if !self.at_period_boundary() {
            return None;
        }
        self.period = self.amplifier.latch(self.now(), self.newest);
        Some(self.period)
    }

    /// Terminal voltage at the current instant.
    pub fn voltage_now(&self) -> f64 {
        self.amplifier.voltage(&self.period, self.now())
    }

    pub fn state(&self) -> State {
        self.plant.state
    }

    /// Integrates from this tick to the next with downward force `force`.
    pub fn advance(&mut self, force: f64) {
        let t_start = self.now();
        let h = self.tick_s / self.steps_per_tick as f64;
        let switch = self.amplifier.switch_time(&self.period);
        for n in 0..self.steps_per_tick {
            let a = t_start + n as f64 * h;
            let b = a + h;
            match switch {
                // Split the step exactly at the switching instant.
                Some(ts) if ts > a && ts < b => {
                    let e1 = self.amplifier.voltage(&self.period, a);
                    self.plant.step(ts - a, e1, force);
                    let e2 = self.amplifier.voltage(&self.period, b);
                    self.plant.step(b - ts, e2, force);
                }
                _ => {
                    // The voltage is constant over the step: take it mid-step.
                    let e = self.amplifier.voltage(&self.period, a + h / 2.0);
                    self.plant.step(h, e, force);
                }
            }
        }
        self.tick += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::super::AmplifierKind;
    use super::*;

    #[test]
    fn switched_and_averaged_chopper_give_the_same_mean_current() {
        // Hold the mass (it cannot lift at 30 V from 12 mm) and compare the
        // current after 1 s: the switched chopper's current ripples around
        // the averaged one's.
        let mut rig = SuspensionRig::load("suspension").unwrap();
        let mut currents = vec![];
        for kind in [AmplifierKind::Chopper, AmplifierKind::Averaged] {
            rig.amplifier.kind = kind;
            let mut sim = SuspensionSim::new(&rig);
            let mut sum = 0.0;
            let mut n = 0;
            for k in 0..5000 {
                sim.receive(30.0, false);
                sim.latch();
                if k >= 4000 {
                    sum += sim.state().i;
                    n += 1;
                }
                sim.advance(0.0);
            }
            assert_eq!(sim.state().x, 0.012);
            currents.push(sum / n as f64);
        }
        let steady = 30.0 / 35.6;
        assert!((currents[1] - steady).abs() < 1e-3, "{currents:?}");
        assert!(
            (currents[0] - currents[1]).abs() < 0.01 * steady,
            "{currents:?}"
        );
    }

    #[test]
    fn the_chopper_is_safe_within_two_periods_of_the_last_command() {
        let rig = SuspensionRig::load("suspension").unwrap();
        // The last command arrives at every tick of the second period in turn.
        for last in 1..=10u64 {
            let mut sim = SuspensionSim::new(&rig);
            for k in 0..60u64 {
                if k <= 10 + last {
                    sim.receive(30.0, false);
                }
                let latched = sim.latch();
                if latched.is_some_and(|p| p.safe) && k > 10 {
                    let after = (k - (10 + last)) as f64 * rig.sensor_period_s();
                    assert!(
                        after <= 2.0 * rig.amplifier.period_s + 1e-12,
                        "safe {after} s after the last command"
                    );
                    assert!(
                        after > rig.amplifier.period_s - 1e-12,
                        "safe already {after} s after it"
                    );
                    break;
                }
                assert!(k < 59, "never safe");
                sim.advance(0.0);
            }
        }
    }

    #[test]
    fn without_commands_the_output_is_off() {
        let rig = SuspensionRig::load("suspension").unwrap();
        let mut sim = SuspensionSim::new(&rig);
        for _ in 0..100 {
            sim.latch();
            assert_eq!(sim.voltage_now(), 0.0);
            sim.advance(0.0);
        }
        assert_eq!(sim.state().i, 0.0);
    }
}

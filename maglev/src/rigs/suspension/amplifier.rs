//! The thyristor chopper: it samples the newest command once at the start
//! of each period and switches the supply on for the duty cycle,
//! freewheeling (0 V) for the rest. Without a fresh command it stays off
//! (its safe state): the coil freewheels and the mass comes down.

use super::{AmplifierKind, SuspensionRig};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Amplifier {
    pub kind: AmplifierKind,
    pub supply: f64,
    pub period: f64,
    pub min_output: f64,
    pub max_output: f64,
    /// Oldest command age (s) still taken as fresh.
    pub watchdog: f64,
}

/// What the chopper does during one period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Period {
    pub start: f64,
    /// Mean output over the period, V.
    pub mean: f64,
    /// How long the supply is on, s.
    pub on_time: f64,
    pub safe: bool,
}

/// A command as the chopper sees it: its voltage and when it arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandIn {
    pub voltage: f64,
    /// Plant time at which the plant received it. Plant time, not wall
    /// time: when the host stalls the plant, the rig's time stands still
    /// too, and a command that was fresh before the stall still is.
    pub t_received: f64,
    /// The controller itself asks for the safe state.
    pub safe: bool,
}

impl Amplifier {
    pub fn from_rig(rig: &SuspensionRig) -> Amplifier {
        let a = &rig.amplifier;
        Amplifier {
            kind: a.kind,
            supply: a.supply_v,
            period: a.period_s,
            min_output: a.min_output_v,
            max_output: a.max_output_v,
            // A command older than one period less than the watchdog at a
            // boundary is stale: the output is then safe at most
            // `watchdog_periods` periods after the last command arrived.
            watchdog: a.watchdog_periods.saturating_sub(1) as f64 * a.period_s,
        }
    }

    /// The safe state: off for the whole period.
    pub fn off(start: f64) -> Period {
        Period {
            start,
            mean: 0.0,
            on_time: 0.0,
            safe: true,
        }
    }

    /// Decides the period starting at `start` from the newest command.
    pub fn latch(&self, start: f64, command: Option<CommandIn>) -> Period {
        let fresh = command.filter(|c| {
            // 1 ns of slack: command times and period starts are both whole ticks.
            !c.safe && c.voltage.is_finite() && start - c.t_received <= self.watchdog + 1e-9
        });
        match fresh {
            None => Amplifier::off(start),
            Some(c) => {
                let mean = c.voltage.clamp(self.min_output, self.max_output);
                Period {
                    start,
                    mean,
                    on_time: self.period * mean / self.supply,
                    safe: false,
                }
            }
        }
    }

    /// Terminal voltage at time `t` within period `p`.
    pub fn voltage(&self, p: &Period, t: f64) -> f64 {
        match self.kind {
            AmplifierKind::Averaged => p.mean,
            AmplifierKind::Chopper => {
                if t - p.start < p.on_time {
                    self.supply
                } else {
                    0.0
                }
            }
        }
    }

    /// The switching instant of `p`, if the output changes within it.
    pub fn switch_time(&self, p: &Period) -> Option<f64> {
        match self.kind {
            AmplifierKind::Chopper if p.on_time > 0.0 && p.on_time < self.period => {
                Some(p.start + p.on_time)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn amp(kind: AmplifierKind) -> Amplifier {
        Amplifier {
            kind,
            supply: 70.0,
            period: 0.002,
            min_output: 17.0,
            max_output: 60.0,
            watchdog: 0.004,
        }
    }

    #[test]
    fn chopper_duty_gives_the_commanded_mean() {
        let a = amp(AmplifierKind::Chopper);
        let p = a.latch(
            1.0,
            Some(CommandIn {
                voltage: 35.0,
                t_received: 0.9998,
                safe: false,
            }),
        );
        assert_eq!(p.mean, 35.0);
        assert!((p.on_time - 0.001).abs() < 1e-15);
        assert_eq!(a.voltage(&p, 1.0005), 70.0);
        assert_eq!(a.voltage(&p, 1.0015), 0.0);
        assert_eq!(a.switch_time(&p), Some(1.001));
        // Mean over the period by fine sampling.
        let n = 100_000;
        let mean: f64 = (0..n)
            .map(|k| a.voltage(&p, 1.0 + 0.002 * (k as f64 + 0.5) / n as f64))
            .sum::<f64>()
            / n as f64;
        assert!((mean - 35.0).abs() < 0.01, "{mean}");
    }

    #[test]
    fn output_is_limited_and_positive() {
        let a = amp(AmplifierKind::Averaged);
        let cmd = |v| {
            Some(CommandIn {
                voltage: v,
                t_received: 0.0,
                safe: false,
            })
        };
        assert_eq!(a.latch(0.0, cmd(-50.0)).mean, 17.0);
        assert_eq!(a.latch(0.0, cmd(500.0)).mean, 60.0);
        assert_eq!(a.voltage(&a.latch(0.0, cmd(500.0)), 0.001), 60.0);
    }

    #[test]
    fn stale_missing_nan_or_safe_commands_turn_it_off() {
        let a = amp(AmplifierKind::Chopper);
        let c = CommandIn {
            voltage: 30.0,
            t_received: 0.0,
            safe: false,
        };
        assert!(!a.latch(0.004, Some(c)).safe);
        assert!(a.latch(0.0042, Some(c)).safe);
        assert!(a.latch(0.0, None).safe);
        assert!(
            a.latch(
                0.0,
                Some(CommandIn {
                    voltage: f64::NAN,
                    ..c
                })
            )
            .safe
        );
        assert!(a.latch(0.0, Some(CommandIn { safe: true, ..c })).safe);
        assert_eq!(a.voltage(&a.latch(0.0, None), 0.0), 0.0);
    }
}

//! A controller of one's own in Rust, as its own small binary: Table 2's
//! state feedback of the suspension (eq. 10) with an integral of the gap
//! error added, which removes the offset a constant force leaves under
//! the built-in law. Run it in control-proc's place:
//!
//!     cargo build --release --example own_controller
//!     supervisor run --rig suspension --clock lockstep --duration 3 \
//!         --force step:0N:20N@1s --controller-cmd target/release/examples/own_controller

use maglev::rigs::suspension::model::{Design, StateFeedback};
use maglev::rigs::suspension::{SuspensionCommand, SuspensionMeasurement, SuspensionRig};
use maglev::rigs::{Controller, Drive, Rig};

/// The integral gain, per second, times the position gain: its zero at
/// 3 rad/s sits well below the loop's 35 rad/s.
const INTEGRAL_PER_S: f64 = 3.0;
/// The integral starts once the gap first comes this close to the
/// reference: the lift-off from the support does not wind it up.
const LEVITATING_WITHIN_M: f64 = 0.5e-3;
/// Its share of the voltage is held within this, V.
const INTEGRAL_LIMIT_V: f64 = 20.0;

struct WithIntegral {
    law: StateFeedback,
    period_s: f64,
    /// ∫ (x - xr) dt since lift-off, m s.
    integral: f64,
    levitating: bool,
    voltage: f64,
    safe: bool,
}

impl WithIntegral {
    fn new(rig: &SuspensionRig) -> WithIntegral {
        WithIntegral {
            law: StateFeedback::from_design(&Design::from_rig(rig)),
            period_s: rig.period_s(),
            integral: 0.0,
            levitating: false,
            voltage: 0.0,
            safe: true,
        }
    }
}

impl Controller<SuspensionRig> for WithIntegral {
    fn step(&mut self, m: &SuspensionMeasurement, drive: &Drive) {
        let (x, v, i, xr) = (m.gap_m, m.velocity_m_s, m.current_a, drive.reference_m);
        self.safe = ![x, v, i, xr].iter().all(|s| s.is_finite());
        if self.safe {
            return;
        }
        self.levitating |= (x - xr).abs() < LEVITATING_WITHIN_M;
        let gain = INTEGRAL_PER_S * self.law.k;
        if self.levitating {
            let limit = INTEGRAL_LIMIT_V / gain;
            self.integral = (self.integral + (x - xr) * self.period_s).clamp(-limit, limit);
        }
        self.voltage = self.law.voltage(x, v, i, xr) + gain * self.integral;
    }

    fn command(
        &self,
        m: &SuspensionMeasurement,
        drive: &Drive,
        t_receive_ns: u64,
        t_publish_ns: u64,
    ) -> SuspensionCommand {
        let voltage = if self.safe { 0.0 } else { self.voltage };
        SuspensionCommand::answer(m, drive, t_receive_ns, t_publish_ns, voltage, self.safe)
    }

    fn stale(&mut self, seq: u64, now_ns: u64) -> SuspensionCommand {
        SuspensionCommand::stale(seq, now_ns)
    }
}

fn main() {
    maglev_runtime::own::main(SuspensionRig::load, |rig| Ok(WithIntegral::new(rig)))
}

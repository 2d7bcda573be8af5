//! The bearing's gap sensors: the four gap deviations as the plant
//! publishes them (the thesis models no sensor dynamics). Lock-step only.

use maglev::bearing::BearingRig;
use maglev_bus::bus::{BEARING_MEASUREMENT, BEARING_STATE, DRIVE};
use maglev_bus::child::{self, ChildArgs, ClockMode};
use maglev_bus::samples::BearingMeasurement;
use maglev_bus::{monotonic_ns, BusNode, Wake};
use std::time::Duration;

pub fn run(args: ChildArgs, _rig: &BearingRig, node: BusNode) -> anyhow::Result<()> {
    if args.clock != ClockMode::Lockstep {
        anyhow::bail!("the bearing rig runs as processes in lock-step only (--clock lockstep)");
    }
    let states = node.subscriber(BEARING_STATE, 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let tx = node.publisher(BEARING_MEASUREMENT)?;
    child::start(&args, "sensor-proc")?;
    let mut next = 0u64;
    loop {
        match states.wait(Duration::from_millis(50))? {
            Wake::Interrupted => return Ok(()),
            Wake::TimedOut => {
                if drives.latest()?.is_some_and(|d| d.stop != 0) {
                    return Ok(());
                }
                continue;
            }
            Wake::Notified => {}
        }
        while let Some(s) = states.try_recv()? {
            if s.seq == next {
                tx.send(&BearingMeasurement {
                    seq: s.seq,
                    t_sim_ns: s.t_sim_ns,
                    t_sensor_sample_ns: monotonic_ns(),
                    gaps_m: s.gaps_m,
                })?;
                next += 1;
            }
        }
    }
}

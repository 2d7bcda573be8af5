//! The bearing's controller: a discrete MIMO state-space controller from
//! a controller file (`supervisor design --rig bearing --out FILE`), four
//! gaps in, four voltage deviations out, u = K y. Lock-step only.

use maglev::bearing::{controller_file, BearingRig};
use maglev_bus::bus::{BEARING_COMMAND, BEARING_MEASUREMENT, DRIVE};
use maglev_bus::child::{self, ChildArgs, ClockMode};
use maglev_bus::samples::BearingCommand;
use maglev_bus::{monotonic_ns, BusNode, Wake};
use std::time::Duration;

pub fn run(args: ChildArgs, rig: &BearingRig, node: BusNode) -> anyhow::Result<()> {
    if args.clock != ClockMode::Lockstep {
        anyhow::bail!("the bearing rig runs as processes in lock-step only (--clock lockstep)");
    }
    let Some(path) = args.controller.as_deref() else {
        anyhow::bail!(
            "the bearing rig needs --controller FILE (write one with `supervisor design --rig bearing --out FILE`)"
        );
    };
    // Refuses wrong dimensions, non-finite entries and a loop this rig's
    // plant makes unstable, before the stack starts.
    let loaded = controller_file::load_for_rig(path, rig)?;
    let mut runner = loaded.runner();
    let measurements = node.subscriber(BEARING_MEASUREMENT, 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let tx = node.publisher(BEARING_COMMAND)?;
    child::start(&args, "control-proc")?;
    let mut next = 0u64;
    loop {
        let woke = measurements.wait(Duration::from_millis(50))?;
        if woke == Wake::Interrupted || drives.latest()?.is_some_and(|d| d.stop != 0) {
            return Ok(());
        }
        while let Some(m) = measurements.try_recv()? {
            if m.seq == next {
                let u = runner.step(m.gaps_m);
                tx.send(&BearingCommand {
                    seq: m.seq,
                    t_sensor_sample_ns: m.t_sensor_sample_ns,
                    t_ctrl_publish_ns: monotonic_ns(),
                    voltages_v: u,
                })?;
                next += 1;
            }
        }
    }
}

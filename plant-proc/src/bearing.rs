//! The bearing's plant: the rigid rotor, eight coils, the retainer
//! bearings. Lock-step: tick k publishes the state sampled at k and then
//! integrates one control period with the command that answered k - 1
//! (zero before), exactly as `maglev::bearing::run_closed_loop` with
//! `Timing::OneStepDelay`.

use maglev::bearing::{BearingRig, BearingSim};
use maglev_bus::bus::{BEARING_COMMAND, BEARING_STATE, DRIVE};
use maglev_bus::child::{self, ChildArgs, ClockMode};
use maglev_bus::samples::{BearingCommand, BearingState};
use maglev_bus::{monotonic_ns, BusNode, Wake};
use std::time::Duration;

pub fn run(args: ChildArgs, rig: &BearingRig, node: BusNode) -> anyhow::Result<()> {
    if args.clock != ClockMode::Lockstep {
        anyhow::bail!("the bearing rig runs as processes in lock-step only (--clock lockstep)");
    }
    let drives = node.subscriber(DRIVE, 16)?;
    let commands = node.subscriber(BEARING_COMMAND, 16)?;
    let states = node.publisher(BEARING_STATE)?;
    let mut sim = BearingSim::new(rig);
    let dt = sim.control_period_s();
    let period_ns = (dt * 1e9).round() as u64;
    child::start(&args, "plant-proc")?;
    let mut next = 0u64;
    loop {
        match drives.wait(Duration::from_millis(50))? {
            Wake::Interrupted => return Ok(()),
            Wake::TimedOut => continue,
            Wake::Notified => {}
        }
        while let Some(d) = drives.try_recv()? {
            if d.stop != 0 {
                return Ok(());
            }
            if d.tick != next {
                continue;
            }
            let mut newest: Option<BearingCommand> = None;
            commands.drain(|c| {
                if newest.is_none_or(|n| c.seq > n.seq) {
                    newest = Some(*c);
                }
            })?;
            // The answer to the previous tick; none yet at tick 0.
            let applied = newest
                .filter(|c| c.seq + 1 == next)
                .map_or([0.0; 4], |c| c.voltages_v);
            states.send(&BearingState {
                seq: next,
                t_sim_ns: next * period_ns,
                t_publish_ns: monotonic_ns(),
                gaps_m: sim.gaps(),
                current_deviations_a: sim.current_deviations(),
                applied_v: applied,
                touchdowns: sim.touchdowns(),
            })?;
            sim.advance(applied, dt);
            next += 1;
        }
    }
}

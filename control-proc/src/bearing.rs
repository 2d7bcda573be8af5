//! The bearing's controller: a discrete MIMO state-space controller from
//! a controller file (`supervisor design --rig bearing --out FILE`), four
//! gaps in, four voltage deviations out, u = K y. Woken by each
//! measurement; in real time every new measurement is stepped in order
//! (the controller's state integrates each sample once) and the newest is
//! answered.

use maglev::bearing::{controller_file, BearingRig};
use maglev_bus::bus::{BEARING_COMMAND, BEARING_MEASUREMENT, CONTROL_STATS, DRIVE};
use maglev_bus::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev_bus::samples::BearingCommand;
use maglev_bus::{monotonic_ns, BusNode, Trigger, Wake};
use std::time::Duration;

pub fn run(args: ChildArgs, rig: &BearingRig, node: BusNode) -> anyhow::Result<()> {
    let Some(path) = args.controller.as_deref() else {
        anyhow::bail!(
            "the bearing rig needs --controller FILE (write one with `supervisor design --rig bearing --out FILE`)"
        );
    };
    // Refuses wrong dimensions, non-finite entries and a loop this rig's
    // plant makes unstable, before the stack starts.
    let loaded = controller_file::load_for_rig(path, rig)?;
    let mut runner = loaded.runner();
    let period_ns = (loaded.sample_time_s() * 1e9).round() as u64;
    let measurements = node.subscriber(BEARING_MEASUREMENT, 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let tx = node.publisher(BEARING_COMMAND)?;
    let mut stats = StatsPublisher::new(&node, CONTROL_STATS, Trigger::Event, 1000)?;
    let started = child::start(&args, "control-proc")?;
    stats.stats.rt = started.rt;
    let mut next = 0u64;
    loop {
        let woke = measurements.wait(Duration::from_millis(50))?;
        let woke_ns = monotonic_ns();
        if woke == Wake::Interrupted
            || maglev_bus::shutdown_requested()
            || drives.latest()?.is_some_and(|d| d.stop != 0)
        {
            break;
        }
        if args.clock == ClockMode::Lockstep {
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
            continue;
        }
        let t_receive = monotonic_ns();
        let mut newest = None;
        measurements.drain(|m| {
            if m.seq >= next {
                newest = Some((m.seq, m.t_sensor_sample_ns, runner.step(m.gaps_m)));
                next = m.seq + 1;
            }
        })?;
        let Some((seq, t_sample, u)) = newest else {
            continue;
        };
        let t_publish = monotonic_ns();
        tx.send(&BearingCommand {
            seq,
            t_sensor_sample_ns: t_sample,
            t_ctrl_publish_ns: t_publish,
            voltages_v: u,
        })?;
        let s = &mut stats.stats;
        s.wakeup.record(woke_ns.saturating_sub(t_sample));
        s.compute.record(t_publish.saturating_sub(t_receive));
        if t_publish.saturating_sub(t_sample) > period_ns {
            s.compute.record_miss();
        }
        stats.tick()?;
    }
    if args.clock == ClockMode::Realtime {
        stats.publish()?;
    }
    Ok(())
}

//! The bearing's gap sensors: the four gap deviations as the plant
//! publishes them (the thesis models no sensor dynamics). Each state is
//! read as it arrives: in lock-step every one in order, in real time the
//! newest (a sensor samples the present).

use maglev::bearing::BearingRig;
use maglev_bus::bus::{BEARING_MEASUREMENT, BEARING_STATE, DRIVE, SENSOR_STATS};
use maglev_bus::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev_bus::samples::{BearingMeasurement, BearingState};
use maglev_bus::{monotonic_ns, BusNode, Trigger, Wake};
use std::time::Duration;

fn measurement(s: &BearingState) -> BearingMeasurement {
    BearingMeasurement {
        seq: s.seq,
        t_sim_ns: s.t_sim_ns,
        t_sensor_sample_ns: monotonic_ns(),
        gaps_m: s.gaps_m,
    }
}

pub fn run(args: ChildArgs, _rig: &BearingRig, node: BusNode) -> anyhow::Result<()> {
    let states = node.subscriber(BEARING_STATE, 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let tx = node.publisher(BEARING_MEASUREMENT)?;
    let mut stats = StatsPublisher::new(&node, SENSOR_STATS, Trigger::Event, 1000)?;
    let started = child::start(&args, "sensor-proc")?;
    stats.stats.rt = started.rt;
    let mut next = 0u64;
    loop {
        match states.wait(Duration::from_millis(50))? {
            Wake::Interrupted => break,
            Wake::TimedOut => {
                if drives.latest()?.is_some_and(|d| d.stop != 0) {
                    break;
                }
                continue;
            }
            Wake::Notified => {}
        }
        if maglev_bus::shutdown_requested() {
            break;
        }
        match args.clock {
            ClockMode::Lockstep => {
                while let Some(s) = states.try_recv()? {
                    if s.seq == next {
                        tx.send(&measurement(&s))?;
                        next += 1;
                    }
                }
            }
            ClockMode::Realtime => {
                let Some(s) = states.latest()?.filter(|s| s.seq >= next) else {
                    continue;
                };
                let m = measurement(&s);
                tx.send(&m)?;
                let st = &mut stats.stats;
                st.wakeup
                    .record(m.t_sensor_sample_ns.saturating_sub(s.t_publish_ns));
                // States it never read (it woke too late for them).
                st.wakeup.misses += s.seq - next;
                st.compute
                    .record(monotonic_ns().saturating_sub(m.t_sensor_sample_ns));
                next = s.seq + 1;
                stats.tick()?;
            }
        }
    }
    if args.clock == ClockMode::Realtime {
        stats.publish()?;
    }
    Ok(())
}

//! The sensors' loop. Lock-step: every state in order. Real time, as the
//! rig's [`SensorClock`] says: on their own deadlines, a phase after the
//! plant's, reading the newest state (holding the last one if none is
//! new); or woken by each state, reading the newest (a sensor samples the
//! present).

use crate::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev::rigs::{Rig, Sample, SensorClock, Sensors, StateSample};
use maglev_bus::bus::{DRIVE, SENSOR_STATS};
use maglev_bus::{monotonic_ns, BusNode, FixedRate, Trigger, Wake};
use std::time::Duration;

pub fn run<R: Rig>(rig: &R, args: &ChildArgs, node: &BusNode) -> anyhow::Result<()> {
    let states = node.subscriber(crate::state_topic::<R>(), 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let tx = crate::chain_publisher(node, crate::measurement_topic::<R>(), args.clock)?;
    let mut sensors = rig.sensors(args.seed);
    let period_ns = rig.period_ns();
    let trigger = match (args.clock, R::SENSOR_CLOCK) {
        (ClockMode::Realtime, SensorClock::Timer { .. }) => Trigger::Timer,
        _ => Trigger::Event,
    };
    let mut stats = StatsPublisher::new(node, SENSOR_STATS, trigger, 1000)?;
    let started = child::start(args, "sensor-proc")?;
    stats.stats.rt = started.rt;
    let stop_requested =
        || -> anyhow::Result<bool> { Ok(drives.latest()?.is_some_and(|d| d.stop != 0)) };
    match (args.clock, R::SENSOR_CLOCK) {
        (ClockMode::Lockstep, _) => {
            let mut next = 0u64;
            loop {
                match states.poll(Duration::from_millis(50))? {
                    Wake::Interrupted => return Ok(()),
                    Wake::TimedOut => {
                        if stop_requested()? || maglev_bus::shutdown_requested() {
                            return Ok(());
                        }
                        continue;
                    }
                    Wake::Notified => {}
                }
                while let Some(s) = states.try_recv()? {
                    if s.seq() == next {
                        tx.send(&sensors.measure(next, &s, monotonic_ns()))?;
                        next += 1;
                    }
                }
            }
        }
        (ClockMode::Realtime, SensorClock::Timer { phase_ns }) => {
            let mut rate = FixedRate::new(started.epoch_ns, period_ns, phase_ns)?;
            // A restarted sensor joins the running stack at the current tick.
            rate.skip_to_now();
            let mut last: Option<R::State> = None;
            loop {
                let t = rate.wait_next();
                if t.shutdown || maglev_bus::shutdown_requested() || stop_requested()? {
                    break;
                }
                stats.woke(&t);
                if let Some(s) = states.latest()? {
                    last = Some(s);
                }
                // Until the plant's first state arrives there is nothing to read.
                if let Some(s) = last {
                    tx.send(&sensors.measure(t.k, &s, monotonic_ns()))?;
                }
                stats.done(&t, period_ns)?;
            }
        }
        (ClockMode::Realtime, SensorClock::Event) => {
            // The state it expects next; `None` until the first: a sensor
            // that joins a running stack (a restart) has missed nothing.
            let mut next: Option<u64> = None;
            loop {
                match states.wait(Duration::from_millis(50))? {
                    Wake::Interrupted => break,
                    Wake::TimedOut => {
                        if stop_requested()? {
                            break;
                        }
                        continue;
                    }
                    Wake::Notified => {}
                }
                if maglev_bus::shutdown_requested() {
                    break;
                }
                let Some(s) = states
                    .latest()?
                    .filter(|s| next.is_none_or(|n| s.seq() >= n))
                else {
                    continue;
                };
                let t_sample = monotonic_ns();
                tx.send(&sensors.measure(s.seq(), &s, t_sample))?;
                let st = &mut stats.stats;
                st.wakeup.record(t_sample.saturating_sub(s.t_publish_ns()));
                // States it never read (it woke too late for them).
                st.wakeup.misses += s.seq() - next.unwrap_or(s.seq());
                st.compute.record(monotonic_ns().saturating_sub(t_sample));
                next = Some(s.seq() + 1);
                stats.tick()?;
            }
        }
    }
    stats.publish()?;
    Ok(())
}

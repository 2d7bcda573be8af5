//! sensor-proc: the rig's sensors, sampled at the sensor rate.
//! Thin wiring of `maglev::sensors` to the bus.

mod bearing;

use maglev::pushpull::{DisplacementSensor, PushPullRig};
use maglev::rig::{AnyRig, RigFile};
use maglev::sensors::{SensorSuite, Truth};
use maglev_bus::bus::{DRIVE, MEASUREMENT, PLANT_STATE, SENSOR_STATS};
use maglev_bus::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev_bus::BusNode;
use maglev_bus::{monotonic_ns, FixedRate, Measurement, PlantState, Trigger, Tx, Wake};
use std::time::Duration;

/// Reads the sensors at tick `k` looking at plant state `s`.
fn measure(
    sensors: &mut SensorSuite,
    tx: &Tx<Measurement>,
    rig: &RigFile,
    k: u64,
    s: &PlantState,
) -> anyhow::Result<()> {
    let t_sample = monotonic_ns();
    let t_sim_ns = k * rig.sensor_period_ns();
    let truth = Truth {
        gap: s.gap_m,
        velocity: s.velocity_m_s,
        current: s.current_a,
    };
    let r = sensors.sample(&truth, rig.tick_time(k));
    tx.send(&Measurement {
        seq: k,
        t_sim_ns,
        state_seq: s.seq,
        t_plant_publish_ns: s.t_publish_ns,
        t_sensor_sample_ns: t_sample,
        gap_m: r.gap,
        velocity_m_s: r.velocity,
        current_a: r.current,
    })?;
    Ok(())
}

/// Phase of the sensor's deadlines after the plant's, so that it reads the
/// state the plant published at the same tick.
const SENSOR_PHASE_NS: u64 = 50_000;

fn run(args: ChildArgs) -> anyhow::Result<()> {
    let (rig, node) = child::join_stack(&args, "sensor-proc")?;
    match rig {
        AnyRig::Suspension(rig) => run_suspension(args, *rig, node),
        AnyRig::PushPull(rig) => run_pushpull(args, *rig, node),
        AnyRig::Bearing(rig) => bearing::run(args, &rig, node),
    }
}

/// The push-pull rig's displacement sensor, in real time.
fn run_pushpull(args: ChildArgs, mut rig: PushPullRig, node: BusNode) -> anyhow::Result<()> {
    if args.clock == ClockMode::Lockstep {
        anyhow::bail!("the push-pull rig runs lock-step in one process (`supervisor tune`)");
    }
    let states = node.subscriber(PLANT_STATE, 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let tx = node.publisher(MEASUREMENT)?;
    if let Some(seed) = args.seed {
        rig.sensors.seed = seed;
    }
    let mut sensor = DisplacementSensor::new(&rig);
    let period_ns = (rig.sensor_period_s() * 1e9).round() as u64;
    let mut stats = StatsPublisher::new(&node, SENSOR_STATS, Trigger::Timer, 1000)?;
    let started = child::start(&args, "sensor-proc")?;
    stats.stats.rt = started.rt;
    let mut rate = FixedRate::new(started.epoch_ns, period_ns, SENSOR_PHASE_NS)?;
    rate.skip_to_now();
    let mut last: Option<PlantState> = None;
    loop {
        let t = rate.wait_next();
        let stop = drives.latest()?.is_some_and(|d| d.stop != 0);
        if t.shutdown || maglev_bus::shutdown_requested() || stop {
            break;
        }
        stats.woke(&t);
        if let Some(s) = states.latest()? {
            last = Some(s);
        }
        if let Some(s) = last {
            let t_sample = monotonic_ns();
            tx.send(&Measurement {
                seq: t.k,
                t_sim_ns: t.k * period_ns,
                state_seq: s.seq,
                t_plant_publish_ns: s.t_publish_ns,
                t_sensor_sample_ns: t_sample,
                gap_m: sensor.read(s.gap_m),
                velocity_m_s: 0.0,
                current_a: s.current_a,
            })?;
        }
        stats.done(&t, period_ns)?;
    }
    stats.publish()?;
    Ok(())
}

fn run_suspension(args: ChildArgs, rig: RigFile, node: BusNode) -> anyhow::Result<()> {
    let states = node.subscriber(PLANT_STATE, 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let tx = node.publisher(MEASUREMENT)?;
    let mut sensors = SensorSuite::new(&rig, args.seed.unwrap_or(rig.sensors.seed));
    let period_ns = rig.sensor_period_ns();
    let mut stats = StatsPublisher::new(&node, SENSOR_STATS, Trigger::Timer, 1000)?;
    let started = child::start(&args, "sensor-proc")?;
    stats.stats.rt = started.rt;
    let stop_requested =
        || -> anyhow::Result<bool> { Ok(drives.latest()?.is_some_and(|d| d.stop != 0)) };
    match args.clock {
        ClockMode::Lockstep => {
            let mut next = 0u64;
            loop {
                match states.wait(Duration::from_millis(50))? {
                    Wake::Interrupted => return Ok(()),
                    Wake::TimedOut => {
                        if stop_requested()? {
                            return Ok(());
                        }
                        continue;
                    }
                    Wake::Notified => {}
                }
                while let Some(s) = states.try_recv()? {
                    if s.seq == next {
                        measure(&mut sensors, &tx, &rig, next, &s)?;
                        next += 1;
                    }
                }
            }
        }
        ClockMode::Realtime => {
            let mut rate = FixedRate::new(started.epoch_ns, period_ns, SENSOR_PHASE_NS)?;
            // A restarted sensor joins the running stack at the current tick.
            rate.skip_to_now();
            let mut last: Option<PlantState> = None;
            loop {
                let t = rate.wait_next();
                if t.shutdown || maglev_bus::shutdown_requested() || stop_requested()? {
                    stats.publish()?;
                    return Ok(());
                }
                stats.woke(&t);
                if let Some(s) = states.latest()? {
                    last = Some(s);
                }
                // Until the plant's first state arrives there is nothing to read.
                if let Some(s) = last {
                    measure(&mut sensors, &tx, &rig, t.k, &s)?;
                }
                stats.done(&t, period_ns)?;
            }
        }
    }
}

fn main() {
    child::main("sensor-proc", run)
}

//! The push-pull rig's plant: rotor, touch-down bearings, two current
//! amplifiers with a watchdog. Real time only (its lock-step runs in one
//! process, `maglev::tune::run_lockstep`).

use maglev::pushpull::{PushPullRig, PushPullSim};
use maglev_bus::bus::{COMMAND, DRIVE, PLANT_STATE, PLANT_STATS};
use maglev_bus::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev_bus::{monotonic_ns, AppliedCommand, BusNode, Command, FixedRate, PlantState, Trigger};

/// No fresh command for this many sensor periods (2 ms) and both coils go
/// off. Longer than the loops' usual jitter (p99 under 0.1 ms here), short
/// against the rotor's time constant (t0 = 4.7 ms).
const WATCHDOG_TICKS: u64 = 10;

pub fn run(args: ChildArgs, rig: &PushPullRig, node: BusNode) -> anyhow::Result<()> {
    if args.clock == ClockMode::Lockstep {
        anyhow::bail!(
            "the push-pull rig runs lock-step in one process (`supervisor tune --clock lockstep`), \
             not as separate processes"
        );
    }
    let drives = node.subscriber(DRIVE, 16)?;
    let commands = node.subscriber(COMMAND, 16)?;
    let states = node.publisher(PLANT_STATE)?;
    let mut sim = PushPullSim::new(rig);
    let period_ns = (rig.sensor_period_s() * 1e9).round() as u64;
    let mut stats = StatsPublisher::new(&node, PLANT_STATS, Trigger::Timer, 1000)?;
    let started = child::start(&args, "plant-proc")?;
    stats.stats.rt = started.rt;
    let mut rate = FixedRate::new(started.epoch_ns, period_ns, 0)?;
    rate.skip_to_now();
    let mut newest: Option<Command> = None;
    let mut fresh_tick = 0u64;
    let mut applied = AppliedCommand {
        seq: u64::MAX,
        safe: 1,
        ..AppliedCommand::default()
    };
    let mut frozen_ticks = 0u64;
    loop {
        let t = rate.wait_next();
        if t.shutdown || maglev_bus::shutdown_requested() {
            break;
        }
        let drive = drives.latest()?.unwrap_or_default();
        if drive.stop != 0 {
            break;
        }
        stats.woke(&t);
        // As on the suspension: a host stall freezes the rig's time.
        frozen_ticks += t.missed;
        commands.drain(|c| {
            if newest.is_none_or(|n| c.seq > n.seq) {
                newest = Some(*c);
                fresh_tick = t.k;
                let now = monotonic_ns();
                applied = AppliedCommand {
                    seq: c.seq,
                    t_sensor_sample_ns: c.t_sensor_sample_ns,
                    t_ctrl_receive_ns: c.t_ctrl_receive_ns,
                    t_ctrl_publish_ns: c.t_ctrl_publish_ns,
                    t_plant_receive_ns: now,
                    t_apply_ns: now,
                    mean_voltage_v: 0.0,
                    safe: c.safe,
                    _pad: 0,
                };
            }
        })?;
        let stale = newest.is_none() || t.k.saturating_sub(fresh_tick) > WATCHDOG_TICKS;
        match newest {
            Some(c) if !stale && c.safe == 0 => sim.command(c.current_p_a, c.current_n_a),
            _ => {
                sim.command(0.0, 0.0);
                applied.safe = 1;
            }
        }
        sim.external_force = drive.force_n;
        let s = sim.state;
        states.send(&PlantState {
            seq: t.k,
            t_sim_ns: t.k * period_ns,
            t_publish_ns: monotonic_ns(),
            gap_m: s[0],
            velocity_m_s: s[1],
            current_a: s[2],
            voltage_v: 0.0,
            force_n: drive.force_n,
            applied,
            current_n_a: s[3],
        })?;
        sim.advance();
        stats.done(&t, period_ns)?;
    }
    stats.publish()?;
    child::report_frozen("plant-proc", frozen_ticks, period_ns);
    Ok(())
}

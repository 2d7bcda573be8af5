//! The bearing's plant: the rigid rotor, eight coils, the retainer
//! bearings.
//!
//! Lock-step: tick k publishes the state sampled at k and then integrates
//! one control period with the command that answered k - 1 (zero before),
//! exactly as `maglev::bearing::run_closed_loop` with
//! `Timing::OneStepDelay`.
//!
//! Real time: the same, on absolute deadlines at the control rate; the
//! voltages applied from tick k are those of the newest command that has
//! arrived (the answer to k - 1 when the loop kept its deadline; the
//! amplifiers hold the last one otherwise), zero deviation once the newest
//! answers a state more than [`WATCHDOG_TICKS`] old. A host stall of the plant freezes the
//! rig's time, as on the other rigs.

use maglev::bearing::{BearingRig, BearingSim};
use maglev_bus::bus::{BEARING_COMMAND, BEARING_STATE, DRIVE, PLANT_STATS};
use maglev_bus::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev_bus::samples::{BearingCommand, BearingState};
use maglev_bus::{monotonic_ns, BusNode, Drive, FixedRate, Rx, Trigger, Tx, Wake};
use std::time::Duration;

/// A command answering a state more than this many control periods old
/// (2 ms at 5 kHz) is dropped and the amplifiers fall back to the steady
/// voltages (zero deviation): longer than the loops' usual jitter, short
/// against the rotor's unstable time constant (about 10 ms).
pub const WATCHDOG_TICKS: u64 = 10;

/// The plant's ends of the bus and its rotor, in either clock.
struct Plant {
    drives: Rx<Drive>,
    commands: Rx<BearingCommand>,
    states: Tx<BearingState>,
    sim: BearingSim,
    dt: f64,
    period_ns: u64,
}

pub fn run(args: ChildArgs, rig: &BearingRig, node: BusNode) -> anyhow::Result<()> {
    let sim = BearingSim::new(rig);
    let dt = sim.control_period_s();
    let plant = Plant {
        drives: node.subscriber(DRIVE, 16)?,
        commands: node.subscriber(BEARING_COMMAND, 16)?,
        states: node.publisher(BEARING_STATE)?,
        sim,
        dt,
        period_ns: (dt * 1e9).round() as u64,
    };
    match args.clock {
        ClockMode::Lockstep => run_lockstep(args, plant),
        ClockMode::Realtime => run_realtime(args, plant, &node),
    }
}

/// The state sampled now, with the command applied from now on.
fn state(
    sim: &BearingSim,
    seq: u64,
    t_sim_ns: u64,
    applied: Option<&BearingCommand>,
    frozen_ticks: u64,
) -> BearingState {
    BearingState {
        seq,
        t_sim_ns,
        t_publish_ns: monotonic_ns(),
        gaps_m: sim.gaps(),
        current_deviations_a: sim.current_deviations(),
        applied_v: applied.map_or([0.0; 4], |c| c.voltages_v),
        touchdowns: sim.touchdowns(),
        applied_seq: applied.map_or(u64::MAX, |c| c.seq),
        applied_sensor_sample_ns: applied.map_or(0, |c| c.t_sensor_sample_ns),
        applied_ctrl_publish_ns: applied.map_or(0, |c| c.t_ctrl_publish_ns),
        frozen_ticks,
    }
}

fn run_lockstep(args: ChildArgs, mut p: Plant) -> anyhow::Result<()> {
    child::start(&args, "plant-proc")?;
    let mut next = 0u64;
    loop {
        match p.drives.wait(Duration::from_millis(50))? {
            Wake::Interrupted => return Ok(()),
            Wake::TimedOut => continue,
            Wake::Notified => {}
        }
        while let Some(d) = p.drives.try_recv()? {
            if d.stop != 0 {
                return Ok(());
            }
            if d.tick != next {
                continue;
            }
            let mut newest: Option<BearingCommand> = None;
            p.commands.drain(|c| {
                if newest.is_none_or(|n| c.seq > n.seq) {
                    newest = Some(*c);
                }
            })?;
            // The answer to the previous tick; none yet at tick 0.
            let applied = newest.filter(|c| c.seq + 1 == next);
            let s = state(&p.sim, next, next * p.period_ns, applied.as_ref(), 0);
            p.states.send(&s)?;
            p.sim.advance(s.applied_v, p.dt);
            next += 1;
        }
    }
}

fn run_realtime(args: ChildArgs, mut p: Plant, node: &BusNode) -> anyhow::Result<()> {
    let mut stats = StatsPublisher::new(node, PLANT_STATS, Trigger::Timer, 1000)?;
    let started = child::start(&args, "plant-proc")?;
    stats.stats.rt = started.rt;
    let mut rate = FixedRate::new(started.epoch_ns, p.period_ns, 0)?;
    rate.skip_to_now();
    let mut newest: Option<BearingCommand> = None;
    let mut frozen_ticks = 0u64;
    // Ticks the rig has run: its time, which stands still in a stall.
    let mut n = 0u64;
    loop {
        let t = rate.wait_next();
        if t.shutdown || maglev_bus::shutdown_requested() {
            break;
        }
        if p.drives.latest()?.is_some_and(|d| d.stop != 0) {
            break;
        }
        stats.woke(&t);
        frozen_ticks += t.missed;
        p.commands.drain(|c| {
            if newest.is_none_or(|prev| c.seq > prev.seq) {
                newest = Some(*c);
            }
        })?;
        // By the age of what it answers: the answer to tick n - 1 is 1 old.
        if newest.is_some_and(|c| n.saturating_sub(c.seq) > WATCHDOG_TICKS) {
            newest = None;
        }
        let s = state(&p.sim, n, n * p.period_ns, newest.as_ref(), frozen_ticks);
        p.states.send(&s)?;
        p.sim.advance(s.applied_v, p.dt);
        n += 1;
        stats.done(&t, p.period_ns)?;
    }
    stats.publish()?;
    child::report_frozen("plant-proc", frozen_ticks, p.period_ns);
    Ok(())
}

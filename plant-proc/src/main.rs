//! plant-proc: the rig's nonlinear physics and its chopper amplifier.
//! Thin wiring of `maglev::sim` to the bus; see `maglev_bus::child`.

mod bearing;
mod pushpull;

use maglev::rig::{AnyRig, RigFile};
use maglev::sim::SuspensionSim;
use maglev_bus::bus::{COMMAND, DRIVE, PLANT_STATE, PLANT_STATS};
use maglev_bus::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev_bus::BusNode;
use maglev_bus::{
    monotonic_ns, AppliedCommand, Command, Drive, FixedRate, PlantState, Rx, Trigger, Tx, Wake,
};
use std::time::Duration;

/// The plant's side of the loop, as both clocks drive it.
struct PlantLoop {
    sim: SuspensionSim,
    commands: Rx<Command>,
    states: Tx<PlantState>,
    newest: Option<Command>,
    newest_received_ns: u64,
    applied: AppliedCommand,
    period_ns: u64,
    /// Host stalls: times the loop woke after a later deadline had passed,
    /// and the deadlines they swallowed.
    stalls: u64,
    frozen_ticks: u64,
}

impl PlantLoop {
    /// Serves sensor tick `tick` (wall clock) with the inputs of `drive`:
    /// take the newest command, latch at a chopper boundary, publish the
    /// state, integrate one tick.
    fn tick(&mut self, tick: u64, drive: &Drive) -> anyhow::Result<()> {
        self.commands.drain(|c| {
            if self.newest.is_none_or(|n| c.seq > n.seq) {
                self.newest = Some(*c);
                self.newest_received_ns = monotonic_ns();
                self.sim.receive(c.voltage_v, c.safe != 0);
            }
        })?;
        if let Some(period) = self.sim.latch() {
            self.applied = match (period.safe, self.newest) {
                (false, Some(c)) => AppliedCommand {
                    seq: c.seq,
                    t_sensor_sample_ns: c.t_sensor_sample_ns,
                    t_ctrl_receive_ns: c.t_ctrl_receive_ns,
                    t_ctrl_publish_ns: c.t_ctrl_publish_ns,
                    t_plant_receive_ns: self.newest_received_ns,
                    t_apply_ns: monotonic_ns(),
                    mean_voltage_v: period.mean,
                    safe: 0,
                    _pad: 0,
                },
                _ => AppliedCommand {
                    seq: u64::MAX,
                    t_apply_ns: monotonic_ns(),
                    safe: 1,
                    ..AppliedCommand::default()
                },
            };
        }
        let s = self.sim.state();
        self.states.send(&PlantState {
            seq: tick,
            t_sim_ns: tick * self.period_ns,
            t_publish_ns: monotonic_ns(),
            gap_m: s.x,
            velocity_m_s: s.v,
            current_a: s.i,
            voltage_v: self.sim.voltage_now(),
            force_n: drive.force_n,
            applied: self.applied,
            current_n_a: 0.0,
        })?;
        self.sim.advance(drive.force_n);
        Ok(())
    }
}

fn run(args: ChildArgs) -> anyhow::Result<()> {
    let (rig, node) = child::join_stack(&args, "plant-proc")?;
    match rig {
        AnyRig::Suspension(rig) => run_suspension(args, *rig, node),
        AnyRig::PushPull(rig) => pushpull::run(args, &rig, node),
        AnyRig::Bearing(rig) => bearing::run(args, &rig, node),
    }
}

fn run_suspension(args: ChildArgs, rig: RigFile, node: BusNode) -> anyhow::Result<()> {
    let drives = node.subscriber(DRIVE, 16)?;
    let mut plant = PlantLoop {
        sim: SuspensionSim::new(&rig),
        commands: node.subscriber(COMMAND, 16)?,
        states: node.publisher(PLANT_STATE)?,
        newest: None,
        newest_received_ns: 0,
        applied: AppliedCommand {
            seq: u64::MAX,
            safe: 1,
            ..AppliedCommand::default()
        },
        period_ns: rig.sensor_period_ns(),
        stalls: 0,
        frozen_ticks: 0,
    };
    // Five statistics per second at 5 kHz.
    let mut stats = StatsPublisher::new(&node, PLANT_STATS, Trigger::Timer, 1000)?;
    let started = child::start(&args, "plant-proc")?;
    stats.stats.rt = started.rt;
    match args.clock {
        ClockMode::Lockstep => loop {
            // One drive per tick, in order; the supervisor sends tick k+1
            // only after the command answering tick k.
            match drives.wait(Duration::from_millis(50))? {
                Wake::Interrupted => return Ok(()),
                Wake::TimedOut => continue,
                Wake::Notified => {}
            }
            while let Some(d) = drives.try_recv()? {
                if d.stop != 0 {
                    return Ok(());
                }
                if d.tick == plant.sim.tick {
                    plant.tick(d.tick, &d)?;
                }
            }
        },
        ClockMode::Realtime => {
            let mut rate = FixedRate::new(started.epoch_ns, plant.period_ns, 0)?;
            // A restarted plant joins the running stack at the current tick.
            rate.skip_to_now();
            let mut drive = drives.latest()?.unwrap_or_default();
            loop {
                let t = rate.wait_next();
                if t.shutdown || maglev_bus::shutdown_requested() {
                    break;
                }
                if let Some(d) = drives.latest()? {
                    drive = d;
                }
                if drive.stop != 0 {
                    break;
                }
                // A late wake-up that swallowed deadlines means the host
                // stalled this process (on these VMs often the whole machine,
                // for up to 130 ms): the rig's time stands still with it
                // rather than leaping ahead with nobody watching, which
                // would trip the chopper's watchdog and drop the mass. The state is
                // published under the wall-clock tick, so the stall shows in
                // the recording as a flat stretch.
                stats.woke(&t);
                if t.missed > 0 {
                    plant.stalls += 1;
                    plant.frozen_ticks += t.missed;
                }
                plant.tick(t.k, &drive)?;
                stats.done(&t, plant.period_ns)?;
            }
            stats.publish()?;
            if plant.stalls > 0 {
                eprintln!(
                    "plant-proc: {} late wake-up(s) swallowed {} deadlines: the rig's time stood still for {:.1} ms",
                    plant.stalls,
                    plant.frozen_ticks,
                    (plant.frozen_ticks * plant.period_ns) as f64 * 1e-6
                );
            }
            Ok(())
        }
    }
}

fn main() {
    child::main("plant-proc", run)
}

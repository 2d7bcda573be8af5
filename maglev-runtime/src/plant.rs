//! The plant's loop: take the newest command, publish the state, integrate
//! one tick.
//!
//! Lock-step: one drive per tick, in order; the supervisor sends tick k+1
//! only after the command answering tick k. Real time: absolute deadlines
//! at the rig's tick. A late wake-up that swallowed deadlines means the
//! host stalled this process (on these VMs often the whole machine, for up
//! to 130 ms): the rig's time stands still with it rather than leaping
//! ahead with nobody watching, which would trip the amplifier's watchdog
//! and drop the mass.

use crate::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev::rigs::{CommandSample, Plant, PlantTick, Rig, Sample};
use maglev_bus::bus::{DRIVE, PLANT_STATS};
use maglev_bus::{monotonic_ns, BusNode, Drive, FixedRate, Rx, Trigger, Tx, Wake};
use std::time::Duration;

struct PlantLoop<R: Rig> {
    plant: R::Plant,
    commands: Rx<R::Command>,
    states: Tx<R::State>,
    /// The newest command's number, and whether the watchdog still lets it act.
    newest_seq: Option<u64>,
    live: bool,
    watchdog: Option<u64>,
    /// Ticks run, and deadlines swallowed by host stalls.
    run: u64,
    frozen: u64,
}

impl<R: Rig> PlantLoop<R> {
    /// Applies every command newer than the newest applied; one the
    /// amplifier cannot take (a NaN, an infinity) is applied as a request
    /// for the safe state (the supervisor reports it from its own copy).
    fn take_commands(&mut self) -> anyhow::Result<()> {
        let (plant, newest, live) = (&mut self.plant, &mut self.newest_seq, &mut self.live);
        self.commands.drain(|c| {
            if newest.is_none_or(|n| c.seq() > n) {
                *newest = Some(c.seq());
                *live = true;
                plant.receive(&c.checked(), monotonic_ns());
            }
        })?;
        Ok(())
    }

    /// Lock-step: waits until the command answering tick `k - 1` has been
    /// applied. The supervisor sends drive k once it has that command,
    /// but a publisher delivers to its subscribers one after the other:
    /// the plant's copy may still be on its way. False if the run was
    /// stopped meanwhile.
    fn await_answer(&mut self, k: u64, drives: &Rx<Drive>) -> anyhow::Result<bool> {
        let Some(previous) = k.checked_sub(1) else {
            return Ok(true);
        };
        loop {
            self.take_commands()?;
            if self.newest_seq.is_some_and(|n| n >= previous) {
                return Ok(true);
            }
            match self.commands.poll(Duration::from_millis(50))? {
                Wake::Interrupted => return Ok(false),
                // No drive but a stop can come while a tick is open.
                Wake::TimedOut if drives.latest()?.is_some_and(|d| d.stop != 0) => {
                    return Ok(false)
                }
                _ => {}
            }
        }
    }

    /// Serves the deadline `wall` with the inputs of `drive`.
    fn tick(&mut self, wall: u64, drive: &Drive) -> anyhow::Result<()> {
        self.take_commands()?;
        let plant = &mut self.plant;
        let (newest, live) = (&mut self.newest_seq, &mut self.live);
        let t = PlantTick {
            wall,
            run: self.run,
            frozen: self.frozen,
        };
        let seq = t.seq(R::STATE_NUMBERING);
        // By the age of what the command answers: the answer to the
        // previous tick is one old.
        if let (Some(limit), Some(n), true) = (self.watchdog, *newest, *live) {
            if seq.saturating_sub(n) > limit {
                *live = false;
                plant.expire();
            }
        }
        let state = plant.state(seq, &t, drive, monotonic_ns());
        self.states.send(&state)?;
        plant.advance(drive);
        self.run += 1;
        Ok(())
    }
}

pub fn run<R: Rig>(rig: &R, args: &ChildArgs, node: &BusNode) -> anyhow::Result<()> {
    let drives = node.subscriber(DRIVE, 16)?;
    let mut lp = PlantLoop::<R> {
        plant: rig.plant(),
        commands: node.subscriber(crate::command_topic::<R>(), 16)?,
        states: crate::chain_publisher(node, crate::state_topic::<R>(), args.clock)?,
        newest_seq: None,
        live: false,
        watchdog: rig.watchdog_ticks(),
        run: 0,
        frozen: 0,
    };
    let period_ns = rig.period_ns();
    // Five statistics per second at 5 kHz.
    let mut stats = StatsPublisher::new(node, PLANT_STATS, Trigger::Timer, 1000)?;
    let started = child::start(args, "plant-proc")?;
    stats.stats.rt = started.rt;
    match args.clock {
        ClockMode::Lockstep => loop {
            match drives.poll(Duration::from_millis(50))? {
                Wake::Interrupted => return Ok(()),
                Wake::TimedOut => continue,
                Wake::Notified => {}
            }
            while let Some(d) = drives.try_recv()? {
                if d.stop != 0 {
                    return Ok(());
                }
                if d.tick == lp.run {
                    if !lp.await_answer(d.tick, &drives)? {
                        return Ok(());
                    }
                    lp.tick(d.tick, &d)?;
                }
            }
        },
        ClockMode::Realtime => {
            let mut rate = FixedRate::new(started.epoch_ns, period_ns, 0)?;
            // A restarted plant joins the running stack at the current tick,
            // and numbers its states on from there.
            rate.skip_to_now();
            lp.run = rate.next_k();
            let mut drive = drives.latest()?.unwrap_or_else(|| rig.initial_drive());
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
                stats.woke(&t);
                lp.frozen += t.missed;
                lp.tick(t.k, &drive)?;
                stats.done(&t, period_ns)?;
            }
            stats.publish()?;
            child::report_frozen("plant-proc", lp.frozen, period_ns);
            Ok(())
        }
    }
}

//! The controller's loop: every new measurement is stepped, in order, and
//! the newest is answered (in lock-step every one is). Woken by each
//! measurement (`--trigger event`, the default), by its own timer a phase
//! after the sensor's (`timer`), or polling (`busy`). No measurement for
//! [`STALE_INPUT`] and it commands the safe state itself rather than leave
//! the amplifiers to the last command.

use crate::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev::rigs::{Controller, ControllerChoice, Drive, MeasurementSample, Rig, Sample};
use maglev_bus::bus::{CONTROL_STATS, DRIVE};
use maglev_bus::{monotonic_ns, BusNode, FixedRate, Rx, Trigger, Tx, Wake};
use std::time::Duration;

/// Phase of the timer trigger after the plant's deadline: after the
/// sensor's (50 µs) plus its typical wake-up and work.
pub const CONTROL_PHASE_NS: u64 = 120_000;

/// No measurement for this long and the controller commands the safe state.
/// Longer than the host's own stalls, which freeze the plant too.
pub const STALE_INPUT: Duration = Duration::from_millis(50);

struct ControlLoop<R: Rig, C> {
    ctrl: C,
    tx: Tx<R::Command>,
    drives: Rx<Drive>,
    params: Option<Rx<R::Param>>,
    drive: Drive,
    /// Whether `drive` came from the supervisor (else it is the rig's
    /// initial one).
    drive_received: bool,
    stats: StatsPublisher,
    period_ns: u64,
    last_seq: Option<u64>,
    switch: crate::switch::Switcher<R, C>,
}

impl<R: Rig, C: Controller<R> + Send + 'static> ControlLoop<R, C> {
    /// The newest drive, and any parameters sent.
    fn update(&mut self) -> anyhow::Result<()> {
        if let Some(d) = self.drives.latest()? {
            self.drive = d;
            self.drive_received = true;
        }
        if let Some(rx) = &self.params {
            let ctrl = &mut self.ctrl;
            rx.drain(|p| ctrl.param(p))?;
        }
        self.switch.update()
    }

    /// Lock-step: waits until the drive of tick `k` is here; false if the
    /// run stops first.
    fn await_drive(&mut self, k: u64) -> anyhow::Result<bool> {
        loop {
            self.update()?;
            if self.stopping() {
                return Ok(false);
            }
            if self.drive_received && self.drive.tick >= k {
                return Ok(true);
            }
            if self.drives.poll(Duration::from_millis(50))? == Wake::Interrupted {
                return Ok(false);
            }
        }
    }

    fn stopping(&self) -> bool {
        self.drive.stop != 0 || maglev_bus::shutdown_requested()
    }

    /// Steps every pending measurement newer than the last answered, in
    /// order, and answers the newest; whether there was one. `woke_ns`:
    /// when an event or busy loop noticed it (its wake-up latency counts
    /// from the sample); `None` for the timer, whose wake-up counts
    /// against its deadline.
    fn step_new(&mut self, rx: &Rx<R::Measurement>, woke_ns: Option<u64>) -> anyhow::Result<bool> {
        let t_receive = monotonic_ns();
        let next = self.last_seq.map_or(0, |s| s + 1);
        self.switch.before_step(&mut self.ctrl, next, false);
        let (ctrl, drive, last) = (&mut self.ctrl, &self.drive, self.last_seq);
        let mut newest: Option<R::Measurement> = None;
        rx.drain(|m| {
            let seen = newest.map_or(last, |n| Some(n.seq()));
            if seen.is_none_or(|s| m.seq() > s) {
                ctrl.step(m, drive);
                newest = Some(*m);
            }
        })?;
        match newest {
            Some(m) => {
                self.answer(&m, t_receive, woke_ns)?;
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Publishes the answer to `m`, the last measurement stepped.
    fn answer(
        &mut self,
        m: &R::Measurement,
        t_receive: u64,
        woke_ns: Option<u64>,
    ) -> anyhow::Result<()> {
        let t_publish = monotonic_ns();
        let c = self
            .switch
            .blend(self.ctrl.command(m, &self.drive, t_receive, t_publish));
        self.tx.send(&c)?;
        let s = &mut self.stats.stats;
        if let Some(w) = woke_ns {
            s.wakeup.record(w.saturating_sub(m.t_sample_ns()));
            // Measurements not answered: stepped but superseded, or never
            // received (a timer loop counts its swallowed deadlines instead).
            if let Some(last) = self.last_seq {
                s.wakeup.misses += m.seq().saturating_sub(last + 1);
            }
        }
        s.compute.record(t_publish.saturating_sub(t_receive));
        if t_publish.saturating_sub(m.t_sample_ns()) > self.period_ns {
            s.compute.record_miss();
        }
        self.last_seq = Some(m.seq());
        self.stats.tick()
    }

    /// Asks for the safe state (stale input).
    fn stale(&mut self) -> anyhow::Result<()> {
        let seq = self.last_seq.map_or(0, |s| s + 1);
        let c = self.ctrl.stale(seq, monotonic_ns());
        self.tx.send(&c)?;
        self.switch.safe_sent(c);
        Ok(())
    }
}

/// control-proc's loop: the rig's own controller, or the file's.
pub fn run<R: Rig>(rig: &R, args: &ChildArgs, node: &BusNode) -> anyhow::Result<()> {
    // A controller the rig refuses fails the start, before the run.
    let ctrl = rig.controller(&ControllerChoice {
        file: args.controller.clone(),
    })?;
    run_with(rig, args, node, ctrl, |rig, path| {
        rig.controller(&ControllerChoice {
            file: Some(path.to_string()),
        })
    })
}

/// The loop with controller `ctrl`, switched to those `make` makes of a
/// controller file (`ctl controller load`).
pub fn run_with<R: Rig, C: Controller<R> + Send + 'static>(
    rig: &R,
    args: &ChildArgs,
    node: &BusNode,
    ctrl: C,
    make: crate::switch::Make<R, C>,
) -> anyhow::Result<()> {
    let measurements = node.subscriber(crate::measurement_topic::<R>(), 16)?;
    // Before the real-time setup: the loader thread is not the loop's.
    let switch = crate::switch::Switcher::new(rig, node, make)?;
    let trigger = match args.clock {
        ClockMode::Lockstep => Trigger::Event,
        ClockMode::Realtime => args.trigger,
    };
    let mut lp = ControlLoop::<R, C> {
        ctrl,
        tx: crate::chain_publisher(node, crate::command_topic::<R>(), args.clock)?,
        drives: node.subscriber(DRIVE, 16)?,
        params: match crate::param_topic::<R>() {
            Some(t) => Some(node.subscriber(t, 16)?),
            None => None,
        },
        drive: rig.initial_drive(),
        drive_received: false,
        // Five statistics per second at 5 kHz.
        stats: StatsPublisher::new(node, CONTROL_STATS, trigger, 1000)?,
        period_ns: rig.period_ns(),
        last_seq: None,
        switch,
    };
    let mut args = args.clone();
    if trigger == Trigger::Busy {
        // A poller never sleeps: at the same SCHED_FIFO priority it would
        // starve the sensor on its core, so it runs one below and is
        // preempted whenever a measurement is being made.
        args.priority = args.priority.map(|p| p.saturating_sub(1).max(1));
    }
    let started = child::start(&args, "control-proc")?;
    lp.stats.stats.rt = started.rt;
    // The supervisor publishes the first drive before it starts the run.
    lp.update()?;
    match (args.clock, trigger) {
        // Every measurement in order: the run must be reproducible.
        (ClockMode::Lockstep, _) => loop {
            let woke = measurements.poll(Duration::from_millis(50))?;
            lp.update()?;
            if lp.stopping() || woke == Wake::Interrupted {
                break;
            }
            while let Some(m) = measurements.try_recv()? {
                if m.seq() == lp.last_seq.map_or(0, |s| s + 1) {
                    // The drive of this tick went out before its state,
                    // and the next cannot go before this answer: wait for
                    // it (a publisher delivers to one subscriber after the
                    // other, so it may still be on its way here).
                    if !lp.await_drive(m.seq())? {
                        break;
                    }
                    // A switch due now waits for its controller: the run
                    // stays reproducible.
                    if !lp.switch.before_step(&mut lp.ctrl, m.seq(), true) {
                        break;
                    }
                    let t_receive = monotonic_ns();
                    lp.ctrl.step(&m, &lp.drive);
                    lp.answer(&m, t_receive, None)?;
                }
            }
        },
        (ClockMode::Realtime, Trigger::Event) => loop {
            let woke = measurements.wait(STALE_INPUT)?;
            let woke_ns = monotonic_ns();
            lp.update()?;
            if lp.stopping() || woke == Wake::Interrupted {
                break;
            }
            if woke == Wake::TimedOut {
                lp.stale()?;
                continue;
            }
            lp.step_new(&measurements, Some(woke_ns))?;
        },
        (ClockMode::Realtime, Trigger::Timer) => {
            let mut rate = FixedRate::new(started.epoch_ns, lp.period_ns, CONTROL_PHASE_NS)?;
            rate.skip_to_now();
            loop {
                let t = rate.wait_next();
                lp.update()?;
                if t.shutdown || lp.stopping() {
                    break;
                }
                lp.stats.woke(&t);
                lp.step_new(&measurements, None)?;
            }
        }
        (ClockMode::Realtime, Trigger::Busy) => {
            let mut polls = 0u64;
            loop {
                polls += 1;
                // A poller is never interrupted: ask for signals here.
                if polls.is_multiple_of(4096) && maglev_bus::signals::poll_shutdown() {
                    break;
                }
                let now = monotonic_ns();
                lp.update()?;
                if lp.stopping() {
                    break;
                }
                lp.step_new(&measurements, Some(now))?;
            }
        }
    }
    lp.stats.publish()?;
    if let Some(r) = lp.ctrl.report() {
        eprintln!("control-proc: {r}");
    }
    Ok(())
}

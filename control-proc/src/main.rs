//! control-proc: the fixed-rate controller loop. Woken by each measurement
//! (`--trigger event`, the default), by its own timer a phase after the
//! sensor's (`timer`), or polling (`busy`). Thin wiring of
//! `maglev::control` to the bus.

mod bearing;
mod pushpull;

use maglev::control::SuspensionController;
use maglev::rig::{AnyRig, RigFile};
use maglev_bus::bus::{COMMAND, CONTROL_STATS, DRIVE, MEASUREMENT};
use maglev_bus::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev_bus::BusNode;
use maglev_bus::{monotonic_ns, Command, Drive, FixedRate, Measurement, Rx, Trigger, Tx, Wake};
use std::time::Duration;

/// Phase of the timer trigger after the plant's deadline: after the
/// sensor's (50 µs) plus its typical wake-up and work.
const CONTROL_PHASE_NS: u64 = 120_000;

struct ControlLoop {
    ctrl: SuspensionController,
    tx: Tx<Command>,
    stats: StatsPublisher,
    period_ns: u64,
    last_seq: Option<u64>,
}

impl ControlLoop {
    /// Asks the amplifier for its safe state (stale input).
    fn safe(&mut self) -> anyhow::Result<()> {
        let now = monotonic_ns();
        let seq = self.last_seq.map_or(0, |s| s + 1);
        self.tx.send(&Command {
            seq,
            t_sim_ns: 0,
            t_sensor_sample_ns: 0,
            t_ctrl_receive_ns: now,
            t_ctrl_publish_ns: now,
            voltage_v: 0.0,
            reference_m: f64::NAN,
            safe: 1,
            _pad: 0,
            ..Command::default()
        })?;
        Ok(())
    }

    /// Whether `m` is newer than the last one answered.
    fn is_new(&self, m: &Measurement) -> bool {
        self.last_seq.is_none_or(|s| m.seq > s)
    }

    /// Answers `m`. `woke_ns`: when an event or busy loop noticed it (its
    /// wake-up latency is counted from the sample); `None` for the timer,
    /// whose wake-up counts against its deadline.
    fn answer(
        &mut self,
        m: &Measurement,
        drive: &Drive,
        woke_ns: Option<u64>,
    ) -> anyhow::Result<()> {
        let t_receive = monotonic_ns();
        let out = self.ctrl.on_measurement(
            m.seq,
            m.gap_m,
            m.velocity_m_s,
            m.current_a,
            drive.reference_m,
        );
        let t_publish = monotonic_ns();
        self.tx.send(&Command {
            seq: m.seq,
            t_sim_ns: m.t_sim_ns,
            t_sensor_sample_ns: m.t_sensor_sample_ns,
            t_ctrl_receive_ns: t_receive,
            t_ctrl_publish_ns: t_publish,
            voltage_v: out.voltage,
            reference_m: drive.reference_m,
            safe: u32::from(out.safe),
            _pad: 0,
            ..Command::default()
        })?;
        let s = &mut self.stats.stats;
        if let Some(w) = woke_ns {
            s.wakeup.record(w.saturating_sub(m.t_sensor_sample_ns));
        }
        // Measurements that came and went unanswered (a timer loop counts
        // its swallowed deadlines instead, in `woke`).
        if let (Some(last), Some(_)) = (self.last_seq, woke_ns) {
            s.wakeup.misses += m.seq.saturating_sub(last + 1);
        }
        s.compute.record(t_publish.saturating_sub(t_receive));
        if t_publish.saturating_sub(m.t_sensor_sample_ns) > self.period_ns {
            s.compute.record_miss();
        }
        self.last_seq = Some(m.seq);
        self.stats.tick()
    }
}

/// No measurement for this long and the controller commands the safe state.
/// Longer than the host's own stalls, which freeze the plant too.
pub(crate) const STALE_INPUT: Duration = Duration::from_millis(50);

/// The newest drive, or the one we had.
fn update_drive(drives: &Rx<Drive>, drive: &mut Drive) -> anyhow::Result<()> {
    if let Some(d) = drives.latest()? {
        *drive = d;
    }
    Ok(())
}

fn run(args: ChildArgs) -> anyhow::Result<()> {
    let (rig, node) = child::join_stack(&args, "control-proc")?;
    match rig {
        AnyRig::Suspension(rig) => run_suspension(args, *rig, node),
        AnyRig::PushPull(rig) => pushpull::run(args, &rig, node),
        AnyRig::Bearing(rig) => bearing::run(args, &rig, node),
    }
}

fn run_suspension(mut args: ChildArgs, rig: RigFile, node: BusNode) -> anyhow::Result<()> {
    let measurements = node.subscriber(MEASUREMENT, 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let trigger = match args.clock {
        ClockMode::Lockstep => Trigger::Event,
        ClockMode::Realtime => args.trigger,
    };
    let mut lp = ControlLoop {
        ctrl: SuspensionController::from_rig(&rig),
        tx: node.publisher(COMMAND)?,
        // Five statistics per second at 5 kHz.
        stats: StatsPublisher::new(&node, CONTROL_STATS, trigger, 1000)?,
        period_ns: rig.sensor_period_ns(),
        last_seq: None,
    };
    if trigger == Trigger::Busy {
        // A poller never sleeps: at the same SCHED_FIFO priority it would
        // starve the sensor on its core, so it runs one below and is
        // preempted whenever a measurement is being made.
        args.priority = args.priority.map(|p| p.saturating_sub(1).max(1));
    }
    let started = child::start(&args, "control-proc")?;
    lp.stats.stats.rt = started.rt;
    // The supervisor publishes the first drive before it starts the run;
    // should it be missing, hold the rig's nominal gap, never 0 m.
    let mut drive = drives.latest()?.unwrap_or(Drive {
        reference_m: rig.magnet.nominal_gap_m,
        ..Drive::default()
    });
    match (args.clock, trigger) {
        // Every measurement in order: the run must be reproducible.
        (ClockMode::Lockstep, _) => loop {
            let woke = measurements.wait(Duration::from_millis(50))?;
            update_drive(&drives, &mut drive)?;
            if drive.stop != 0 || woke == Wake::Interrupted {
                break;
            }
            while let Some(m) = measurements.try_recv()? {
                if m.seq == lp.last_seq.map_or(0, |s| s + 1) {
                    lp.answer(&m, &drive, None)?;
                }
            }
        },
        // Real time answers only the newest: an old measurement is worth nothing.
        (ClockMode::Realtime, Trigger::Event) => loop {
            let woke = measurements.wait(STALE_INPUT)?;
            let woke_ns = monotonic_ns();
            update_drive(&drives, &mut drive)?;
            if drive.stop != 0 || woke == Wake::Interrupted {
                break;
            }
            if woke == Wake::TimedOut {
                // No measurement for this long: ask for the safe state
                // ourselves rather than leave the coil to the last command.
                lp.safe()?;
                continue;
            }
            if let Some(m) = measurements.latest()?.filter(|m| lp.is_new(m)) {
                lp.answer(&m, &drive, Some(woke_ns))?;
            }
        },
        (ClockMode::Realtime, Trigger::Timer) => {
            let mut rate = FixedRate::new(started.epoch_ns, lp.period_ns, CONTROL_PHASE_NS)?;
            rate.skip_to_now();
            loop {
                let t = rate.wait_next();
                update_drive(&drives, &mut drive)?;
                if t.shutdown || maglev_bus::shutdown_requested() || drive.stop != 0 {
                    break;
                }
                lp.stats.woke(&t);
                if let Some(m) = measurements.latest()?.filter(|m| lp.is_new(m)) {
                    lp.answer(&m, &drive, None)?;
                }
            }
        }
        (ClockMode::Realtime, Trigger::Busy) => {
            let mut polls = 0u64;
            loop {
                polls += 1;
                if let Some(m) = measurements.latest()?.filter(|m| lp.is_new(m)) {
                    let woke_ns = monotonic_ns();
                    update_drive(&drives, &mut drive)?;
                    lp.answer(&m, &drive, Some(woke_ns))?;
                } else if polls.is_multiple_of(4096) {
                    update_drive(&drives, &mut drive)?;
                    // A poller is never interrupted: ask for signals here.
                    if maglev_bus::signals::poll_shutdown() {
                        break;
                    }
                }
                if drive.stop != 0 || maglev_bus::shutdown_requested() {
                    break;
                }
            }
        }
    }
    lp.stats.publish()
}

fn main() {
    child::main("control-proc", run)
}

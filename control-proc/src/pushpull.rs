//! The push-pull rig's controller: runs, on every measurement, the law
//! the supervisor's tuner has sent (`maglev::pushpull::LawRunner`), from
//! the measurement the law names on. Real time, woken by each measurement.

use maglev::pushpull::{Law, LawRunner, PushPullRig};
use maglev_bus::bus::{COMMAND, CONTROL_STATS, DRIVE, LAW, MEASUREMENT};
use maglev_bus::child::{self, ChildArgs, ClockMode, StatsPublisher};
use maglev_bus::{monotonic_ns, BusNode, Command, Trigger, TuneLaw, Wake};

pub fn run(args: ChildArgs, rig: &PushPullRig, node: BusNode) -> anyhow::Result<()> {
    if args.clock == ClockMode::Lockstep {
        anyhow::bail!("the push-pull rig runs lock-step in one process (`supervisor tune`)");
    }
    if args.trigger != Trigger::Event {
        anyhow::bail!("the push-pull controller is woken by each measurement: use --trigger event");
    }
    let measurements = node.subscriber(MEASUREMENT, 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let laws = node.subscriber(LAW, 16)?;
    let tx = node.publisher(COMMAND)?;
    let mut stats = StatsPublisher::new(&node, CONTROL_STATS, Trigger::Event, 1000)?;
    let period_ns = (rig.sensor_period_s() * 1e9).round() as u64;
    let max_current = rig.amplifier.max_current_a;
    // Until the supervisor sends a law, and whenever its law is unusable,
    // the coils stay off.
    let mut runner = LawRunner::new(rig);
    let mut pending: Option<TuneLaw> = None;
    let mut last_law_seq: Option<u64> = None;
    let mut refused: Option<(u64, maglev::pushpull::LawError)> = None;
    let mut last_seq: Option<u64> = None;
    let started = child::start(&args, "control-proc")?;
    stats.stats.rt = started.rt;
    loop {
        let woke = measurements.wait(crate::STALE_INPUT)?;
        let woke_ns = monotonic_ns();
        let stop = drives.latest()?.is_some_and(|d| d.stop != 0);
        if stop || woke == Wake::Interrupted || maglev_bus::shutdown_requested() {
            break;
        }
        laws.drain(|l| {
            if last_law_seq.is_none_or(|s| l.seq > s) {
                last_law_seq = Some(l.seq);
                pending = Some(*l);
            }
        })?;
        if woke == Wake::TimedOut {
            runner.set(Law::Safe, runner.calibration());
            let now = monotonic_ns();
            tx.send(&Command {
                seq: last_seq.map_or(0, |s| s + 1),
                t_ctrl_receive_ns: now,
                t_ctrl_publish_ns: now,
                reference_m: f64::NAN,
                safe: 1,
                ..Command::default()
            })?;
            continue;
        }
        // Every new measurement is stepped, in order, and the newest is
        // answered: the rate estimate and the relay then see each sample
        // once, as the tuner's copy of the law does (answering only the
        // newest, stepping it alone, took the difference over two periods
        // for one). Numbers the sensor skipped are missing for both (the
        // tuner is told of the gap); should this 16-sample buffer overflow
        // (a 3 ms stall of this process), the replicas differ by what it
        // lost.
        let t_receive = monotonic_ns();
        let mut newest = None;
        measurements.drain(|m| {
            if last_seq.is_some_and(|s| m.seq <= s) {
                return;
            }
            if let Some(l) = pending.filter(|l| l.from_seq <= m.seq) {
                pending = None;
                match l.law(max_current) {
                    Ok((law, cal)) => runner.set(law, cal),
                    Err(e) => {
                        runner.set(Law::Safe, runner.calibration());
                        // Said once, when the loop ends: no log or
                        // allocation inside the loop.
                        if refused.is_none() {
                            refused = Some((l.seq, e));
                        }
                    }
                }
            }
            newest = Some((*m, runner.step(m.gap_m)));
        })?;
        let Some((m, out)) = newest else {
            continue;
        };
        let t_publish = monotonic_ns();
        tx.send(&Command {
            seq: m.seq,
            t_sim_ns: m.t_sim_ns,
            t_sensor_sample_ns: m.t_sensor_sample_ns,
            t_ctrl_receive_ns: t_receive,
            t_ctrl_publish_ns: t_publish,
            voltage_v: 0.0,
            reference_m: match runner.law {
                Law::Pd { reference_m, .. } => reference_m,
                _ => f64::NAN,
            },
            safe: u32::from(out.safe),
            _pad: 0,
            current_p_a: out.ip,
            current_n_a: out.in_,
            bias_p_a: out.bias_p,
        })?;
        let s = &mut stats.stats;
        s.wakeup
            .record(woke_ns.saturating_sub(m.t_sensor_sample_ns));
        // Numbers not answered: stepped but superseded, or never received.
        if let Some(last) = last_seq {
            s.wakeup.misses += m.seq.saturating_sub(last + 1);
        }
        s.compute.record(t_publish.saturating_sub(t_receive));
        if t_publish.saturating_sub(m.t_sensor_sample_ns) > period_ns {
            s.compute.record_miss();
        }
        last_seq = Some(m.seq);
        stats.tick()?;
    }
    stats.publish()?;
    if let Some((seq, e)) = refused {
        eprintln!("control-proc: law {seq} refused: {e}; the coils were switched off");
    }
    Ok(())
}

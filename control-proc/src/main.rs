//! control-proc: the fixed-rate controller loop, woken by each measurement.
//! Thin wiring of `maglev::control` to the bus.

use maglev::control::SuspensionController;
use maglev_bus::bus::{COMMAND, DRIVE, MEASUREMENT};
use maglev_bus::child::{self, ChildArgs, ClockMode};
use maglev_bus::{monotonic_ns, Command, Drive, Measurement, Tx, Wake};
use std::time::Duration;

fn answer(
    ctrl: &mut SuspensionController,
    tx: &Tx<Command>,
    m: &Measurement,
    drive: &Drive,
) -> anyhow::Result<()> {
    let t_receive = monotonic_ns();
    let out = ctrl.on_measurement(
        m.seq,
        m.gap_m,
        m.velocity_m_s,
        m.current_a,
        drive.reference_m,
    );
    tx.send(&Command {
        seq: m.seq,
        t_sim_ns: m.t_sim_ns,
        t_sensor_sample_ns: m.t_sensor_sample_ns,
        t_ctrl_receive_ns: t_receive,
        t_ctrl_publish_ns: monotonic_ns(),
        voltage_v: out.voltage,
        reference_m: drive.reference_m,
        safe: u32::from(out.safe),
        _pad: 0,
    })?;
    Ok(())
}

fn run(args: ChildArgs) -> anyhow::Result<()> {
    let (rig, node) = child::join_stack(&args, "control-proc")?;
    let measurements = node.subscriber(MEASUREMENT, 16)?;
    let drives = node.subscriber(DRIVE, 16)?;
    let tx = node.publisher(COMMAND)?;
    let mut ctrl = SuspensionController::from_rig(&rig);
    child::start(&args, "control-proc")?;
    // The supervisor publishes the first drive before it starts the run.
    let mut drive = drives.latest()?.unwrap_or_default();
    let mut next = 0u64;
    loop {
        let woke = measurements.wait(Duration::from_millis(50))?;
        if let Some(d) = drives.latest()? {
            drive = d;
        }
        if drive.stop != 0 || woke == Wake::Interrupted {
            return Ok(());
        }
        match args.clock {
            // Every measurement in order: the run must be reproducible.
            ClockMode::Lockstep => {
                while let Some(m) = measurements.try_recv()? {
                    if m.seq == next {
                        answer(&mut ctrl, &tx, &m, &drive)?;
                        next += 1;
                    }
                }
            }
            // Only the newest: an old measurement is worth nothing.
            ClockMode::Realtime => {
                if let Some(m) = measurements.latest()? {
                    answer(&mut ctrl, &tx, &m, &drive)?;
                }
            }
        }
    }
}

fn main() {
    child::main("control-proc", run)
}

//! The whole loop in one process, tick by tick, in exactly the order the
//! four processes run it in lock-step: drive → plant (latch, publish,
//! integrate) → sensors → controller → the plant's next tick. It is the
//! reference the multi-process run must reproduce bit for bit, and the
//! fastest way to study a controller.

use crate::control::SuspensionController;
use crate::record::Row;
use crate::rig::RigFile;
use crate::sensors::{SensorSuite, Truth};
use crate::sim::SuspensionSim;
use crate::spec::Profile;

/// Runs `ticks` sensor ticks from rest and returns one row per tick.
pub fn run(rig: &RigFile, seed: u64, reference: &Profile, force: &Profile, ticks: u64) -> Vec<Row> {
    let mut plant = SuspensionSim::new(rig);
    let mut sensors = SensorSuite::new(rig, seed);
    let mut controller = SuspensionController::from_rig(rig);
    // The command of tick k reaches the plant at tick k + 1.
    let mut in_flight: Option<(f64, bool)> = None;
    let mut rows = Vec::with_capacity(ticks as usize);
    for k in 0..ticks {
        let t = plant.time_of(k);
        let (xr, f) = (reference.at(t), force.at(t));
        if let Some((voltage, safe)) = in_flight.take() {
            plant.receive(voltage, safe);
        }
        plant.latch();
        let s = plant.state();
        let voltage = plant.voltage_now();
        let reading = sensors.sample(
            &Truth {
                gap: s.x,
                velocity: s.v,
                current: s.i,
            },
            t,
        );
        let out = controller.on_measurement(k, reading.gap, reading.velocity, reading.current, xr);
        in_flight = Some((out.voltage, out.safe));
        rows.push(Row {
            t_s: t,
            gap_m: s.x,
            velocity_m_s: s.v,
            current_a: s.i,
            voltage_v: voltage,
            reference_m: xr,
            force_n: f,
            gap_meas_m: reading.gap,
            velocity_meas_m_s: reading.velocity,
            current_meas_a: reading.current,
            command_v: out.voltage,
            amp_mean_v: plant.period.mean,
            amp_safe: if plant.period.safe { 1.0 } else { 0.0 },
        });
        plant.advance(f);
    }
    rows
}

//! The whole loop of any rig in one process, tick by tick, in exactly the
//! order the four processes run it in lock-step: drive k → plant (the
//! command answering k - 1 arrives, the state of k is published, the
//! physics advances) → sensors → controller (steps measurement k with
//! drive k and answers it). It is the reference the process run must
//! reproduce bit for bit, for every rig, and the fastest way to study a
//! controller. Timestamps are not taken (they are not in a recording).

use super::{Controller, ControllerChoice, Drive, Plant, PlantTick, Rig, Sensors};

/// Runs `ticks` ticks of `rig` with `choice`'s controller and sensor noise
/// `seed` (`None`: the rig file's), `drive(k)` giving tick k's inputs, and
/// returns one row of `R::COLUMNS` per tick.
pub fn run<R: Rig>(
    rig: &R,
    choice: &ControllerChoice,
    seed: Option<u64>,
    drive: impl Fn(u64) -> Drive,
    ticks: u64,
) -> anyhow::Result<Vec<Vec<f64>>> {
    let mut plant = rig.plant();
    let mut sensors = rig.sensors(seed);
    let mut controller = rig.controller(choice)?;
    if let Some(p) = rig.initial_param(choice) {
        controller.param(&p);
    }
    let mut in_flight: Option<R::Command> = None;
    let mut rows = Vec::with_capacity(ticks as usize);
    let mut row = vec![f64::NAN; R::COLUMNS.len()];
    for k in 0..ticks {
        let d = drive(k);
        if let Some(c) = in_flight.take() {
            plant.receive(&c, 0);
        }
        let t = PlantTick {
            wall: k,
            run: k,
            frozen: 0,
        };
        let s = plant.state(k, &t, &d, 0);
        plant.advance(&d);
        let m = sensors.measure(k, &s, 0);
        controller.step(&m, &d);
        let c = controller.command(&m, &d, 0, 0);
        in_flight = Some(c);
        rig.row(k as f64 * rig.period_s(), &s, Some(&m), Some(&c), &mut row);
        rows.push(row.clone());
    }
    Ok(rows)
}

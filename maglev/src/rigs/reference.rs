//! The whole loop of any rig in one process, tick by tick, in exactly the
//! order the four processes run it in lock-step: drive k → plant (the
//! command answering k - 1 arrives, the state of k is published, the
//! physics advances) → sensors → controller (steps measurement k with
//! drive k and answers it). It is the reference the process run must
//! reproduce bit for bit, for every rig, the supervisor's one-process
//! clock (`--clock sim`) and the sweep's engine. Timestamps are not taken
//! (they are not in a recording).

use super::{Controller, ControllerChoice, Drive, Plant, PlantTick, Rig, Sensors};

/// One rig's plant, sensors and controller, stepped in one process.
pub struct InProcess<R: Rig> {
    plant: R::Plant,
    sensors: R::Sensors,
    controller: R::Controller,
    /// The command answering the previous tick, on its way to the plant.
    in_flight: Option<R::Command>,
    k: u64,
}

/// What one tick produced.
pub struct TickSamples<R: Rig> {
    pub state: R::State,
    pub measurement: R::Measurement,
    pub command: R::Command,
}

impl<R: Rig> InProcess<R> {
    /// `rig` with `choice`'s controller (and its first parameters) and
    /// sensor noise `seed` (`None`: the rig file's).
    pub fn new(rig: &R, choice: &ControllerChoice, seed: Option<u64>) -> anyhow::Result<Self> {
        let mut controller = rig.controller(choice)?;
        if let Some(p) = rig.initial_param(choice) {
            controller.param(&p);
        }
        Ok(Self {
            plant: rig.plant(),
            sensors: rig.sensors(seed),
            controller,
            in_flight: None,
            k: 0,
        })
    }

    /// Runs the next tick with inputs `d`.
    pub fn tick(&mut self, d: &Drive) -> TickSamples<R> {
        let k = self.k;
        if let Some(c) = self.in_flight.take() {
            self.plant.receive(&c, 0);
        }
        let t = PlantTick {
            wall: k,
            run: k,
            frozen: 0,
        };
        let state = self.plant.state(k, &t, d, 0);
        self.plant.advance(d);
        let measurement = self.sensors.measure(k, &state, 0);
        self.controller.step(&measurement, d);
        let command = self.controller.command(&measurement, d, 0, 0);
        self.in_flight = Some(command);
        self.k += 1;
        TickSamples {
            state,
            measurement,
            command,
        }
    }

    /// What the controller has to say at the end (as control-proc prints).
    pub fn report(&self) -> Option<String> {
        self.controller.report()
    }
}

/// Tick `k`'s row of `R::COLUMNS`, as the recorder joins it.
pub fn row<R: Rig>(rig: &R, k: u64, t: &TickSamples<R>, out: &mut [f64]) {
    rig.row(
        k as f64 * rig.period_s(),
        &t.state,
        Some(&t.measurement),
        Some(&t.command),
        out,
    );
}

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
    let mut lp = InProcess::new(rig, choice, seed)?;
    let mut rows = Vec::with_capacity(ticks as usize);
    let mut row = vec![f64::NAN; R::COLUMNS.len()];
    for k in 0..ticks {
        let t = lp.tick(&drive(k));
        self::row(rig, k, &t, &mut row);
        rows.push(row.clone());
    }
    Ok(rows)
}

//! The whole loop of any rig in one process, tick by tick, in exactly the
//! order the four processes run it in lock-step: drive k → plant (the
//! command answering k - 1 arrives, the state of k is published, the
//! physics advances) → sensors → controller (steps measurement k with
//! drive k and answers it). It is the reference the process run must
//! reproduce bit for bit, for every rig, the supervisor's one-process
//! clock (`--clock sim`) and the sweep's engine. Timestamps are not taken
//! (they are not in a recording).

use crossbeam::queue::ArrayQueue;
use crossbeam::utils::Backoff;

use super::{CommandSample, Controller, ControllerChoice, Drive, Plant, PlantTick, Rig, Sensors};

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
            self.plant.receive(&c.checked(), 0);
        }
        let state = plant_state::<R>(&mut self.plant, k, d);
        self.plant.advance(d);
        let samples = sense_and_answer(&mut self.sensors, &mut self.controller, k, state, d);
        self.in_flight = Some(samples.command);
        self.k += 1;
        samples
    }

    /// The controller, as the last tick left it.
    pub fn controller(&self) -> &R::Controller {
        &self.controller
    }

    /// What the controller has to say at the end (as control-proc prints).
    pub fn report(&self) -> Option<String> {
        self.controller.report()
    }

    /// Runs from the current tick while `go(k)` says so (and below `last`,
    /// if given), each tick as [`tick`](Self::tick) runs it with inputs
    /// `drive(k)`, handing it to `each`; returns the ticks run and the
    /// controller's report.
    ///
    /// The plant runs on a thread of its own, on the other core, ahead of
    /// the sensors and the controller wherever it reads no command (see
    /// [`Plant::reads_command_at`]): between the suspension's chopper
    /// latches the physics of tick k + 1 is integrated while tick k is
    /// measured and controlled. Each part does exactly what it does in
    /// [`tick`](Self::tick), in the same order, so the samples are the
    /// same bit for bit. Both threads spin before they yield: worth it
    /// only with a core for each.
    pub fn run_split(
        self,
        last: Option<u64>,
        drive: impl Fn(u64) -> Drive + Send,
        mut go: impl FnMut(u64) -> bool,
        mut each: impl FnMut(u64, &TickSamples<R>),
    ) -> (u64, Option<String>) {
        let InProcess {
            plant,
            mut sensors,
            mut controller,
            in_flight,
            k: first,
        } = self;
        // Only the newest command counts: a push replaces what is there.
        let commands = ArrayQueue::<(u64, R::Command)>::new(1);
        let mut k = first;
        std::thread::scope(|scope| {
            // The states, with room for a few chopper periods of the
            // plant's lead: a single-producer ring, whose push is a plain
            // store where a multi-producer queue's compare-and-swap would
            // wait each tick for the cache line the other core keeps
            // reading. Made here, so that it goes when this closure ends,
            // by return or by a panic in `each`, which tells the plant's
            // thread that no tick is coming.
            let (states_in, mut states) = rtrb::RingBuffer::<(Drive, R::State)>::new(64);
            let commands = &commands;
            // The plant moves to the thread's own stack: where it lies
            // beside the sensors, each core's writes evict the other's.
            scope.spawn(move || {
                run_plant_ahead::<R>(plant, first, last, in_flight, drive, states_in, commands);
            });
            while last.is_none_or(|n| k < n) && go(k) {
                let backoff = Backoff::new();
                let (d, state) = loop {
                    if let Ok(s) = states.pop() {
                        break s;
                    }
                    if states.is_abandoned() && states.is_empty() {
                        // The plant's thread ended early (it panicked): the
                        // scope's join says why.
                        return;
                    }
                    backoff.snooze();
                };
                let samples = sense_and_answer(&mut sensors, &mut controller, k, state, &d);
                commands.force_push((k, samples.command));
                each(k, &samples);
                k += 1;
            }
        });
        (k, controller.report())
    }
}

/// The state the plant publishes at tick `k` (a command received before
/// it included), as the plant process does in lock-step.
fn plant_state<R: Rig>(plant: &mut R::Plant, k: u64, d: &Drive) -> R::State {
    let t = PlantTick {
        wall: k,
        run: k,
        frozen: 0,
    };
    plant.state(k, &t, d, 0)
}

/// The sensors' reading of `state` at tick `k` and the controller's
/// answer to it, with the tick's state.
fn sense_and_answer<R: Rig>(
    sensors: &mut R::Sensors,
    controller: &mut R::Controller,
    k: u64,
    state: R::State,
    d: &Drive,
) -> TickSamples<R> {
    let measurement = sensors.measure(k, &state, 0);
    controller.step(&measurement, d);
    let command = controller.command(&measurement, d, 0, 0);
    TickSamples {
        state,
        measurement,
        command,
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

/// The plant's side of [`InProcess::run_split`]: from tick `first` (with
/// `in_flight`, the command answering the tick before it), each tick's
/// state is queued with its drive before the physics advances, and the
/// command answering k - 1 is waited for only where the plant reads it.
/// Ends after `last` or once the other side has gone.
fn run_plant_ahead<R: Rig>(
    mut plant: R::Plant,
    first: u64,
    last: Option<u64>,
    in_flight: Option<R::Command>,
    drive: impl Fn(u64) -> Drive,
    mut states: rtrb::Producer<(Drive, R::State)>,
    commands: &ArrayQueue<(u64, R::Command)>,
) {
    if let Some(c) = in_flight {
        plant.receive(&c.checked(), 0);
    }
    let mut k = first;
    while last.is_none_or(|n| k < n) {
        if k > first && plant.reads_command_at(k) {
            let backoff = Backoff::new();
            loop {
                // The controller cannot have answered tick k before the
                // state of k is queued, so the newest is k - 1 or older.
                match commands.pop() {
                    Some((seq, c)) if seq + 1 == k => {
                        plant.receive(&c.checked(), 0);
                        break;
                    }
                    _ if states.is_abandoned() => return,
                    _ => backoff.snooze(),
                }
            }
        }
        let d = drive(k);
        let mut item = (d, plant_state::<R>(&mut plant, k, &d));
        let backoff = Backoff::new();
        while let Err(rtrb::PushError::Full(back)) = states.push(item) {
            if states.is_abandoned() {
                return;
            }
            item = back;
            backoff.snooze();
        }
        plant.advance(&d);
        k += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rigs::RigRecording;
    use crate::spec::{Dimension, Profile};

    /// Rows of `run_split` from tick 0 while `go` says so.
    fn split_rows<R: Rig>(
        rig: &R,
        drive: impl Fn(u64) -> Drive + Send,
        last: Option<u64>,
        go: impl FnMut(u64) -> bool,
    ) -> (u64, Vec<Vec<f64>>) {
        let lp = InProcess::new(rig, &ControllerChoice::default(), Some(3)).expect("loop");
        let mut rows = vec![];
        let mut out = vec![f64::NAN; R::COLUMNS.len()];
        let (n, _) = lp.run_split(last, drive, go, |k, t| {
            row(rig, k, t, &mut out);
            rows.push(out.clone());
        });
        (n, rows)
    }

    /// Bits of every value, so that NaN columns compare too.
    fn bits(rows: &[Vec<f64>]) -> Vec<Vec<u64>> {
        rows.iter()
            .map(|r| r.iter().map(|v| v.to_bits()).collect())
            .collect()
    }

    #[test]
    fn the_plant_ahead_gives_the_ticks_of_the_one_thread_loop() {
        // The suspension, whose chopper reads one command in ten, through
        // a reference step and a changing force.
        let rig = crate::rigs::suspension::SuspensionRig::load("suspension").expect("rig");
        let xr = Profile::parse("step:6mm:5.5mm@0.1s", Dimension::Length).expect("spec");
        let f = Profile::parse("sine:0N:1N:7Hz", Dimension::Force).expect("spec");
        let period = rig.period_s();
        let drive = move |k: u64| Drive {
            tick: k,
            reference_m: xr.at(k as f64 * period),
            force_n: f.at(k as f64 * period),
            ..Drive::default()
        };
        let none = ControllerChoice::default();
        let one = run(&rig, &none, Some(3), drive, 1500).expect("reference");
        let (n, split) = split_rows(&rig, drive, Some(1500), |_| true);
        assert_eq!(n, 1500);
        assert_eq!(bits(&split), bits(&one));
        // The rig must have lifted for the comparison to mean anything.
        let gap = <crate::rigs::suspension::SuspensionRig as RigRecording>::COLUMNS
            .iter()
            .position(|c| *c == "gap_m")
            .expect("a gap column");
        assert!(one[1499][gap] < one[0][gap] - 1e-3, "the mass lifted");
        // Stopped from outside between two latches, in the middle of a run
        // without an end: the ticks before the stop, and no more.
        let (n, part) = split_rows(&rig, drive, None, |k| k < 733);
        assert_eq!(n, 733);
        assert_eq!(bits(&part), bits(&one[..733]));

        // The push-pull axis reads every command: the plant waits for each.
        let rig = crate::rigs::pushpull::PushPullRig::built_in().expect("rig");
        let base = rig.initial_drive();
        let drive = move |k: u64| Drive { tick: k, ..base };
        let one = run(&rig, &none, Some(3), drive, 600).expect("reference");
        let (n, split) = split_rows(&rig, drive, Some(600), |_| true);
        assert_eq!(n, 600);
        assert_eq!(bits(&split), bits(&one));
    }
}

//! Per-hop latency from the timestamps the samples carry, as the supervisor
//! sees them, counted against the budgets of the rig: a controller answer
//! later than one sensor period, a command not there at a chopper period
//! boundary.

use crate::stats::LatencyHistogram;
use maglev::rigs::Rig;

/// States and commands remembered to pair them for the round trip.
const RING: usize = 256;

/// The hops of the loop, in the order a sample travels them.
#[derive(Debug, Clone)]
pub struct Hops {
    /// Plant publish → sensor sample.
    pub plant_to_sensor: LatencyHistogram,
    /// Sensor sample → controller receive.
    pub sensor_to_controller: LatencyHistogram,
    /// Controller receive → publish. Misses: answered more than one sensor
    /// period after the sample.
    pub controller_compute: LatencyHistogram,
    /// Sensor sample → controller publish: the controller's wake-up and
    /// work (an answer later than one period is `controller_compute`'s
    /// miss, counted once).
    pub measurement_to_command: LatencyHistogram,
    /// Controller publish → plant receive.
    pub controller_to_plant: LatencyHistogram,
    /// Sensor sample → the plant's application, the whole path to the
    /// actuator. Misses: an application without the command answering
    /// the tick just before it.
    pub sensor_to_actuator: LatencyHistogram,
    /// State published → the command answering it published, over every
    /// command whose state was seen (on time or late).
    pub state_to_command: LatencyHistogram,
    /// Applications of an older command than the answer to the tick
    /// before (the loop missed its deadline), and of none (start-up, the
    /// watchdog's or the controller's safe state).
    pub late_applications: u64,
    pub uncommanded_applications: u64,
    period_ns: u64,
    last_apply_ns: u64,
    states: [(u64, u64); RING],
    commands: [(u64, u64); RING],
}

fn since(later: u64, earlier: u64) -> Option<u64> {
    (later != 0 && earlier != 0 && later >= earlier).then(|| later - earlier)
}

impl Default for Hops {
    fn default() -> Self {
        Hops::new(0)
    }
}

impl Hops {
    /// `period_ns`: the rig's tick, the budget of an answer.
    pub fn new(period_ns: u64) -> Hops {
        Hops {
            plant_to_sensor: LatencyHistogram::new(),
            sensor_to_controller: LatencyHistogram::new(),
            controller_compute: LatencyHistogram::new(),
            measurement_to_command: LatencyHistogram::new(),
            controller_to_plant: LatencyHistogram::new(),
            sensor_to_actuator: LatencyHistogram::new(),
            state_to_command: LatencyHistogram::new(),
            late_applications: 0,
            uncommanded_applications: 0,
            period_ns,
            last_apply_ns: 0,
            states: [(u64::MAX, 0); RING],
            commands: [(u64::MAX, 0); RING],
        }
    }

    pub fn measurement<R: Rig>(&mut self, m: &R::Measurement) {
        let t = R::measurement_stamps(m);
        if let Some(d) = since(t.t_sample_ns, t.t_state_publish_ns) {
            self.plant_to_sensor.record(d);
        }
    }

    pub fn command<R: Rig>(&mut self, c: &R::Command) {
        use maglev::rigs::Sample;
        let t = R::command_stamps(c);
        if let Some(d) = since(t.t_receive_ns, t.t_sample_ns) {
            self.sensor_to_controller.record(d);
        }
        if let Some(d) = since(t.t_publish_ns, t.t_receive_ns) {
            self.controller_compute.record(d);
        }
        if let Some(total) = since(t.t_publish_ns, t.t_sample_ns) {
            self.measurement_to_command.record(total);
            if total > self.period_ns {
                self.controller_compute.record_miss();
            }
        }
        // Answers to a stale input carry no sample time: no round trip.
        if t.t_sample_ns != 0 {
            let seq = c.seq();
            self.commands[seq as usize % RING] = (seq, t.t_publish_ns);
            self.pair(seq);
        }
    }

    /// Every state carries the command the plant applies; each
    /// application is counted once, on the state of its tick.
    pub fn state<R: Rig>(&mut self, s: &R::State) {
        use maglev::rigs::{Sample, StateSample};
        let seq = s.seq();
        self.states[seq as usize % RING] = (seq, s.t_publish_ns());
        self.pair(seq);
        let a = R::applied(s);
        // Tick 0 has no command to apply yet: not a miss.
        if a.t_apply_ns == 0 || a.t_apply_ns == self.last_apply_ns || seq == 0 {
            return;
        }
        self.last_apply_ns = a.t_apply_ns;
        let Some(answered) = a.seq else {
            self.uncommanded_applications += 1;
            self.sensor_to_actuator.record_miss();
            return;
        };
        if answered + 1 < seq {
            self.late_applications += 1;
            self.sensor_to_actuator.record_miss();
        }
        if let Some(d) = since(a.t_plant_receive_ns, a.t_ctrl_publish_ns) {
            self.controller_to_plant.record(d);
        }
        if let Some(d) = since(a.t_apply_ns, a.t_sensor_sample_ns) {
            self.sensor_to_actuator.record(d);
        }
    }

    /// The round trip of tick `seq`, once its state and its answer are both seen.
    fn pair(&mut self, seq: u64) {
        let (s, c) = (
            self.states[seq as usize % RING],
            self.commands[seq as usize % RING],
        );
        if s.0 == seq && c.0 == seq {
            if let Some(d) = since(c.1, s.1) {
                self.state_to_command.record(d);
            }
            self.commands[seq as usize % RING].0 = u64::MAX;
        }
    }

    /// (name, histogram) in path order, for reports.
    pub fn named(&self) -> [(&'static str, &LatencyHistogram); 7] {
        [
            ("plant_to_sensor", &self.plant_to_sensor),
            ("sensor_to_controller", &self.sensor_to_controller),
            ("controller_compute", &self.controller_compute),
            ("measurement_to_command", &self.measurement_to_command),
            ("controller_to_plant", &self.controller_to_plant),
            ("sensor_to_actuator", &self.sensor_to_actuator),
            ("state_to_command", &self.state_to_command),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::{AppliedCommand, Command, Measurement, PlantState};
    use maglev::rig::RigFile;

    #[test]
    fn hops_and_misses_from_constructed_samples() {
        let mut h = Hops::new(200_000);
        h.measurement::<RigFile>(&Measurement {
            t_plant_publish_ns: 1_000_000,
            t_sensor_sample_ns: 1_050_000,
            ..Default::default()
        });
        assert_eq!(h.plant_to_sensor.count, 1);
        assert_eq!(h.plant_to_sensor.max_ns, 50_000);
        // On time: 30 µs to the controller, 20 µs of compute.
        h.command::<RigFile>(&Command {
            t_sensor_sample_ns: 1_050_000,
            t_ctrl_receive_ns: 1_080_000,
            t_ctrl_publish_ns: 1_100_000,
            ..Default::default()
        });
        // Late: answered 250 µs after the sample, more than one period.
        h.command::<RigFile>(&Command {
            t_sensor_sample_ns: 2_000_000,
            t_ctrl_receive_ns: 2_240_000,
            t_ctrl_publish_ns: 2_250_000,
            ..Default::default()
        });
        assert_eq!(h.sensor_to_controller.count, 2);
        assert_eq!(h.controller_compute.misses, 1);
        assert_eq!(h.controller_compute.min_ns, 10_000);
        // A boundary at tick 10 applying the answer to tick 9: on time, counted once.
        let applied = AppliedCommand {
            seq: 9,
            t_sensor_sample_ns: 1_050_000,
            t_ctrl_publish_ns: 1_100_000,
            t_plant_receive_ns: 1_120_000,
            t_apply_ns: 1_250_000,
            ..Default::default()
        };
        for seq in 10..20 {
            h.state::<RigFile>(&PlantState {
                seq,
                applied,
                ..Default::default()
            });
        }
        assert_eq!(h.sensor_to_actuator.count, 1);
        assert_eq!(h.sensor_to_actuator.max_ns, 200_000);
        assert_eq!(h.controller_to_plant.max_ns, 20_000);
        assert_eq!(h.sensor_to_actuator.misses, 0);
        // Boundary 20 applies the answer to tick 15 (late), boundary 30 is safe: two misses.
        h.state::<RigFile>(&PlantState {
            seq: 20,
            applied: AppliedCommand {
                seq: 15,
                t_apply_ns: 3_000_000,
                ..applied
            },
            ..Default::default()
        });
        h.state::<RigFile>(&PlantState {
            seq: 30,
            applied: AppliedCommand {
                seq: u64::MAX,
                safe: 1,
                t_apply_ns: 4_000_000,
                ..Default::default()
            },
            ..Default::default()
        });
        assert_eq!(h.sensor_to_actuator.misses, 2);
        assert_eq!(h.sensor_to_actuator.count, 2);
        assert_eq!((h.late_applications, h.uncommanded_applications), (1, 1));
    }

    #[test]
    fn the_round_trip_pairs_a_state_with_its_answer_in_either_order() {
        let mut h = Hops::new(200_000);
        let state = |seq, t| PlantState {
            seq,
            t_publish_ns: t,
            ..Default::default()
        };
        let answer = |seq, t| Command {
            seq,
            t_sensor_sample_ns: t - 10_000,
            t_ctrl_publish_ns: t,
            ..Default::default()
        };
        h.state::<RigFile>(&state(1, 1_000_000));
        h.command::<RigFile>(&answer(1, 1_060_000));
        // The answer read before its state.
        h.command::<RigFile>(&answer(2, 1_270_000));
        h.state::<RigFile>(&state(2, 1_200_000));
        // A stale-input command has no sample time: not paired.
        h.command::<RigFile>(&Command {
            seq: 3,
            t_ctrl_publish_ns: 1_500_000,
            ..Default::default()
        });
        h.state::<RigFile>(&state(3, 1_400_000));
        assert_eq!(h.state_to_command.count, 2);
        assert_eq!(h.state_to_command.min_ns, 60_000);
        assert_eq!(h.state_to_command.max_ns, 70_000);
    }
}

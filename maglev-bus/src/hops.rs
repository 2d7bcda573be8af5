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

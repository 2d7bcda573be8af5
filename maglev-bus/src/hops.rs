//! Per-hop latency from the timestamps the samples carry, as the supervisor
//! sees them, counted against the budgets of the rig: a controller answer
//! later than one sensor period, a command not there at a chopper period
//! boundary.

use crate::samples::{Command, Measurement, PlantState};
use crate::stats::LatencyHistogram;

/// The hops of the loop, in the order a sample travels them.
#[derive(Debug, Clone, Default)]
pub struct Hops {
    /// Plant publish → sensor sample.
    pub plant_to_sensor: LatencyHistogram,
    /// Sensor sample → controller receive.
    pub sensor_to_controller: LatencyHistogram,
    /// Controller receive → publish. Misses: answered more than one sensor
    /// period after the sample.
    pub controller_compute: LatencyHistogram,
    /// Controller publish → plant receive.
    pub controller_to_plant: LatencyHistogram,
    /// Sensor sample → chopper application, the whole path to the
    /// actuator. Misses: a chopper boundary without the command answering
    /// the tick just before it.
    pub sensor_to_actuator: LatencyHistogram,
    period_ns: u64,
    last_apply_ns: u64,
}

fn since(later: u64, earlier: u64) -> Option<u64> {
    (later != 0 && earlier != 0 && later >= earlier).then(|| later - earlier)
}

impl Hops {
    pub fn new(sensor_period_ns: u64) -> Hops {
        Hops {
            period_ns: sensor_period_ns,
            ..Hops::default()
        }
    }

    pub fn measurement(&mut self, m: &Measurement) {
        if let Some(d) = since(m.t_sensor_sample_ns, m.t_plant_publish_ns) {
            self.plant_to_sensor.record(d);
        }
    }

    pub fn command(&mut self, c: &Command) {
        if let Some(d) = since(c.t_ctrl_receive_ns, c.t_sensor_sample_ns) {
            self.sensor_to_controller.record(d);
        }
        if let Some(d) = since(c.t_ctrl_publish_ns, c.t_ctrl_receive_ns) {
            self.controller_compute.record(d);
        }
        if let Some(total) = since(c.t_ctrl_publish_ns, c.t_sensor_sample_ns) {
            if total > self.period_ns {
                self.controller_compute.record_miss();
            }
        }
    }

    /// Every state carries the command applied at the last boundary; each
    /// application is counted once, on the state of its boundary tick.
    pub fn state(&mut self, s: &PlantState) {
        let a = &s.applied;
        // Boundary 0 has no command to apply yet: not a miss.
        if a.t_apply_ns == 0 || a.t_apply_ns == self.last_apply_ns || s.seq == 0 {
            return;
        }
        self.last_apply_ns = a.t_apply_ns;
        let answered_previous_tick = a.safe == 0 && a.seq != u64::MAX && a.seq + 1 >= s.seq;
        if !answered_previous_tick {
            self.sensor_to_actuator.record_miss();
        }
        if a.safe != 0 {
            return;
        }
        if let Some(d) = since(a.t_plant_receive_ns, a.t_ctrl_publish_ns) {
            self.controller_to_plant.record(d);
        }
        if let Some(d) = since(a.t_apply_ns, a.t_sensor_sample_ns) {
            self.sensor_to_actuator.record(d);
        }
    }

    /// (name, histogram) in path order, for reports.
    pub fn named(&self) -> [(&'static str, &LatencyHistogram); 5] {
        [
            ("plant_to_sensor", &self.plant_to_sensor),
            ("sensor_to_controller", &self.sensor_to_controller),
            ("controller_compute", &self.controller_compute),
            ("controller_to_plant", &self.controller_to_plant),
            ("sensor_to_actuator", &self.sensor_to_actuator),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::AppliedCommand;

    #[test]
    fn hops_and_misses_from_constructed_samples() {
        let mut h = Hops::new(200_000);
        h.measurement(&Measurement {
            t_plant_publish_ns: 1_000_000,
            t_sensor_sample_ns: 1_050_000,
            ..Default::default()
        });
        assert_eq!(h.plant_to_sensor.count, 1);
        assert_eq!(h.plant_to_sensor.max_ns, 50_000);
        // On time: 30 µs to the controller, 20 µs of compute.
        h.command(&Command {
            t_sensor_sample_ns: 1_050_000,
            t_ctrl_receive_ns: 1_080_000,
            t_ctrl_publish_ns: 1_100_000,
            ..Default::default()
        });
        // Late: answered 250 µs after the sample, more than one period.
        h.command(&Command {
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
            h.state(&PlantState {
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
        h.state(&PlantState {
            seq: 20,
            applied: AppliedCommand {
                seq: 15,
                t_apply_ns: 3_000_000,
                ..applied
            },
            ..Default::default()
        });
        h.state(&PlantState {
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
    }
}

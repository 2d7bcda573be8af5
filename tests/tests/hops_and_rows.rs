//! The supervisor's join of the three streams into rows, and its hops
//! (latency per hop, from the samples' stamps), on the suspension's
//! samples: `maglev-bus` is generic over the rig and names none.

use maglev::rigs::suspension::{
    AppliedCommand, SuspensionCommand, SuspensionMeasurement, SuspensionRig, SuspensionState,
};
use maglev::rigs::RigRecording;
use maglev_bus::hops::Hops;
use maglev_bus::join::{Joiner, Row};

#[test]
fn hops_and_misses_from_constructed_samples() {
    let mut h = Hops::new(200_000);
    h.measurement::<SuspensionRig>(&SuspensionMeasurement {
        t_plant_publish_ns: 1_000_000,
        t_sensor_sample_ns: 1_050_000,
        ..Default::default()
    });
    assert_eq!(h.plant_to_sensor.count, 1);
    assert_eq!(h.plant_to_sensor.max_ns, 50_000);
    // On time: 30 µs to the controller, 20 µs of compute.
    h.command::<SuspensionRig>(&SuspensionCommand {
        t_sensor_sample_ns: 1_050_000,
        t_ctrl_receive_ns: 1_080_000,
        t_ctrl_publish_ns: 1_100_000,
        ..Default::default()
    });
    // Late: answered 250 µs after the sample, more than one period.
    h.command::<SuspensionRig>(&SuspensionCommand {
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
        h.state::<SuspensionRig>(&SuspensionState {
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
    h.state::<SuspensionRig>(&SuspensionState {
        seq: 20,
        applied: AppliedCommand {
            seq: 15,
            t_apply_ns: 3_000_000,
            ..applied
        },
        ..Default::default()
    });
    h.state::<SuspensionRig>(&SuspensionState {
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
    let state = |seq, t| SuspensionState {
        seq,
        t_publish_ns: t,
        ..Default::default()
    };
    let answer = |seq, t| SuspensionCommand {
        seq,
        t_sensor_sample_ns: t - 10_000,
        t_ctrl_publish_ns: t,
        ..Default::default()
    };
    h.state::<SuspensionRig>(&state(1, 1_000_000));
    h.command::<SuspensionRig>(&answer(1, 1_060_000));
    // The answer read before its state.
    h.command::<SuspensionRig>(&answer(2, 1_270_000));
    h.state::<SuspensionRig>(&state(2, 1_200_000));
    // A stale-input command has no sample time: not paired.
    h.command::<SuspensionRig>(&SuspensionCommand {
        seq: 3,
        t_ctrl_publish_ns: 1_500_000,
        ..Default::default()
    });
    h.state::<SuspensionRig>(&state(3, 1_400_000));
    assert_eq!(h.state_to_command.count, 2);
    assert_eq!(h.state_to_command.min_ns, 60_000);
    assert_eq!(h.state_to_command.max_ns, 70_000);
}

fn col(r: &Row, name: &str) -> f64 {
    let i = SuspensionRig::COLUMNS
        .iter()
        .position(|c| *c == name)
        .unwrap();
    r.values()[i]
}

fn joiner() -> Joiner<SuspensionRig> {
    Joiner::new(&SuspensionRig::load("suspension").unwrap())
}

#[test]
fn rows_come_out_in_order_once_complete() {
    let mut j = joiner();
    let mut out = vec![];
    for seq in [1u64, 0] {
        j.state(&SuspensionState {
            seq,
            t_sim_ns: seq * 200_000,
            gap_m: 0.006,
            ..Default::default()
        });
        j.measurement(&SuspensionMeasurement {
            seq,
            gap_m: 0.0061,
            ..Default::default()
        });
    }
    j.command(&SuspensionCommand {
        seq: 1,
        voltage_v: 25.0,
        ..Default::default()
    });
    j.flush(100, |r| out.push(r));
    assert!(out.is_empty(), "tick 0 is not complete yet");
    j.command(&SuspensionCommand {
        seq: 0,
        voltage_v: 24.0,
        ..Default::default()
    });
    j.flush(100, |r| out.push(r));
    assert_eq!(out.len(), 2);
    assert_eq!(col(&out[0], "command_v"), 24.0);
    assert_eq!(col(&out[1], "t_s"), 0.0002);
    assert_eq!(col(&out[1], "gap_meas_m"), 0.0061);
}

#[test]
fn parts_arriving_after_their_row_are_dropped() {
    let mut j = joiner();
    let mut out = vec![];
    j.state(&SuspensionState {
        seq: 0,
        ..Default::default()
    });
    j.measurement(&SuspensionMeasurement {
        seq: 0,
        ..Default::default()
    });
    j.command(&SuspensionCommand {
        seq: 0,
        ..Default::default()
    });
    j.flush(0, |r| out.push(r));
    j.command(&SuspensionCommand {
        seq: 0,
        voltage_v: 9.0,
        ..Default::default()
    });
    j.finish(|r| out.push(r));
    assert_eq!(out.len(), 1);
    assert_eq!(j.incomplete, 0);
}

#[test]
fn stale_incomplete_rows_are_emitted_with_nan() {
    let mut j = joiner();
    let mut out = vec![];
    j.state(&SuspensionState {
        seq: 0,
        ..Default::default()
    });
    for seq in 1..=5 {
        j.state(&SuspensionState {
            seq,
            ..Default::default()
        });
    }
    j.flush(3, |r| out.push(r));
    assert_eq!(out.len(), 3);
    assert!(col(&out[0], "command_v").is_nan());
    assert_eq!(j.incomplete, 3);
}

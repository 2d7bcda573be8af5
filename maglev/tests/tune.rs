//! The auto-tuning sequence of seed 001 on the push-pull rig, in lock-step:
//! identification, levitation, bias adjustment and PD tuning against the
//! model's own physics.

use maglev::rigs::pushpull::tune::{run_lockstep, Actuation, Report, Stage, Targets, TraceRow};
use maglev::rigs::pushpull::{Params, PushPullRig};
use std::f64::consts::PI;

fn rig() -> PushPullRig {
    PushPullRig::built_in().expect("built-in rig parses")
}

fn run(rig: &PushPullRig, targets: Targets) -> (Report, Vec<TraceRow>) {
    run_lockstep(rig, targets, 0.2)
}

fn stage_ok(r: &Report, s: Stage) -> bool {
    r.stages.iter().any(|o| o.stage == s && o.ok)
}

#[test]
fn relay_identifies_wn0_within_10_percent_for_three_masses() {
    for mass in [1.0, 2.0, 0.5] {
        let mut r = rig();
        r.rotor.mass_kg = mass;
        let model_hz = r.params().wn0() / (2.0 * PI);
        let (report, rows) = run(&r, Targets::PAPER);
        let id = report
            .identified_wn0_hz
            .unwrap_or_else(|| panic!("mass {mass}: no identification: {:?}", report.failure));
        let err = id / model_hz - 1.0;
        assert!(
            err.abs() < 0.10,
            "mass {mass} kg: identified {id:.2} Hz, model {model_hz:.2} Hz ({:+.1} %)",
            err * 100.0
        );
        // The cycle is a real oscillation well inside the clearance, and the
        // rotor never touched down while the relay ran after settling.
        let amp = report.relay_amplitude_m.unwrap_or(0.0);
        assert!(
            amp > 5e-6 && amp < 0.9 * r.rotor.touchdown_m,
            "amplitude {amp}"
        );
        let relay_start = report
            .stage_starts_s
            .iter()
            .find(|(s, _)| *s == Stage::Relay)
            .map(|(_, t)| *t)
            .unwrap_or(f64::NAN);
        let settled = relay_start + r.tuning.relay_settle_s;
        let touched = rows
            .iter()
            .filter(|row| row.stage == Stage::Relay && row.t_s > settled)
            .any(|row| row.in_contact);
        assert!(!touched, "mass {mass}: touched down during the relay");
        assert!(report.succeeded, "mass {mass}: {:?}", report.failure);
    }
}

#[test]
fn calibration_finds_the_sensors_offset_and_gain() {
    let r = rig();
    let (report, _) = run(&r, Targets::PAPER);
    let off = report.sensor_offset_m.expect("offset");
    let gain = report.sensor_gain.expect("gain");
    assert!((off - r.sensors.offset_m).abs() < 0.2e-6, "offset {off}");
    assert!((gain / r.sensors.gain - 1.0).abs() < 0.005, "gain {gain}");
}

#[test]
fn bias_adjustment_removes_the_mismatch_offset_eq_15_predicts() {
    let mut r = rig();
    let beta = 0.05;
    r.rotor.mismatch_beta = beta;
    let (report, rows) = run(&r, Targets::PAPER);
    assert!(stage_ok(&report, Stage::Levitation), "{:?}", report.failure);
    let before = report.offset_before_m.expect("offset before");
    let after = report.offset_after_m.expect("offset after");
    // Eq. (15) with the levitation gain, in metres.
    let predicted =
        Params::predicted_offset_star(beta, r.tuning.levitation_kp_star) * r.rotor.nominal_gap_m;
    assert!(
        (before / predicted - 1.0).abs() < 0.1,
        "offset {before:.3e} m, eq. 15 predicts {predicted:.3e} m"
    );
    assert!(
        after.abs() <= 0.1 * before.abs(),
        "offset {before:.3e} -> {after:.3e}"
    );
    // The offset measured from the true position agrees (the sensor was
    // calibrated, not trusted).
    let t_end = report
        .stage_starts_s
        .iter()
        .find(|(s, _)| *s == Stage::PdTuning)
        .map(|(_, t)| *t)
        .unwrap_or(0.0);
    let tail: Vec<f64> = rows
        .iter()
        .filter(|x| x.t_s > t_end - 0.05 && x.t_s <= t_end)
        .map(|x| x.x_m)
        .collect();
    let true_after = tail.iter().sum::<f64>() / tail.len() as f64;
    assert!(
        true_after.abs() <= 0.1 * before.abs(),
        "true offset after {true_after:.3e}"
    );
    // With the rotor centred and no control current, magnet p's bias must
    // balance the weaker magnet n: Ibp = Ib sqrt(1 - beta).
    let ib = r.rotor.bias_current_a;
    let bias_after = report.bias_after_a.expect("bias after");
    assert_eq!(report.bias_before_a, Some(ib));
    let expected = ib * (1.0 - beta).sqrt();
    assert!(
        (bias_after / expected - 1.0).abs() < 0.005,
        "bias {bias_after} vs {expected}"
    );
}

/// zeta and wn* of the tuned loop, measured independently of the tuner's
/// fit: a fresh noise-free rig levitated with the tuned gains, a reference
/// step, zeta from the true position's overshoot and wn from its peak time,
/// in the tuner's normalisation (t0 of the identified wn0).
fn independent_response(r: &PushPullRig, report: &Report) -> (f64, f64) {
    use maglev::rigs::pushpull::{
        DisplacementSensor, PdController, PushPullSim, SensorCalibration,
    };
    let mut r = r.clone();
    r.sensors.noise_m = 0.0;
    let t0 = 1.0 / (2.0 * PI * report.identified_wn0_hz.unwrap_or(f64::NAN));
    let cal = SensorCalibration {
        offset_m: report.sensor_offset_m.unwrap_or(f64::NAN),
        gain: report.sensor_gain.unwrap_or(f64::NAN),
    };
    let mut pd = PdController::new(
        &r.params(),
        t0,
        report.kp_star.unwrap_or(f64::NAN),
        report.kd_star.unwrap_or(f64::NAN),
        cal,
        r.sensors.rate_hz,
        r.controller.derivative_filter_hz,
    );
    pd.bias_p = report.bias_after_a.unwrap_or(f64::NAN);
    let mut plant = PushPullSim::new(&r);
    let mut sensor = DisplacementSensor::new(&r);
    let step = r.tuning.step_m;
    let ticks = (0.6 * r.sensors.rate_hz) as usize;
    let start = ticks / 2;
    let mut xs = Vec::new();
    for k in 0..ticks {
        let reference = if k >= start { step } else { 0.0 };
        let o = pd.step(sensor.read(plant.x()), reference);
        plant.advance();
        plant.command(o.ip, o.in_);
        if k >= start {
            xs.push(plant.x());
        }
    }
    let x0 = xs[0];
    let fin = xs[xs.len() - 100..].iter().sum::<f64>() / 100.0;
    let (kpk, peak) = xs.iter().enumerate().fold(
        (0, f64::MIN),
        |a, (k, x)| if *x > a.1 { (k, *x) } else { a },
    );
    let os = (peak - fin) / (fin - x0);
    let l = os.ln();
    let zeta = -l / (PI * PI + l * l).sqrt();
    let tp = (kpk as f64 + 1.0) / r.sensors.rate_hz;
    let wn = PI / (tp * (1.0 - zeta * zeta).sqrt());
    (zeta, wn * t0)
}

#[test]
fn pd_tuning_meets_two_reference_models() {
    for targets in [
        Targets::PAPER,
        Targets {
            zeta: 0.7,
            wn_star: 1.5,
        },
    ] {
        let r = rig();
        let (report, _) = run(&r, targets);
        assert!(report.succeeded, "{targets:?}: {:?}", report.failure);
        let zeta = report.measured_zeta.expect("zeta");
        let wn = report.measured_wn_star.expect("wn*");
        assert!(
            (zeta / targets.zeta - 1.0).abs() < 0.1,
            "{targets:?}: zeta {zeta}"
        );
        assert!(
            (wn / targets.wn_star - 1.0).abs() < 0.1,
            "{targets:?}: wn* {wn}"
        );
        let (iz, iw) = independent_response(&r, &report);
        assert!(
            (iz / targets.zeta - 1.0).abs() < 0.1,
            "{targets:?}: overshoot zeta {iz}"
        );
        assert!(
            (iw / targets.wn_star - 1.0).abs() < 0.1,
            "{targets:?}: peak-time wn* {iw}"
        );
        // More than one response: the rule actually moved the gains.
        assert!(report.iterations.len() >= 2);
        assert_eq!(report.stages.len(), 5);
        assert!(report.stages.iter().all(|s| s.ok && s.duration_s > 0.0));
    }
}

#[test]
fn a_relay_cycle_reaching_the_touchdown_bearings_fails_stage_b_safely() {
    let mut r = rig();
    // Four times the hysteresis: the cycle grows about sixteen-fold.
    r.tuning.relay_hysteresis_m = 6e-5;
    let (report, rows) = run(&r, Targets::PAPER);
    assert!(!report.succeeded);
    let failure = report.failure.clone().unwrap_or_default();
    assert!(
        failure.contains("(b) relay") && failure.contains("touch-down"),
        "{failure}"
    );
    let last = report.stages.last().expect("stages");
    assert_eq!(last.stage, Stage::Relay);
    assert!(!last.ok);
    // No gains were ever put to use, and the coils end off (on this
    // horizontal axis no weight pulls the rotor onto a bearing: it coasts
    // inside the clearance until it meets one).
    assert!(report.kp_star.is_none() && report.identified_wn0_hz.is_none());
    assert!(rows.iter().all(|row| row.stage != Stage::Levitation));
    let end = rows.last().expect("rows");
    assert!(end.ip_a.abs() < 1e-3 && end.in_a.abs() < 1e-3, "{end:?}");
    assert!(rows.iter().all(|row| row.x_m.abs() <= r.rotor.touchdown_m));
}

#[test]
fn a_dead_sensor_fails_calibration_with_the_coils_off() {
    let mut r = rig();
    r.sensors.gain = 1e-3; // reads almost nothing
    let mut t = maglev::rigs::pushpull::tune::Tuner::new(&r, Targets::PAPER);
    let mut last = None;
    for _ in 0..(0.5 * r.sensors.rate_hz) as usize {
        last = Some(t.step(1e-9).actuation);
    }
    assert_eq!(last, Some(Actuation::Safe));
    let f = t.report.failure.clone().unwrap_or_default();
    assert!(
        f.contains("(a) sensor calibration") && f.contains("wiring"),
        "{f}"
    );
}

#[test]
fn targets_outside_the_sensible_range_are_refused() {
    assert!(Targets {
        zeta: 0.0,
        wn_star: 1.0
    }
    .validate()
    .is_err());
    assert!(Targets {
        zeta: 0.5,
        wn_star: f64::NAN
    }
    .validate()
    .is_err());
    assert!(Targets {
        zeta: 0.5,
        wn_star: 9.0
    }
    .validate()
    .is_err());
    assert!(Targets::PAPER.validate().is_ok());
}

/// Host stalls in real time, reproduced in lock-step: the controller side
/// misses `ticks` deadlines while the plant runs on with the last command.
fn run_stalled(stalls: &[maglev::rigs::pushpull::tune::Stall]) -> (Report, Vec<TraceRow>) {
    maglev::rigs::pushpull::tune::run_lockstep_stalled(
        &rig(),
        Targets::PAPER,
        0.2,
        stalls,
        &mut |_| {},
    )
}

fn relay_start(r: &Report) -> f64 {
    r.stage_starts_s
        .iter()
        .find(|(s, _)| *s == Stage::Relay)
        .map(|(_, t)| *t)
        .unwrap_or(f64::NAN)
}

#[test]
fn a_host_stall_in_the_relay_cycle_is_measured_again_not_failed_or_used() {
    use maglev::rigs::pushpull::tune::Stall;
    let r = rig();
    let (clean, _) = run(&r, Targets::PAPER);
    let model_hz = r.params().wn0() / (2.0 * PI);
    // 6 ms without the controller, 0.1 s into the measuring window.
    let at = relay_start(&clean) + r.tuning.relay_settle_s + 0.1;
    let stall = Stall {
        at_s: at,
        ticks: 30,
    };
    let (report, rows) = run_stalled(&[stall]);
    assert!(report.succeeded, "{:?}", report.failure);
    let relay = report
        .stages
        .iter()
        .find(|o| o.stage == Stage::Relay)
        .expect("relay stage");
    assert!(
        relay.message.contains("measured again after 1 host stall"),
        "{}",
        relay.message
    );
    // It measured again from the stall: longer by the time it had run.
    let clean_relay = clean
        .stages
        .iter()
        .find(|o| o.stage == Stage::Relay)
        .expect("relay stage");
    assert!(
        relay.duration_s > clean_relay.duration_s + 0.09,
        "{} vs {}",
        relay.duration_s,
        clean_relay.duration_s
    );
    let id = report.identified_wn0_hz.expect("identified");
    assert!((id / model_hz - 1.0).abs() < 0.10, "{id} Hz");
    // The stall did disturb the cycle: the rotor moved more right after it
    // than anywhere in the clean run's measuring window.
    let peak_after = rows
        .iter()
        .filter(|row| row.t_s > at && row.t_s < at + 0.05)
        .map(|row| row.x_m.abs())
        .fold(0.0, f64::max);
    let clean_amp = clean.relay_amplitude_m.unwrap_or(f64::NAN);
    assert!(peak_after > 1.5 * clean_amp, "{peak_after} vs {clean_amp}");
}

#[test]
fn relay_cycles_stalled_again_and_again_fail_stage_b_with_the_coils_off() {
    use maglev::rigs::pushpull::tune::{Stall, RELAY_REMEASURES};
    let r = rig();
    let (clean, _) = run(&r, Targets::PAPER);
    let first = relay_start(&clean) + r.tuning.relay_settle_s + 0.1;
    let stalls: Vec<Stall> = (0..=RELAY_REMEASURES)
        .map(|i| Stall {
            at_s: first + 0.2 * i as f64,
            ticks: 30,
        })
        .collect();
    let (report, rows) = run_stalled(&stalls);
    assert!(!report.succeeded);
    let failure = report.failure.clone().unwrap_or_default();
    assert!(
        failure.contains("(b) relay")
            && failure.contains("host stalls disturbed the relay cycle 3 times"),
        "{failure}"
    );
    assert!(report.identified_wn0_hz.is_none());
    let end = rows.last().expect("rows");
    assert!(end.ip_a.abs() < 1e-3 && end.in_a.abs() < 1e-3, "{end:?}");
}

/// The whole lock-step tuning run, report and trace, to the last bit, as
/// it was before the loops moved into one runtime: a change that alters
/// one bit fails here (update the digest only for a change meant to alter
/// the physics or the tuner, and say why in its commit).
#[test]
fn lockstep_tuning_is_unchanged_to_the_bit() {
    use sha2::{Digest, Sha256};
    let (report, rows) = run(&rig(), Targets::PAPER);
    let mut h = Sha256::new();
    h.update(format!("{report:?}").as_bytes());
    for r in &rows {
        for v in [r.t_s, r.x_m, r.x_meas_m, r.reference_m, r.ip_a, r.in_a] {
            h.update(v.to_bits().to_le_bytes());
        }
        h.update(format!("{:?}{}", r.stage, r.in_contact).as_bytes());
    }
    assert_eq!(hex::encode(h.finalize()), TUNE_SHA256);
}

const TUNE_SHA256: &str = "71afd7041adf4d08ddcf96955a2a97ad151816025772f7adb7326e7bff56715f";

//! `supervisor tune` and `supervisor design --rig pushpull` as a user runs
//! them: the JSON they promise, a clean failure of stage (b), refusals.

use maglev_tests::{scratch, supervisor};

fn json_of(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).expect("json written");
    serde_json::from_str(&text).expect("json parses")
}

#[test]
fn tune_writes_the_promised_json_and_a_plot() {
    let _beside = maglev_tests::beside();
    let dir = scratch("tune-json");
    let (json, png) = (dir.join("tune.json"), dir.join("tune.png"));
    let out = supervisor(&[
        "tune",
        "--rig",
        "pushpull",
        "--zeta",
        "0.7",
        "--wn-star",
        "1.5",
        "--json-out",
        json.to_str().expect("utf-8"),
        "--plot",
        png.to_str().expect("utf-8"),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // One progress line per stage, then the summary.
    for label in [
        "(a) sensor",
        "(b) relay",
        "(c) auto-levitation",
        "(d) bias",
        "(e) PD tuning",
    ] {
        assert!(stdout.contains(label), "{label} missing from\n{stdout}");
    }
    let v = json_of(&json);
    for key in [
        "identified_wn0_hz",
        "offset_before_m",
        "offset_after_m",
        "bias_before_a",
        "bias_after_a",
        "kp_star",
        "kd_star",
        "target_zeta",
        "target_wn_star",
        "measured_zeta",
        "measured_wn_star",
        "model_wn0_hz",
    ] {
        assert!(
            v[key].as_f64().is_some_and(f64::is_finite),
            "{key}: {}",
            v[key]
        );
    }
    assert_eq!(v["target_zeta"].as_f64(), Some(0.7));
    let zeta = v["measured_zeta"].as_f64().unwrap_or(0.0);
    assert!((zeta / 0.7 - 1.0).abs() < 0.1, "zeta {zeta}");
    let stages = v["stages"].as_array().expect("stages");
    assert_eq!(stages.len(), 5);
    for s in stages {
        assert_eq!(s["ok"], true, "{s}");
        assert!(s["duration_s"].as_f64().is_some_and(|d| d > 0.0), "{s}");
    }
    let bytes = std::fs::read(&png).expect("png written");
    assert_eq!(&bytes[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn design_reports_the_models_wn0() {
    let _beside = maglev_tests::beside();
    let out = supervisor(&["design", "--rig", "pushpull", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let hz = v["wn0_hz"].as_f64().unwrap_or(0.0);
    assert!((hz - 34.0).abs() < 0.05, "{hz}");
}

#[test]
fn a_relay_reaching_the_bearings_fails_stage_b_and_says_so() {
    let _beside = maglev_tests::beside();
    let dir = scratch("tune-fail");
    let rig = dir.join("wide-relay.toml");
    let text = maglev::rigs::pushpull::BUILT_IN_TEXT
        .replace("relay_hysteresis_m = 1.5e-5", "relay_hysteresis_m = 6e-5");
    assert_ne!(
        text,
        maglev::rigs::pushpull::BUILT_IN_TEXT,
        "the rig file changed its relay line"
    );
    std::fs::write(&rig, text).expect("rig written");
    let json = dir.join("fail.json");
    let out = tune_rig_file(&rig, &json);
    // A tune that did not succeed: the stack's failure, exit 3.
    assert_eq!(out.status.code(), Some(3));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("(b) relay") && stdout.contains("touch-down"),
        "{stdout}"
    );
    assert!(stdout.contains("coils are off"), "{stdout}");
    let v = json_of(&json);
    assert_eq!(v["succeeded"], false);
    assert!(
        v["kp_star"].is_null(),
        "no gains may come out of a failed run"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_rig_files_and_targets_are_refused_before_anything_runs() {
    let _beside = maglev_tests::beside();
    let dir = scratch("tune-bad");
    let rig = dir.join("typo.toml");
    let text =
        maglev::rigs::pushpull::BUILT_IN_TEXT.replace("[tuning]", "[tuning]\nrelay_curent_a = 0.2");
    std::fs::write(&rig, text).expect("rig written");
    let json = dir.join("never.json");
    let out = tune_rig_file(&rig, &json);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("relay_curent_a"), "{err}");
    assert!(!json.exists(), "a refused run writes nothing");
    let out = supervisor(&["tune", "--wn-star", "nan"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("wn*"));
    let out = supervisor(&["tune", "--rig", "suspension"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("is a suspension rig; tuning is for the pushpull rig"),
        "{err}"
    );
    // The push-pull axis's flags do not make another kind tunable.
    let out = supervisor(&["tune", "--rig", "bearing", "--zeta", "0.7"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("is a bearing rig; tuning is for"), "{err}");
    // `run` refuses the same rig file, and what the axis does not take.
    let rig_arg = rig.to_str().expect("utf-8");
    for (args, says) in [
        (
            vec!["run", "--rig", rig_arg, "--duration", "1"],
            "relay_curent_a",
        ),
        (
            vec!["run", "--rig", "pushpull", "--reference", "const:0mm"],
            "takes no reference",
        ),
    ] {
        maglev_tests::assert_refused(&args, says);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The sequence over the bus in real time: plant, sensor and the laws in
/// their own processes, the tuner in the supervisor. On these shared,
/// noisy machines a host stall can spoil a stage (the relay's cycle or a
/// step response); what must hold every time is that the run ends cleanly
/// (a failure names its stage and switches the coils off), calibration
/// succeeds, every stage that succeeded delivered what it promises, and
/// nothing is left behind.
#[test]
fn tune_runs_in_real_time_over_the_bus() {
    let _alone = maglev_tests::alone();
    let name = maglev_tests::unique_name("tune-rt");
    let dir = scratch("tune-rt");
    let json = dir.join("rt.json");
    let out = supervisor(&[
        "tune",
        "--clock",
        "realtime",
        "--name",
        &name,
        "--json-out",
        json.to_str().expect("utf-8"),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v = json_of(&json);
    assert_eq!(v["clock"], "realtime");
    let stages = v["stages"].as_array().expect("stages");
    assert!(!stages.is_empty(), "{stdout}\n{stderr}");
    assert_eq!(
        stages[0]["ok"], true,
        "calibration: {}\n{stderr}",
        stages[0]
    );
    let ok = |i: usize| stages.get(i).is_some_and(|s| s["ok"] == true);
    if ok(1) {
        let id = v["identified_wn0_hz"].as_f64().unwrap_or(0.0);
        assert!((id / 34.0 - 1.0).abs() < 0.1, "identified {id} Hz");
    }
    if ok(3) {
        let before = v["offset_before_m"].as_f64().unwrap_or(0.0).abs();
        let after = v["offset_after_m"].as_f64().unwrap_or(f64::NAN).abs();
        assert!(after <= 0.1 * before, "offset {before} -> {after}");
    }
    if out.status.success() {
        assert_eq!(v["succeeded"], true);
        assert!((0..5).all(ok));
        let zeta = v["measured_zeta"].as_f64().unwrap_or(0.0);
        let wn = v["measured_wn_star"].as_f64().unwrap_or(0.0);
        assert!(
            (zeta / 0.5 - 1.0).abs() < 0.1 && (wn - 1.0).abs() < 0.1,
            "{zeta} {wn}"
        );
    } else {
        assert_eq!(out.status.code(), Some(3), "{stderr}");
        assert_eq!(v["succeeded"], false);
        let failed = stages
            .iter()
            .find(|s| s["ok"] == false)
            .expect("a failed stage");
        let label = failed["stage"].as_str().unwrap_or("?");
        assert!(
            stdout.contains("FAILED") && stdout.contains("coils are off"),
            "{label}: {stdout}"
        );
    }
    maglev_tests::assert_nothing_left(&name);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `supervisor tune --rig RIG --json-out JSON` in lock-step.
fn tune_rig_file(rig: &std::path::Path, json: &std::path::Path) -> std::process::Output {
    supervisor(&[
        "tune",
        "--rig",
        rig.to_str().expect("utf-8"),
        "--json-out",
        json.to_str().expect("utf-8"),
    ])
}

/// `tune --out FILE` writes the gains it found; `run --rig pushpull
/// --gains FILE` runs them as four processes. Tuning measures the sensor's
/// calibration and the balancing bias that the design takes from the rig
/// file, and both laws hold the rotor centred.
#[test]
fn tuned_gains_run_as_processes_and_centre_the_rotor() {
    let _beside = maglev_tests::beside();
    let dir = scratch("tune-gains");
    let gains = dir.join("g.toml");
    let out = supervisor(&["tune", "--out", gains.to_str().expect("utf-8")]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&gains).expect("gains written");
    assert!(
        text.contains("name = \"pd\"") && text.contains("calibration_gain"),
        "{text}"
    );
    let settled_x = |tag: &str, extra: &[&str]| -> f64 {
        let csv = dir.join(format!("{tag}.csv"));
        let mut args = vec![
            "--rig",
            "pushpull",
            "--clock",
            "lockstep",
            "--duration",
            "1.5",
            "--record",
            csv.to_str().expect("utf-8"),
        ];
        args.extend_from_slice(extra);
        maglev_tests::run_ok(&maglev_tests::unique_name(tag), &args);
        let rec = maglev_tests::read_recording(&csv);
        let t = maglev_tests::column(&rec, "t_s");
        let x = maglev_tests::column(&rec, "x_m");
        let last: Vec<f64> = t
            .iter()
            .zip(x)
            .filter(|(t, _)| **t > 1.2)
            .map(|(_, x)| *x)
            .collect();
        last.iter().sum::<f64>() / last.len() as f64
    };
    let file = maglev::rigs::controller_file::parse(&text, "g.toml").expect("a controller file");
    let rig = maglev::rigs::pushpull::PushPullRig::built_in().expect("rig");
    let design = maglev::rigs::pushpull::Gains::of_rig(&rig);
    let law = file.law("pd").expect("a pd law");
    let found = |key: &str| law[key].as_float().expect(key);
    for (key, want) in [
        ("calibration_gain", design.calibration_gain),
        ("calibration_offset_m", design.calibration_offset_m),
        ("bias_p_a", design.bias_p_a),
    ] {
        let got = found(key);
        assert!(
            (got / want - 1.0).abs() < 5e-3,
            "tuning found {key} = {got}, the rig file's is {want}"
        );
    }
    let designed = settled_x("pgd", &[]);
    let tuned = settled_x("pgt", &["--gains", gains.to_str().expect("utf-8")]);
    assert!(designed.abs() < 2e-6, "the design leaves x at {designed} m");
    assert!(tuned.abs() < 2e-6, "tuned gains leave x at {tuned} m");
    // A gains file on another rig, or another rig's controller file on
    // this one: refused, saying what the file should be.
    let bearing_file = dir.join("k.toml");
    let out = supervisor(&[
        "design",
        "--rig",
        "bearing",
        "--out",
        bearing_file.to_str().expect("utf-8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let gains = gains.to_str().expect("utf-8");
    let bearing_file = bearing_file.to_str().expect("utf-8");
    for (args, says) in [
        (
            vec!["run", "--rig", "bearing", "--gains", gains],
            "rig.kind = \"pushpull\" is another kind of rig: this one is a bearing rig",
        ),
        (
            vec!["run", "--rig", "pushpull", "--controller", bearing_file],
            "rig.kind = \"bearing\" is another kind of rig: this one is a pushpull rig",
        ),
        (
            vec!["run", "--rig", "pushpull", "--gains", "/nonexistent/g.toml"],
            "/nonexistent/g.toml",
        ),
    ] {
        maglev_tests::assert_refused(&args, says);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run with no flags shows the axis at its best: from its start on the
/// touch-down bearing the rotor lifts and stays within 5 µm of centre, in
/// lock-step throughout and in real time for 95 % of the rows (a loaded
/// host may stall a process without SCHED_FIFO, which this suite does not
/// count on).
#[test]
fn the_default_run_centres_the_rotor_in_both_clocks() {
    let _alone = maglev_tests::alone();
    let dir = scratch("pushpull-default");
    for clock in ["lockstep", "realtime"] {
        let csv = dir.join(format!("{clock}.csv"));
        maglev_tests::run_ok(
            &maglev_tests::unique_name("ppd"),
            &[
                "--rig",
                "pushpull",
                "--clock",
                clock,
                "--duration",
                "5",
                "--record",
                csv.to_str().expect("utf-8"),
            ],
        );
        let rec = maglev_tests::read_recording(&csv);
        let x = maglev_tests::window(&rec, "x_m", 1.0, 5.0);
        assert!(x.len() > 15_000, "{clock}: {} rows from 1 s on", x.len());
        let mut abs: Vec<f64> = x.iter().map(|v| v.abs()).collect();
        abs.sort_by(f64::total_cmp);
        let share = if clock == "lockstep" { 1.0 } else { 0.95 };
        let at = abs[((abs.len() - 1) as f64 * share) as usize];
        assert!(
            at < 5e-6,
            "{clock}: {} % of |x| after 1 s within {at} m",
            share * 100.0
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

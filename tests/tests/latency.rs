//! `supervisor latency` end to end: the report's shape and files, a load it
//! starts and stops itself, and `--rt strict` refusing when the system
//! refuses. Timing values are never asserted: only that they were measured.

use maglev_tests::{assert_nothing_left, bin_dir, scratch, unique_name};
use std::process::Command;

fn latency(name: &str, extra: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    // One measurement at a time: each one loads both cores with its stack
    // and its baselines, and `--load cpu` would slow the others down to
    // failure.
    let _one = maglev_tests::alone();
    let mut cmd = Command::new(bin_dir().join("supervisor"));
    cmd.args(["latency", "--name", name, "--duration", "1"])
        .args(extra);
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("start supervisor")
}

/// The pids of every stress-ng process on the machine (another load may
/// run beside the suite: only the report's own must be gone after it).
fn stress_ng_pids() -> Vec<String> {
    std::fs::read_dir("/proc")
        .expect("/proc")
        .flatten()
        .filter(|e| {
            std::fs::read(e.path().join("cmdline")).is_ok_and(|c| c.starts_with(b"stress-ng"))
        })
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect()
}

#[test]
fn report_json_histogram_and_plot() {
    let name = unique_name("lat");
    let dir = scratch("lat");
    let (json, hist, png) = (dir.join("r.json"), dir.join("r.hist"), dir.join("r.png"));
    let out = latency(
        &name,
        &[
            "--json-out",
            json.to_str().unwrap(),
            "--histogram",
            hist.to_str().unwrap(),
            "--plot",
            png.to_str().unwrap(),
        ],
        &[],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let table = String::from_utf8_lossy(&out.stdout);
    for row in [
        "loops.plant.wakeup",
        "loops.sensor.wakeup",
        "loops.control.wakeup",
        "hops.sensor_to_actuator",
        "baseline.cyclictest",
        "baseline.iceoryx2_hop",
    ] {
        assert!(table.contains(row), "table lacks {row}:\n{table}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let stats = [
        &v["loops"]["plant"]["wakeup"],
        &v["loops"]["sensor"]["wakeup"],
        &v["loops"]["control"]["wakeup"],
        &v["loops"]["control"]["compute"],
        &v["hops"]["plant_to_sensor"],
        &v["hops"]["sensor_to_controller"],
        &v["hops"]["controller_compute"],
        &v["hops"]["controller_to_plant"],
        &v["hops"]["sensor_to_actuator"],
        &v["baseline"]["cyclictest"],
        &v["baseline"]["iceoryx2_hop"],
    ];
    for s in stats {
        for key in [
            "count", "min_us", "mean_us", "p50_us", "p99_us", "p999_us", "p9999_us", "max_us",
            "misses",
        ] {
            assert!(s.get(key).is_some(), "a statistic lacks {key}: {s}");
        }
        assert!(s["count"].as_u64().unwrap() > 0, "nothing measured: {s}");
    }
    assert_eq!(v["trigger"], "event");
    let h = std::fs::read_to_string(&hist).unwrap();
    assert!(
        h.contains("# Histogram")
            && h.contains("# Max Latencies:")
            && h.contains("# Histogram Overflows:")
    );
    let png_bytes = std::fs::read(&png).unwrap();
    assert_eq!(&png_bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_nothing_left(&name);
    assert_nothing_left(&format!("{name}-hop"));
}

#[test]
fn the_trigger_that_ran_is_reported() {
    for trigger in ["timer", "busy"] {
        let name = unique_name(&format!("lat-{trigger}"));
        let dir = scratch(&format!("lat-{trigger}"));
        let json = dir.join("r.json");
        let out = latency(
            &name,
            &["--trigger", trigger, "--json-out", json.to_str().unwrap()],
            &[],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(v["trigger"], trigger);
        assert!(v["loops"]["control"]["wakeup"]["count"].as_u64().unwrap() > 0);
        assert_nothing_left(&name);
    }
}

#[test]
fn a_cpu_load_is_started_and_stopped() {
    if Command::new("stress-ng").arg("--version").output().is_err() {
        panic!("stress-ng is not installed: .ci/run installs it (apt-get install stress-ng)");
    }
    let name = unique_name("lat-load");
    let before = stress_ng_pids();
    let out = latency(&name, &["--load", "cpu"], &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("baseline.cyclictest"));
    let left: Vec<String> = stress_ng_pids()
        .into_iter()
        .filter(|p| !before.contains(p))
        .collect();
    assert!(
        left.is_empty(),
        "stress-ng still runs after the report: {left:?}"
    );
    assert_nothing_left(&name);
}

#[test]
fn strict_rt_refuses_to_start_when_the_system_refuses() {
    let name = unique_name("lat-strict");
    let out = latency(&name, &["--rt", "strict"], &[("MAGLEV_RT_DENY", "fifo")]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("SCHED_FIFO"),
        "the refusal is not named: {err}"
    );
    assert!(err.contains("while starting"), "{err}");
    assert_nothing_left(&name);
    // warn: says what it could not set, and measures anyway.
    let name = unique_name("lat-warn");
    let out = latency(&name, &["--rt", "warn"], &[("MAGLEV_RT_DENY", "fifo")]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("real-time setup: cannot set SCHED_FIFO"),
        "{err}"
    );
    assert_nothing_left(&name);
}

/// The bearing (`--rig bearing --controller K`): its loops, its own two
/// hops from the samples, both baselines at its 5 kHz control rate, and no
/// chopper budget (its amplifiers follow each command).
#[test]
fn the_bearing_is_measured_against_the_same_baselines() {
    let name = unique_name("latb");
    let dir = scratch("latb");
    let (k, json) = (dir.join("k.toml"), dir.join("b.json"));
    let d = Command::new(bin_dir().join("supervisor"))
        .args(["design", "--rig", "bearing", "--out", k.to_str().unwrap()])
        .output()
        .expect("design");
    assert!(d.status.success(), "{}", String::from_utf8_lossy(&d.stderr));
    let out = latency(
        &name,
        &[
            "--rig",
            "bearing",
            "--controller",
            k.to_str().unwrap(),
            "--json-out",
            json.to_str().unwrap(),
        ],
        &[],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for (s, baseline) in [
        (&v["loops"]["plant"]["wakeup"], "cyclictest"),
        (&v["loops"]["sensor"]["wakeup"], "iceoryx2_hop"),
        (&v["loops"]["control"]["wakeup"], "iceoryx2_hop"),
        (&v["hops"]["state_to_command"], "iceoryx2_hop"),
        (&v["hops"]["measurement_to_command"], "iceoryx2_hop"),
    ] {
        assert!(
            s["count"].as_u64().unwrap_or(0) > 0,
            "nothing measured: {s}"
        );
        assert_eq!(s["baseline"], baseline, "{s}");
        assert!(s["p50_ratio"].is_number(), "{s}");
    }
    assert_eq!(v["budgets_us"]["sensor_period"], 200.0);
    assert!(v["budgets_us"]["chopper_period"].is_null());
    assert_eq!(v["run"]["rig"], "bearing");
    assert!(String::from_utf8_lossy(&out.stdout).contains("budgets: sensor period 200 µs;"));
    assert_nothing_left(&name);
    assert_nothing_left(&format!("{name}-hop"));
    // A controller file that is not there: refused, naming it, before
    // anything runs (without one the bearing runs K_LSDP).
    let out = latency(
        &unique_name("latc"),
        &["--rig", "bearing", "--controller", "/nonexistent/k.toml"],
        &[],
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/k.toml"));
    let _ = std::fs::remove_dir_all(&dir);
}

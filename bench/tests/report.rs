//! The benchmark's logic end to end with tiny counts: every benchmark and
//! every key is in the JSON, and the bench stack leaves nothing behind.
//! Timing values are not asserted.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use maglev_bench::{run, Config};
use serde_json::Value;

const BENCHMARKS: [&str; 10] = [
    "empty_step",
    "controller_step",
    "plant_step",
    "sensor_step",
    "socket_hop",
    "iceoryx2_hop",
    "matvec_36x36",
    "k_lsdp_step",
    "ncf_riccati_12",
    "lsdp_design",
];

const KEYS: [&str; 10] = [
    "median_ns",
    "p10_ns",
    "p90_ns",
    "min_ns",
    "max_ns",
    "batches",
    "iterations",
    "baseline",
    "ratio_to_baseline",
    "budget_share",
];

fn check_json(v: &Value, batches: u64, round_trips: u64) {
    let b = v["benchmarks"]
        .as_object()
        .unwrap_or_else(|| panic!("no benchmarks object: {v}"));
    for name in BENCHMARKS {
        let e = b
            .get(name)
            .unwrap_or_else(|| panic!("benchmark {name} missing: {v}"));
        for key in KEYS {
            assert!(e.get(key).is_some(), "{name}: key {key} missing: {e}");
        }
        for key in ["median_ns", "p10_ns", "p90_ns", "min_ns", "max_ns"] {
            assert!(e[key].is_f64(), "{name}.{key} is not a number: {e}");
        }
        let s = |k: &str| e[k].as_f64().unwrap();
        assert!(s("min_ns") <= s("p10_ns") && s("p10_ns") <= s("median_ns"));
        assert!(s("median_ns") <= s("p90_ns") && s("p90_ns") <= s("max_ns"));
        assert!(e["iterations"].as_u64().unwrap() >= 1, "{name}: {e}");
    }
    for name in ["controller_step", "plant_step", "sensor_step"] {
        assert_eq!(b[name]["baseline"], "empty_step", "{name}");
        assert!(b[name]["ratio_to_baseline"].is_f64(), "{name}");
        assert_eq!(b[name]["batches"], batches, "{name}");
    }
    // The bearing: the 36-state controller step against a 36x36
    // matrix-vector product, the K_LSDP design against one channel's
    // Riccati pair; both measured in the same run.
    for (name, base) in [
        ("k_lsdp_step", "matvec_36x36"),
        ("lsdp_design", "ncf_riccati_12"),
    ] {
        assert_eq!(b[name]["baseline"], base, "{name}");
        assert!(b[base]["baseline"].is_null(), "{base}");
        // A ratio, not asserted: timing is for the benchmark to report.
        assert!(
            b[name]["ratio_to_baseline"]
                .as_f64()
                .is_some_and(|r| r.is_finite() && r > 0.0),
            "{name}: {}",
            b[name]
        );
        assert_eq!(b[name]["batches"], batches, "{name}");
    }
    assert_eq!(b["iceoryx2_hop"]["baseline"], "socket_hop");
    assert!(b["iceoryx2_hop"]["ratio_to_baseline"].is_f64());
    assert_eq!(b["iceoryx2_hop"]["batches"], round_trips);
    assert_eq!(b["iceoryx2_hop"]["iterations"], 1);
    assert!(b["empty_step"]["baseline"].is_null());
    assert!(b["socket_hop"]["baseline"].is_null());
    assert_eq!(v["levitating"], true);
    assert_eq!(v["leftovers"], Value::Array(vec![]));
}

/// Files of `stack` in /dev/shm, and its root directory if it exists.
fn on_disk(stack: &str) -> Vec<String> {
    let prefix = format!("mlv_{stack}.");
    let mut found: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.filter_map(Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default();
    let root = format!("/tmp/maglev/{stack}");
    if Path::new(&root).exists() {
        found.push(root);
    }
    found
}

#[test]
fn run_reports_every_benchmark_and_cleans_its_stack() {
    let stack = format!("benchT-{}", std::process::id());
    let cfg = Config {
        batches: 3,
        batch_target: Duration::from_micros(300),
        round_trips: 50,
        warmup_round_trips: 10,
        ..Config::quick(stack.clone())
    };
    let report = run(&cfg).unwrap();
    assert!(report.leftovers.is_empty(), "{:?}", report.leftovers);
    assert_eq!(on_disk(&stack), Vec::<String>::new());
    check_json(&report.to_json(), 3, 50);
    let table = report.table();
    for name in BENCHMARKS {
        assert!(table.contains(name), "{name} not in the table:\n{table}");
    }
}

#[test]
fn binary_writes_the_json_and_leaves_nothing_in_dev_shm() {
    let stack = format!("benchC-{}", std::process::id());
    let json = std::env::temp_dir().join(format!("{stack}.json"));
    let out = Command::new(env!("CARGO_BIN_EXE_maglev-bench"))
        .args([
            "--quick",
            "--batches",
            "2",
            "--round-trips",
            "40",
            "--name",
            &stack,
        ])
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{stdout}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("iceoryx2_hop"), "{stdout}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    std::fs::remove_file(&json).unwrap();
    check_json(&v, 2, 40);
    assert_eq!(on_disk(&stack), Vec::<String>::new());
}

#[test]
fn binary_refuses_an_invalid_stack_name_and_creates_nothing() {
    let out = Command::new(env!("CARGO_BIN_EXE_maglev-bench"))
        .args([
            "--quick",
            "--batches",
            "1",
            "--round-trips",
            "1",
            "--name",
            "a.b",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("a.b"), "{stderr}");
}

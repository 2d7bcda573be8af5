//! The load the bearing carries, as `supervisor sweep` measures it: a
//! constant step from 0.5 s at one end, 0 to 150 N in 10 N steps, at 0,
//! 10000 and 20000 rpm, 2.5 s of the sim clock each, for `K_LSDP` and the
//! three Hadamard designs (`design --method hadamard --alpha A --out`),
//! each behind the stack's touch-down guard with its lift limit raised
//! out of the way. Per row: the largest step held without a touch-down
//! (with every smaller one), and the largest from which the rotor is
//! lifted again and held (the sweep's `stable`: settled, off the stops at
//! the end). docs/results.md has the table.

use maglev_tests::{scratch, supervisor_ok};
use std::path::{Path, PathBuf};

/// (controller, end, rpm) → (held without touch-down, lifted again), N.
type Table = Vec<(String, &'static str, f64, f64, f64)>;

/// What docs/results.md says, row for row.
const EXPECTED: &[(&str, &str, f64, f64, f64)] = &[
    ("K_LSDP", "left", 0.0, 40.0, 60.0),
    ("K_LSDP", "left", 10000.0, 40.0, 60.0),
    ("K_LSDP", "left", 20000.0, 40.0, 60.0),
    ("K_LSDP", "right", 0.0, 40.0, 60.0),
    ("K_LSDP", "right", 10000.0, 40.0, 60.0),
    ("K_LSDP", "right", 20000.0, 40.0, 60.0),
    ("Hadamard α = 0", "left", 0.0, 40.0, 70.0),
    ("Hadamard α = 0", "left", 10000.0, 40.0, 70.0),
    ("Hadamard α = 0", "left", 20000.0, 40.0, 70.0),
    ("Hadamard α = 0", "right", 0.0, 40.0, 70.0),
    ("Hadamard α = 0", "right", 10000.0, 40.0, 70.0),
    ("Hadamard α = 0", "right", 20000.0, 40.0, 70.0),
    ("Hadamard α = 10", "left", 0.0, 40.0, 60.0),
    ("Hadamard α = 10", "left", 10000.0, 40.0, 70.0),
    ("Hadamard α = 10", "left", 20000.0, 40.0, 60.0),
    ("Hadamard α = 10", "right", 0.0, 40.0, 60.0),
    ("Hadamard α = 10", "right", 10000.0, 40.0, 70.0),
    ("Hadamard α = 10", "right", 20000.0, 40.0, 60.0),
    ("Hadamard α = 100", "left", 0.0, 40.0, 60.0),
    ("Hadamard α = 100", "left", 10000.0, 40.0, 60.0),
    ("Hadamard α = 100", "left", 20000.0, 40.0, 60.0),
    ("Hadamard α = 100", "right", 0.0, 40.0, 60.0),
    ("Hadamard α = 100", "right", 10000.0, 40.0, 60.0),
    ("Hadamard α = 100", "right", 20000.0, 40.0, 60.0),
];

fn sweep(rig: &Path, controller: Option<&Path>) -> serde_json::Value {
    let mut args = vec![
        "sweep",
        "--rig",
        rig.to_str().expect("utf-8"),
        "--set",
        "disturbance.0.down_n=0..150x16",
        "--set",
        "spin.rpm=0,10000,20000",
        // What the controller itself lifts: the guard's limit out of
        // the way (its default, 65 N, would cap every row at 60 N).
        "--set",
        "touchdown.lift_limit_n=1000",
        "--duration",
        "2.5",
        "--json",
    ];
    if let Some(k) = controller {
        args.extend_from_slice(&["--controller", k.to_str().expect("utf-8")]);
    }
    let out = supervisor_ok(&args);
    serde_json::from_slice(&out.stdout).expect("the sweep's JSON")
}

/// For each spin: the largest step held without a touch-down, and the
/// largest lifted again, each with every smaller step doing as well.
fn limits(v: &serde_json::Value) -> Vec<(f64, f64, f64)> {
    let cases = v["cases"].as_array().expect("cases");
    [0.0, 10000.0, 20000.0]
        .iter()
        .map(|&rpm| {
            let mut row: Vec<(f64, u64, bool)> = cases
                .iter()
                .filter(|c| c["values"]["spin.rpm"].as_f64() == Some(rpm))
                .map(|c| {
                    assert!(c["error"].is_null(), "{c}");
                    (
                        c["values"]["disturbance.0.down_n"].as_f64().expect("step"),
                        c["score"]["touchdowns"].as_u64().expect("touchdowns"),
                        c["score"]["stable"].as_bool().expect("stable"),
                    )
                })
                .collect();
            row.sort_by(|a, b| a.0.total_cmp(&b.0));
            assert_eq!(row.len(), 16, "{rpm} rpm");
            let largest = |ok: &dyn Fn(&(f64, u64, bool)) -> bool| {
                row.iter()
                    .take_while(|c| ok(c))
                    .last()
                    .map_or(f64::NAN, |c| c.0)
            };
            (rpm, largest(&|c| c.1 == 0 && c.2), largest(&|c| c.2))
        })
        .collect()
}

#[test]
fn the_load_each_controller_carries_at_each_end_and_spin() {
    let dir = scratch("bearing-load");
    let left = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../rigs/bearing.toml"));
    let right = dir.join("bearing-right.toml");
    let text = std::fs::read_to_string(&left).expect("the built-in rig file");
    let swapped = text.replace("end = \"left\"", "end = \"right\"");
    assert_ne!(swapped, text);
    std::fs::write(&right, swapped).expect("right-end rig file");
    // The three Hadamard designs, at once (each takes seconds).
    let designs: Vec<(String, PathBuf)> = ["0", "10", "100"]
        .iter()
        .map(|a| (format!("Hadamard α = {a}"), dir.join(format!("kh{a}.toml"))))
        .collect();
    std::thread::scope(|s| {
        for ((_, path), alpha) in designs.iter().zip(["0", "10", "100"]) {
            s.spawn(move || {
                supervisor_ok(&[
                    "design",
                    "--rig",
                    "bearing",
                    "--method",
                    "hadamard",
                    "--alpha",
                    alpha,
                    "--out",
                    path.to_str().expect("utf-8"),
                ])
            });
        }
    });
    let mut table: Table = Vec::new();
    let controllers = std::iter::once(("K_LSDP".to_string(), None))
        .chain(designs.iter().map(|(n, p)| (n.clone(), Some(p.as_path()))));
    for (name, k) in controllers {
        for (end, rig) in [("left", &left), ("right", &right)] {
            for (rpm, held, lifted) in limits(&sweep(rig, k)) {
                table.push((name.clone(), end, rpm, held, lifted));
            }
        }
    }
    let mut text = String::from("| controller | end | rpm | held without touch-down | lifted again |\n| --- | --- | --- | --- | --- |\n");
    for (name, end, rpm, held, lifted) in &table {
        text.push_str(&format!(
            "| {name} | {end} | {rpm} | {held} N | {lifted} N |\n"
        ));
    }
    println!("{text}");
    let got: Vec<(&str, &str, f64, f64, f64)> = table
        .iter()
        .map(|(n, e, r, h, l)| (n.as_str(), *e, *r, *h, *l))
        .collect();
    assert_eq!(got, EXPECTED, "\n{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

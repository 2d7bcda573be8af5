//! The suspension rig (issue 2) as four real processes, in lock-step
//! unless a test says otherwise. Every test uses its own stack and checks
//! that the stack left nothing behind.

use maglev::analysis::step_metrics;
use maglev::rigs::suspension::model::Design;
use maglev::rigs::suspension::SuspensionRig;
use maglev_tests::{column, read_recording, run_ok, scratch, supervisor, unique_name};
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

/// The real-time test runs alone: the lock-step tests of this binary would
/// otherwise load both cores while its loops keep their deadlines.
static CORES: RwLock<()> = RwLock::new(());

fn sharing_cores() -> RwLockReadGuard<'static, ()> {
    CORES.read().unwrap_or_else(|e| e.into_inner())
}

fn owning_cores() -> RwLockWriteGuard<'static, ()> {
    CORES.write().unwrap_or_else(|e| e.into_inner())
}

fn design() -> Design {
    Design::from_rig(&SuspensionRig::load("suspension").expect("built-in rig"))
}

#[test]
fn design_json_reproduces_section_6_1() {
    let out = supervisor(&["design", "--rig", "suspension", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for (key, want) in [
        ("H", 0.853),
        ("a", 2.304),
        ("wn", 1.140),
        ("K0", 6.25),
        ("Kv0", 5.22),
        ("Ki0", 4.25),
        ("natural_frequency_rad_s", 35.3),
        // eq. (11') evaluated; the paper prints 2.74e4 and 433 (docs/rigs.md).
        ("K_v_per_m", 2.68e4),
        ("Kv_v_per_m_s", 424.0),
        ("Ki_v_per_a", 151.0),
    ] {
        let got = v[key]
            .as_f64()
            .unwrap_or_else(|| panic!("no key {key} in {v}"));
        assert!(
            ((got - want) / want).abs() <= 0.01,
            "{key}: {got} vs {want}"
        );
    }
}

#[test]
fn lifts_off_as_eq_24_predicts_and_settles_at_6_mm() {
    let _cores = sharing_cores();
    let name = unique_name("lift");
    let dir = scratch("lift");
    let csv = dir.join("run.csv");
    run_ok(
        &name,
        &[
            "--clock",
            "lockstep",
            "--duration",
            "1.5",
            "--reference",
            "const:6mm",
            "--record",
            csv.to_str().unwrap(),
        ],
    );
    let rec = read_recording(&csv);
    let (t, gap, vel) = (
        column(&rec, "t_s"),
        column(&rec, "gap_m"),
        column(&rec, "velocity_m_s"),
    );
    assert_eq!(t.len(), 7500);
    // Lift-off: the first sample where the mass moves up off its support.
    let lift = t
        .iter()
        .zip(vel)
        .find(|(_, v)| **v < 0.0)
        .map(|(t, _)| *t)
        .expect("the mass never lifted");
    let d = design();
    let predicted = d
        .lift_off_time0(0.012 / d.base.x0, 60.0 / d.base.e0)
        .unwrap()
        * d.base.t0;
    // The chopper applies its first command at the second period boundary
    // (no command exists at t = 0), and then switches with 2 ms granularity.
    let chopper = 0.002;
    assert!(
        lift >= predicted && lift <= predicted + 2.0 * chopper,
        "lift-off at {lift:.4} s, eq. (24) predicts {predicted:.4} s (+ one chopper period before the first command)"
    );
    // Settled at the reference: mean over the last 0.3 s within 20 µm, no wandering.
    let tail: Vec<f64> = t
        .iter()
        .zip(gap)
        .filter(|(t, _)| **t >= 1.2)
        .map(|(_, g)| *g)
        .collect();
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    let spread = tail.iter().fold(0.0f64, |m, g| m.max((g - mean).abs()));
    assert!((mean - 0.006).abs() < 20e-6, "settled at {mean}");
    assert!(spread < 10e-6, "still moving by {spread}");
}

#[test]
fn square_wave_steps_match_the_paper() {
    let _cores = sharing_cores();
    let name = unique_name("square");
    let dir = scratch("square");
    let csv = dir.join("run.csv");
    run_ok(
        &name,
        &[
            "--clock",
            "lockstep",
            "--duration",
            "4.5",
            "--reference",
            "square:6mm:0.75mm:1Hz",
            "--record",
            csv.to_str().unwrap(),
        ],
    );
    let rec = read_recording(&csv);
    let (t, gap) = (column(&rec, "t_s"), column(&rec, "gap_m"));
    // The first half period is the start-up; every step after it counts.
    for k in 2..9 {
        let ts = k as f64 * 0.5;
        let m = step_metrics(t, gap, ts, ts + 0.5).expect("step metrics");
        assert!(
            (0.04..=0.14).contains(&m.overshoot),
            "step at {ts} s: overshoot {:.1} % (paper: 7 % measured, 8 % linear theory)",
            m.overshoot * 100.0
        );
        assert!(
            (0.12..=0.25).contains(&m.settling_time),
            "step at {ts} s: 2 % settling {:.3} s (paper: 0.16 s measured, 0.18 s theory)",
            m.settling_time
        );
        assert!(
            (m.final_value - m.initial).abs() > 1.4e-3,
            "step at {ts} s moved only {:?}",
            m
        );
    }
}

#[test]
fn static_force_moves_the_equilibrium_as_eqs_30_31_predict() {
    let _cores = sharing_cores();
    let name = unique_name("force");
    let dir = scratch("force");
    let csv = dir.join("run.csv");
    run_ok(
        &name,
        &[
            "--clock",
            "lockstep",
            "--duration",
            "2.5",
            "--reference",
            "const:6mm",
            "--force",
            "step:0N:5N@1s",
            "--record",
            csv.to_str().unwrap(),
        ],
    );
    let rec = read_recording(&csv);
    let (t, gap) = (column(&rec, "t_s"), column(&rec, "gap_m"));
    let mean_between = |a: f64, b: f64| {
        let v: Vec<f64> = t
            .iter()
            .zip(gap)
            .filter(|(t, _)| **t >= a && **t < b)
            .map(|(_, g)| *g)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let d = design();
    let f0 = 5.0 / d.base.f0;
    let predicted = d.equilibrium_gap0(f0).expect("5 N can be held") * d.base.x0;
    let before = mean_between(0.7, 1.0);
    let after = mean_between(2.2, 2.5);
    assert!((before - 0.006).abs() < 20e-6, "before the force: {before}");
    let shift = after - before;
    let predicted_shift = predicted - 0.006;
    assert!(
        ((shift - predicted_shift) / predicted_shift).abs() < 0.03,
        "5 N moved the gap by {:.4} mm, eqs. (30)-(31) predict {:.4} mm",
        shift * 1e3,
        predicted_shift * 1e3
    );
}

#[test]
fn lockstep_runs_are_reproducible_and_equal_the_in_process_loop() {
    let _cores = sharing_cores();
    let dir = scratch("repro");
    let args = |csv: &std::path::Path, seed: &str| {
        vec![
            "--clock".to_string(),
            "lockstep".into(),
            "--duration".into(),
            "0.6".into(),
            "--reference".into(),
            "step:6mm:5.5mm@0.4s".into(),
            "--force".into(),
            "sine:0N:1N:3Hz".into(),
            "--seed".into(),
            seed.into(),
            "--record".into(),
            csv.to_str().unwrap().into(),
        ]
    };
    let mut files = vec![];
    for (n, seed) in ["7", "7", "8"].iter().enumerate() {
        let csv = dir.join(format!("run{n}.csv"));
        let a = args(&csv, seed);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        run_ok(&unique_name(&format!("repro{n}")), &a);
        files.push(std::fs::read(&csv).expect("recording"));
    }
    assert!(files[0].len() > 100_000);
    assert!(
        files[0] == files[1],
        "two lock-step runs with the same seed differ"
    );
    assert!(files[0] != files[2], "another seed gave the same recording");
    // The four processes reproduce the single-process loop bit for bit.
    use maglev::spec::{Dimension, Profile};
    let rig = SuspensionRig::load("suspension").unwrap();
    let (xr, f) = (
        Profile::parse("step:6mm:5.5mm@0.4s", Dimension::Length).unwrap(),
        Profile::parse("sine:0N:1N:3Hz", Dimension::Force).unwrap(),
    );
    let drive = |k: u64| maglev::rigs::Drive {
        tick: k,
        reference_m: xr.at(rig.tick_time(k)),
        force_n: f.at(rig.tick_time(k)),
        ..Default::default()
    };
    let rows = maglev::rigs::reference::run(&rig, &Default::default(), Some(7), drive, 3000)
        .expect("the reference loop");
    let mut text = maglev::record::header(<SuspensionRig as maglev::rigs::RigRecording>::COLUMNS);
    for r in &rows {
        maglev::record::write_csv(r, &mut text);
    }
    assert!(
        text.as_bytes() == files[0].as_slice(),
        "the processes and the in-process loop disagree"
    );
}

#[test]
fn two_seconds_in_real_time_levitate() {
    let _cores = owning_cores();
    let name = unique_name("rt");
    let dir = scratch("rt");
    let csv = dir.join("run.csv");
    run_ok(
        &name,
        &["--duration", "2", "--record", csv.to_str().unwrap()],
    );
    let rec = read_recording(&csv);
    let (t, gap) = (column(&rec, "t_s"), column(&rec, "gap_m"));
    assert!(t.len() > 5000, "only {} rows in 2 s at 5 kHz", t.len());
    // Levitating at the reference over the last 0.5 s, between the stops.
    // Host stalls freeze the plant (no rows then), so count rows by time.
    let tail: Vec<f64> = t
        .iter()
        .zip(gap)
        .filter(|(t, _)| **t >= 1.5)
        .map(|(_, g)| *g)
        .collect();
    assert!(
        tail.len() > 1000,
        "only {} rows in the last 0.5 s",
        tail.len()
    );
    assert!(
        tail.iter().all(|g| *g < 0.0115 && *g > 0.001),
        "the mass touched a stop in the last 0.5 s"
    );
    // At the reference, judged on the rows that no host stall reached:
    // a stall of the whole host (rows missing) or one that tripped the
    // plant's 2 ms watchdog (the coils off) drops the mass, which is the
    // rig's answer to it, and the controller takes some 0.3 s to bring
    // it back. Beside CPU hogs on these virtual machines the host froze
    // for 2-4 ms every 30-50 ms, leaving no row unreached: then the
    // test says so and judges only the stops above.
    let safe = column(&rec, "amp_safe");
    let stalls: Vec<f64> = (1..t.len())
        .filter(|&i| t[i] - t[i - 1] > 1.5e-3 || safe[i] != 0.0)
        .map(|i| t[i])
        .collect();
    let unreached: Vec<f64> = t
        .iter()
        .zip(gap)
        .filter(|(t, _)| **t >= 1.5 && !stalls.iter().any(|s| **t >= *s && **t < s + 0.3))
        .map(|(_, g)| *g)
        .collect();
    if unreached.len() < 500 {
        eprintln!(
            "the hold is not judged: {} host stalls in 2 s left {} rows of the last 0.5 s \
             unreached",
            stalls.len(),
            unreached.len()
        );
        return;
    }
    let mean = unreached.iter().sum::<f64>() / unreached.len() as f64;
    assert!(
        (mean - 0.006).abs() < 0.3e-3,
        "real-time run ended at {mean} m ({} rows no stall reached, {} stalls)",
        unreached.len(),
        stalls.len()
    );
}

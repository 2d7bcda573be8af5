//! `supervisor design --rig bearing` as a user runs it: the numbers of the
//! thesis's appendix B in its JSON, the controller file of `--out` (which
//! the loader a controller process uses accepts), and refusals of bad
//! arguments with nothing written.

use maglev::rigs::bearing::controller_file;
use maglev_tests::{scratch, supervisor, supervisor_ok};
use serde_json::Value;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn design_json(args: &[&str]) -> Value {
    let mut all = vec!["design", "--rig", "bearing", "--json"];
    all.extend_from_slice(args);
    let out = supervisor_ok(&all);
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "not one JSON object ({e}):\n{}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number: {}", v[key]))
}

#[test]
fn design_json_has_the_numbers_of_appendix_b() {
    let v = design_json(&[]);
    // Thesis (B.3), (B.7), (B.9), issue 6: within 0.5 %.
    for (key, want) in [
        ("eps_max_vertical", 0.1483),
        ("eps_max_horizontal", 0.2374),
        ("gamma_min_vertical", 6.743),
        ("gamma_min_horizontal", 4.212),
        ("margin", 0.1414),
    ] {
        let got = num(&v, key);
        assert!(rel(got, want) < 0.005, "{key} = {got}, thesis {want}");
    }
    assert_eq!(num(&v, "gamma_vertical"), 7.0796);
    assert_eq!(num(&v, "gamma_horizontal"), 4.4222);
    assert_eq!(v["spin_rpm"], 0.0);
    assert_eq!(v["controller_order"], 36);
    let poles = v["controller_poles"].as_array().expect("controller_poles");
    assert_eq!(poles.len(), 36);
    for p in poles {
        let pair = p.as_array().expect("[re, im]");
        assert_eq!(pair.len(), 2, "{p}");
        let (re, im) = (pair[0].as_f64().unwrap(), pair[1].as_f64().unwrap());
        assert!(re < 0.0 && im.is_finite(), "{p}");
    }
    // Table B.1's fastest pole, -8.3003e3, and its complex pairs.
    assert!(poles
        .iter()
        .any(|p| rel(p[0].as_f64().unwrap(), -8.3003e3) < 0.005));
    assert_eq!(
        poles
            .iter()
            .filter(|p| p[1].as_f64().unwrap() > 1.0)
            .count(),
        4
    );
    assert_eq!(v["closed_loop_stable"], true);
    assert!(num(&v, "closed_loop_abscissa_rad_s") < -40.0);
    assert_eq!(v["sampled"]["stable"], true);
    assert_eq!(v["sampled"]["method"], "tustin");
    assert_eq!(v["sampled"]["sample_time_s"], 2e-4);
    assert_eq!(v["sampled"]["timing"], "one-step delay");
    let peaks = v["sensitivity_peaks"]
        .as_array()
        .expect("sensitivity_peaks");
    let zones: Vec<&str> = peaks.iter().map(|p| p["zone"].as_str().unwrap()).collect();
    let axes: Vec<&str> = peaks.iter().map(|p| p["axis"].as_str().unwrap()).collect();
    assert_eq!(axes, ["g_l1", "g_r1", "g_l3", "g_r3"]);
    assert_eq!(zones, ["B", "B", "A", "A"]);
    // python-control's linfnorm of S_ii (maglev/tests/loopshape.rs).
    assert!(rel(peaks[0]["peak"].as_f64().unwrap(), 3.0478276037852137) < 1e-6);
    assert!(rel(peaks[2]["peak"].as_f64().unwrap(), 1.7604190400047528) < 1e-6);
    let t = num(&v, "design_seconds");
    assert!(t > 0.0 && t < 5.0, "design_seconds {t}");
    assert!(v["out"].is_null());
}

#[test]
fn the_margin_and_stability_follow_the_spin() {
    // Python (AB13DD) margins b(Ps, K∞) at 10000 and 20000 rpm.
    for (rpm, want) in [
        ("10000", 0.12282570569405604),
        ("20000", 0.09185673632921063),
    ] {
        let v = design_json(&["--spin-rpm", rpm]);
        assert_eq!(v["spin_rpm"].as_f64(), rpm.parse().ok());
        assert!(
            rel(num(&v, "margin"), want) < 1e-6,
            "{rpm}: {}",
            v["margin"]
        );
        assert!(rel(num(&v, "margin_design_plant"), 0.1414393232116596) < 1e-6);
        assert_eq!(v["closed_loop_stable"], true, "{rpm}");
        // The design is the same at every spin.
        assert_eq!(v["controller_order"], 36);
        assert_eq!(
            num(&v, "eps_max_vertical"),
            num(&design_json(&[]), "eps_max_vertical")
        );
    }
    // A negative spin turns the rotor the other way: accepted, and by the
    // rotor's mirror symmetry the same margin.
    let minus = design_json(&["--spin-rpm", "-10000"]);
    let plus = design_json(&["--spin-rpm", "10000"]);
    assert!(rel(num(&minus, "margin"), num(&plus, "margin")) < 1e-9);
    // Far beyond the thesis's speeds the loop is lost: reported, not hidden.
    let v = design_json(&["--spin-rpm", "200000"]);
    assert_eq!(v["closed_loop_stable"], false);
    assert_eq!(v["margin"], 0.0);
    assert!(v["sensitivity_peaks"].is_null());
}

#[test]
fn text_output_names_each_quantity() {
    let out = supervisor(&["design", "--rig", "bearing"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for want in [
        "K_LSDP",
        "eps_max (vertical, horizontal)    0.1483  0.2374",
        "gamma (vertical, horizontal)      7.0796  4.4222",
        "controller order                  36",
        "margin (B.9)                      0.1414",
        "zone B",
        "zone A",
        "controller poles",
    ] {
        assert!(text.contains(want), "{want:?} missing from\n{text}");
    }
    assert!(!text.trim_start().starts_with('{'));
}

#[test]
fn out_writes_a_controller_file_the_loader_accepts() {
    let dir = scratch("bearing-out");
    let path = dir.join("k_lsdp.toml");
    let p = path.to_str().expect("utf-8");
    let png = dir.join("k_lsdp.png");
    let pp = png.to_str().expect("utf-8");
    let v = design_json(&["--spin-rpm", "10000", "--out", p, "--plot", pp]);
    assert_eq!(v["out"], p);
    assert_eq!(v["plot"], pp);
    assert_eq!(
        &std::fs::read(&png).expect("plot")[..8],
        b"\x89PNG\r\n\x1a\n"
    );
    // It is a file of the common format, checked as `--controller` checks
    // it, with the design's numbers in its provenance.
    let rig = maglev::rigs::bearing::BearingRig::built_in().unwrap();
    let k = controller_file::load_for_rig(p, &rig).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(k.discrete.nstates(), 36);
    assert_eq!(k.sampled.sample_time_s, 2e-4);
    assert!(k.sampled.is_stable());
    let file = maglev::rigs::controller_file::parse(&std::fs::read_to_string(p).unwrap(), p)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(file.rig.kind, "bearing");
    let numbers = &file.provenance.design;
    assert_eq!(numbers["margin_spin_rpm"], 10000.0);
    assert!(rel(numbers["margin"], num(&v, "margin")) < 1e-15);
    assert_eq!(numbers["gamma_vertical"], 7.0796);
    // The same design in this process: the file holds exactly its
    // Tustin discretisation.
    let d = maglev::rigs::bearing::k_lsdp(&rig).unwrap();
    let want = maglev::rigs::bearing::design::tustin(&d.controller, 2e-4).unwrap();
    let got = controller_file::discrete_controller(&k).unwrap();
    let diff = (&got.ac - &want.ac).amax() / want.ac.amax();
    assert!(diff < 1e-12, "discrete A differs by {diff}");
    // A rig given as a file: the file names that rig and is checked
    // against it.
    let rig_file = dir.join("my_bearing.toml");
    std::fs::write(
        &rig_file,
        maglev::rigs::bearing::BUILT_IN_TEXT.replace("name = \"bearing\"", "name = \"mine\""),
    )
    .unwrap();
    let out2 = dir.join("k2.toml");
    let o = supervisor(&[
        "design",
        "--rig",
        rig_file.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text2 = std::fs::read_to_string(&out2).unwrap();
    let file2 = maglev::rigs::controller_file::parse(&text2, "k2").unwrap();
    assert_eq!(file2.rig.name.as_deref(), Some("mine"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_arguments_are_refused_and_nothing_is_written() {
    let dir = scratch("bearing-bad");
    let path = dir.join("k.toml");
    let p = path.to_str().expect("utf-8");
    for bad in ["NaN", "inf", "-inf"] {
        let out = supervisor(&["design", "--rig", "bearing", "--spin-rpm", bad, "--out", p]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{bad}: {err}");
        assert!(
            err.contains("--spin-rpm") && err.contains("finite number of rev/min"),
            "{bad}: {err}"
        );
        assert!(!path.exists(), "{bad}: a file was written");
    }
    let out = supervisor(&["design", "--rig", "bearing", "--spin-rpm", "fast"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("fast"));
    // The bearing's flags on another rig.
    let out = supervisor(&["design", "--spin-rpm", "1000"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(err.contains("--spin-rpm is for the bearing rig"), "{err}");
    // The push-pull axis writes its PD law.
    let out = supervisor(&["design", "--rig", "pushpull", "--out", p]);
    assert!(out.status.success(), "{out:?}");
    let text = std::fs::read_to_string(&path).expect("the PD law's file");
    assert!(text.contains("name = \"pd\""), "{text}");
    std::fs::remove_file(&path).expect("remove it");
    // An --out that cannot be written: named.
    let out = supervisor(&[
        "design",
        "--rig",
        "bearing",
        "--out",
        "/nonexistent/dir/k.toml",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains(
            "--out /nonexistent/dir/k.toml: the directory /nonexistent/dir does not exist"
        ),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The bearing as four processes in lock-step, with K_LSDP from `--out`
/// in control-proc at 5 kHz and the thesis's 100 N left-end step at
/// 0.5 s, at 10000 and 20000 rpm, magnets linearised as the thesis simulated them:
/// the recording equals the in-process closed loop with the same one-step
/// delay to the last bit (which `maglev/tests/bearing_lsdp.rs` checks
/// against the continuous linear loop), the rotor stays inside the
/// clearance, and the cross-coupled horizontal response is there.
#[test]
fn k_lsdp_runs_in_control_proc_and_matches_the_in_process_loop() {
    for rpm in ["10000.0", "20000.0"] {
        let dir = scratch(&format!("bearing-procs-{}", &rpm[..5]));
        let rig_path = linear_rig(&dir, rpm);
        let k_path = dir.join("k_lsdp.toml");
        design_to(&rig_path, &k_path, &[]);
        let peak = run_in_processes(&rig_path, &k_path, &format!("brg{}", &rpm[..5]));
        assert!(
            peak[0] > 300e-6,
            "the 100 N step moves the left end: {peak:?}"
        );
        // Horizontal (cross-coupled through the spin): present, smaller.
        assert!(peak[2] > 1e-6 && peak[2] < peak[0], "horizontal {peak:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Issue 7: the reduced Hadamard controller (alpha = 100, 24-state K_h)
/// from `--out` runs in control-proc, and in the four-process lock-step
/// run the thesis's finding holds: the 100 N vertical step moves the rotor
/// less horizontally than with K_LSDP, at 10000 and 20000 rpm. The
/// controller is designed once, at the design spin, and checked by the
/// loader against each rig it runs on.
#[test]
fn hadamard_controller_runs_in_control_proc_with_less_cross_coupling_than_k_lsdp() {
    let dir = scratch("bearing-hadamard-procs");
    let k_h = dir.join("k_hadamard100.toml");
    design_to(
        &linear_rig(&dir, "10000.0"),
        &k_h,
        &["--method", "hadamard", "--alpha", "100"],
    );
    for rpm in ["10000.0", "20000.0"] {
        let sub = dir.join(&rpm[..5]);
        std::fs::create_dir_all(&sub).expect("scratch");
        let rig_path = linear_rig(&sub, rpm);
        let k_l = sub.join("k_lsdp.toml");
        design_to(&rig_path, &k_l, &[]);
        let lsdp = run_in_processes(&rig_path, &k_l, &format!("bl{}", &rpm[..5]));
        let had = run_in_processes(&rig_path, &k_h, &format!("bh{}", &rpm[..5]));
        assert!(had[0] > 300e-6, "{rpm}: vertical {had:?}");
        assert!(
            had[2] < lsdp[2] && had[3] < lsdp[3],
            "{rpm}: horizontal peaks, Hadamard {had:?}, K_LSDP {lsdp:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The built-in bearing with the thesis's test (its 100 N step,
/// linearised magnets and 0.54 mm stops), spinning at `rpm`, written into
/// `dir`.
fn linear_rig(dir: &std::path::Path, rpm: &str) -> std::path::PathBuf {
    let thesis = maglev::rigs::bearing::thesis_rig_text();
    assert_ne!(thesis, maglev::rigs::bearing::BUILT_IN_TEXT);
    let rig_text = thesis
        .replace("magnets = \"nonlinear\"", "magnets = \"linearised\"")
        .replace("clearance_m = 0.25e-3", "clearance_m = 0.54e-3")
        .replace("rpm = 10000.0", &format!("rpm = {rpm}"));
    assert_ne!(rig_text, thesis);
    let rig_path = dir.join("bearing-linear.toml");
    std::fs::write(&rig_path, &rig_text).expect("rig written");
    rig_path
}

/// `supervisor design --rig RIG --out K ARGS..`, which must succeed.
fn design_to(rig: &std::path::Path, k: &std::path::Path, args: &[&str]) {
    let mut all = vec![
        "design",
        "--rig",
        rig.to_str().expect("utf-8"),
        "--out",
        k.to_str().expect("utf-8"),
    ];
    all.extend_from_slice(args);
    supervisor_ok(&all);
}

/// Runs the rig with the controller file as four processes in lock-step
/// for 0.8 s; checks that the recording equals the in-process closed loop
/// to the last bit, that nothing is left in /dev/shm, and that the rotor
/// stays inside the clearance; returns the peak gap deviations.
fn run_in_processes(rig_path: &std::path::Path, k_path: &std::path::Path, tag: &str) -> [f64; 4] {
    use maglev::rigs::bearing::{run_closed_loop, BearingRig, BearingSim, Timing};
    let rig_arg = rig_path.to_str().expect("utf-8");
    let rec = rig_path.with_file_name(format!("{tag}.csv"));
    let name = maglev_tests::unique_name(tag);
    let duration = 0.8;
    maglev_tests::run_ok(
        &name,
        &[
            "--rig",
            rig_arg,
            "--clock",
            "lockstep",
            "--controller",
            k_path.to_str().expect("utf-8"),
            "--duration",
            &duration.to_string(),
            "--record",
            rec.to_str().expect("utf-8"),
        ],
    );
    let rows = maglev_tests::read_recording(&rec).rows();

    let rig_text = std::fs::read_to_string(rig_path).expect("rig");
    let rig = BearingRig::parse(&rig_text, "test").expect("rig");
    let loaded = controller_file::discrete_controller(
        &controller_file::load_for_rig(k_path.to_str().expect("utf-8"), &rig).expect("loads"),
    )
    .expect("a 4x4 controller");
    let mut sim = BearingSim::new(&rig);
    let periods = (duration / rig.control_period_s()).round() as usize;
    let reference = run_closed_loop(&mut sim, &loaded, periods, Timing::OneStepDelay);
    assert_eq!(rows.len(), periods);
    for (k, row) in rows.iter().enumerate() {
        assert!((row[0] - reference.t_s[k]).abs() < 1e-12, "t at row {k}");
        for a in 0..4 {
            assert_eq!(
                row[1 + a].to_bits(),
                reference.gaps[k][a].to_bits(),
                "gap {a} at row {k}"
            );
            assert_eq!(
                row[9 + a].to_bits(),
                reference.voltages[k][a].to_bits(),
                "voltage {a} at row {k}"
            );
        }
    }
    let peak = reference.peak_gaps();
    assert!(
        peak.iter().all(|p| *p < rig.touchdown.clearance_m),
        "peaks {peak:?}"
    );
    assert_eq!(rows.last().map(|r| r[13]), Some(0.0), "no touch-down");
    peak
}

/// Without `--controller` the bearing runs the thesis's `K_LSDP`, designed
/// for the rig: the recording equals a run with the file `design --out`
/// writes, bit for bit. A controller file that is not there, and what the
/// bearing does not take (a reference, a force), are refused before
/// anything starts.
#[test]
fn the_bearing_runs_k_lsdp_by_default_and_refuses_what_it_cannot_take() {
    let dir = scratch("bearing-default");
    let k = dir.join("k.toml");
    design_to(std::path::Path::new("bearing"), &k, &[]);
    let run = |tag: &str, extra: &[&str]| {
        let csv = dir.join(format!("{tag}.csv"));
        let mut args = vec![
            "--rig",
            "bearing",
            "--clock",
            "lockstep",
            "--duration",
            "0.2",
            "--record",
            csv.to_str().expect("utf-8"),
        ];
        args.extend_from_slice(extra);
        maglev_tests::run_ok(&maglev_tests::unique_name(tag), &args);
        std::fs::read(&csv).expect("recording")
    };
    let default = run("bdef", &[]);
    let file = run("bfile", &["--controller", k.to_str().expect("utf-8")]);
    assert!(default.len() > 10_000);
    assert!(default == file, "the default is not K_LSDP");
    for clock in ["lockstep", "realtime"] {
        let out = supervisor(&[
            "run",
            "--rig",
            "bearing",
            "--clock",
            clock,
            "--duration",
            "0.1",
            "--controller",
            "/nonexistent/k.toml",
        ]);
        assert!(!out.status.success());
        assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/k.toml"));
    }
    for (flag, value, says) in [
        ("--reference", "const:0.1mm", "takes no reference"),
        ("--force", "const:1N", "takes no external force"),
    ] {
        maglev_tests::assert_refused(
            &["run", "--rig", "bearing", "--duration", "0.1", flag, value],
            says,
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The built-in bearing's run with no flags demonstrates the rig: K_LSDP
/// levitates the rotor and rides out the rig file's 30 N load at the left
/// end (from 0.5 s) without a touch-down, back within 1 µm of centre from
/// 2 s on: 8 s in the sim clock, and the step in lock-step. The thesis's
/// 100 N is one `--set` away, and is more than these magnets hold: the
/// touch-down guard sets the rotor down on its stops, where it rests, and
/// the run says so in its events and its summary.
#[test]
fn the_default_bearing_run_rides_out_its_load_step() {
    let dir = scratch("bearing-step");
    let summary = std::cell::RefCell::new(String::new());
    let check = |clock: &str, seconds: &str, set: &[&str]| {
        let csv = dir.join(format!("{clock}.csv"));
        let mut args = vec![
            "--rig",
            "bearing",
            "--clock",
            clock,
            "--duration",
            seconds,
            "--record",
            csv.to_str().expect("utf-8"),
        ];
        args.extend_from_slice(set);
        let out = maglev_tests::run_ok(&maglev_tests::unique_name("bstep"), &args);
        *summary.borrow_mut() = String::from_utf8_lossy(&out.stdout).into_owned();
        maglev_tests::read_recording(&csv)
    };
    let rec = check("sim", "8", &[]);
    let touchdowns = maglev_tests::column(&rec, "touchdowns");
    assert_eq!(touchdowns.last().copied(), Some(0.0), "touched down");
    let peak = maglev_tests::window(&rec, "g_l1_m", 0.5, 8.0)
        .iter()
        .fold(0.0f64, |w, g| w.max(g.abs()));
    assert!(peak > 50e-6 && peak < 0.25e-3, "the step's peak {peak} m");
    for axis in ["g_l1_m", "g_r1_m", "g_l3_m", "g_r3_m"] {
        let late = maglev_tests::window(&rec, axis, 2.0, 8.0)
            .iter()
            .fold(0.0f64, |w, g| w.max(g.abs()));
        assert!(late < 1e-6, "{axis} reaches {late} m after 2 s");
    }
    let rec = check("lockstep", "1.5", &[]);
    let touchdowns = maglev_tests::column(&rec, "touchdowns");
    assert_eq!(
        touchdowns.last().copied(),
        Some(0.0),
        "touched down in lock-step"
    );
    // The thesis's step, by --set: the real magnets and the retainer
    // bearings do not let K_LSDP carry it.
    let events_of = |clock: &str| {
        std::fs::read_to_string(dir.join(format!("{clock}.events.csv"))).expect("events file")
    };
    assert_eq!(
        events_of("sim"),
        "t_s,process,event\n",
        "events of the 30 N run"
    );
    let rec = check("sim", "1.5", &["--set", "disturbance.0.down_n=100"]);
    let touchdowns = maglev_tests::column(&rec, "touchdowns");
    assert!(
        touchdowns.last().copied().unwrap_or(0.0) > 0.0,
        "100 N held"
    );
    // One landing, at the step, and no lift: it rests.
    let events = events_of("sim");
    let lines: Vec<&str> = events.lines().skip(1).collect();
    assert_eq!(lines.len(), 1, "{events}");
    assert!(
        lines[0].starts_with("0.5") && lines[0].contains("plant-proc,\"touched down on a stop"),
        "{events}"
    );
    let summary = summary.borrow();
    assert!(
        summary.contains("1 touch-down on a stop; resting on its stops since 0.50"),
        "{summary}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The bearing in real time: the plant on its own 5 kHz deadlines, sensor
/// and controller woken by each sample, K_LSDP from its file. Timing is
/// measured, not asserted (these machines stall): the test checks that the
/// run completes, records every tick of the rig's time in order, reports
/// its loop from the samples and leaves nothing in /dev/shm.
#[test]
fn the_bearing_runs_in_real_time_and_reports_its_loop() {
    let dir = scratch("bearing-realtime");
    let rig_path = linear_rig(&dir, "10000.0");
    let k = dir.join("k_lsdp.toml");
    design_to(&rig_path, &k, &[]);
    let rec = dir.join("rt.csv");
    let name = maglev_tests::unique_name("brgrt");
    let out = supervisor(&[
        "run",
        "--rig",
        rig_path.to_str().expect("utf-8"),
        "--clock",
        "realtime",
        "--name",
        &name,
        "--controller",
        k.to_str().expect("utf-8"),
        "--duration",
        "0.6",
        "--record",
        rec.to_str().expect("utf-8"),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    maglev_tests::assert_nothing_left(&name);
    for want in [
        "bearing: 3000 ticks",
        "loop (state -> answering command, budget 200 µs): median",
        "late answers",
    ] {
        assert!(stdout.contains(want), "{want}: {stdout}");
    }
    let rows = maglev_tests::read_recording(&rec).rows();
    assert_eq!(rows.len(), 3000, "one row per tick of the rig's time");
    for (i, r) in rows.iter().enumerate() {
        assert!((r[0] - i as f64 * 2e-4).abs() < 1e-9, "row {i}: t {}", r[0]);
        assert!(r.iter().all(|v| v.is_finite()), "row {i}");
    }
    // The controller was in the loop: after the 100 N step at 0.5 s (the
    // rotor rests at equilibrium before it, where u = 0) ticks applied a
    // command of its. How many is the host's timing, which the loop report
    // measures and this test does not assert: a stalled or loaded host
    // answers fewer in time.
    let commanded = rows
        .iter()
        .filter(|r| r[0] > 0.5 && r[9..13].iter().any(|v| *v != 0.0))
        .count();
    assert!(commanded > 0, "no tick after the step applied a command");
    let line = stdout
        .lines()
        .find(|l| l.starts_with("loop ("))
        .expect("loop line");
    let commands: usize = line
        .rsplit("over ")
        .next()
        .and_then(|t| t.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no command count in: {line}"));
    assert!(commands > 0 && commands <= rows.len(), "{line}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The Hadamard-weighted design from the command line (issue 7): the JSON
/// keys the issue names, the thesis's alpha = 0 margins within 3 %, the
/// orders of the synthesis and the reduction, the evaluation every bearing
/// controller gets, the reduced controller as a file the loader accepts
/// and the plot. About half a minute in release.
#[test]
fn design_method_hadamard_reports_the_issues_keys() {
    let dir = scratch("bearing-hadamard-cli");
    let k = dir.join("k_h0.toml");
    let png = dir.join("h0.png");
    let (kp, pp) = (k.to_str().expect("utf-8"), png.to_str().expect("utf-8"));
    let v = design_json(&[
        "--method", "hadamard", "--alpha", "0", "--out", kp, "--plot", pp,
    ]);
    for key in [
        "alpha",
        "synthesis_order",
        "reduced_order",
        "margin_full",
        "margin_reduced",
    ] {
        assert!(v[key].is_number(), "{key}: {}", v[key]);
    }
    let hsv = v["hankel_singular_values"].as_array().expect("hsv");
    assert!(hsv.len() >= 30, "{} Hankel singular values", hsv.len());
    assert!(
        rel(num(&v, "margin_full"), 0.1408) < 0.03,
        "{}",
        v["margin_full"]
    );
    assert!(
        rel(num(&v, "margin_reduced"), 0.1408) < 0.03,
        "{}",
        v["margin_reduced"]
    );
    assert_eq!(num(&v, "reduced_order"), 24.0);
    assert_eq!(num(&v, "controller_order"), 36.0);
    for k in ["at_1hz", "at_10hz", "at_100hz", "peak"] {
        assert!(
            v["rga_number"][k].as_f64().is_some_and(f64::is_finite),
            "{k}"
        );
    }
    // Evaluated on the design plant (10000 rpm) by default; stable there,
    // sampled too, with a zone per axis and both disturbance spins.
    assert_eq!(num(&v, "spin_rpm"), 10000.0);
    assert_eq!(v["closed_loop_stable"], true);
    assert_eq!(v["sampled"]["stable"], true);
    assert_eq!(v["regularity_checks_passed"], true);
    let zones = v["sensitivity_peaks"].as_array().expect("peaks");
    assert_eq!(zones.len(), 4);
    let dist = v["disturbance"].as_array().expect("disturbance");
    assert_eq!(dist.len(), 2);
    for d in dist {
        let (vert, horiz) = (num(d, "vertical_peak_m"), num(d, "horizontal_peak_m"));
        assert!(vert > 100e-6 && horiz > 0.0 && horiz < vert, "{d}");
    }
    // The file holds the reduced controller and the design's provenance.
    let rig = maglev::rigs::bearing::BearingRig::built_in().unwrap();
    let loaded = maglev::rigs::bearing::controller_file::load_for_rig(kp, &rig)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loaded.discrete.nstates(), 36);
    assert!(loaded.sampled.is_stable());
    let file = maglev::rigs::controller_file::parse(&std::fs::read_to_string(kp).unwrap(), kp)
        .unwrap_or_else(|e| panic!("{e}"));
    let numbers = &file.provenance.design;
    assert_eq!(numbers["alpha"], 0.0);
    assert_eq!(numbers["reduced_order"], 24.0);
    assert_eq!(Some(numbers["margin"]), v["margin_reduced"].as_f64());
    assert_eq!(numbers["design_spin_rpm"], 10000.0);
    let bytes = std::fs::read(&png).expect("plot written");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(v["plot"], pp);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--compare`: K_LSDP and alpha = 0, 10, 100 in one report, evaluated
/// alike; the thesis's findings hold across it (margins fall with alpha,
/// the RGA number at 10 Hz and the horizontal disturbance peaks are lowest
/// for alpha = 100 and below K_LSDP's). About a minute in release.
#[test]
fn compare_puts_k_lsdp_and_the_three_alphas_side_by_side() {
    let dir = scratch("bearing-compare");
    let png = dir.join("compare.png");
    let pp = png.to_str().expect("utf-8");
    let v = design_json(&["--compare", "--plot", pp]);
    assert_eq!(
        &std::fs::read(&png).expect("plot")[..8],
        b"\x89PNG\r\n\x1a\n"
    );
    let d = v["designs"].as_array().expect("designs");
    assert_eq!(d.len(), 4);
    assert!(d[0]["margin_design_plant"].is_number(), "K_LSDP first");
    let alphas: Vec<f64> = d[1..].iter().map(|x| num(x, "alpha")).collect();
    assert_eq!(alphas, [0.0, 10.0, 100.0]);
    let m: Vec<f64> = d[1..].iter().map(|x| num(x, "margin_reduced")).collect();
    assert!(m[0] > m[1] && m[1] > m[2], "margins {m:?}");
    // K_LSDP's margin (B.9) on the same 10000 rpm plant.
    assert_eq!(num(&d[0], "spin_rpm"), 10000.0);
    assert!(num(&d[0], "margin") < num(&d[0], "margin_design_plant"));
    // Lowest for alpha = 100: below alpha = 0, 10 and K_LSDP.
    let lowest = |v: &[f64]| v[3] < v[0] && v[3] < v[1] && v[3] < v[2];
    let rga10: Vec<f64> = d.iter().map(|x| num(&x["rga_number"], "at_10hz")).collect();
    assert!(lowest(&rga10), "RGA at 10 Hz {rga10:?}");
    for spin in 0..2 {
        let h: Vec<f64> = d
            .iter()
            .map(|x| num(&x["disturbance"][spin], "horizontal_peak_m"))
            .collect();
        assert!(lowest(&h), "spin {spin}: horizontal {h:?}");
    }
    // Every design evaluated on the same plant.
    assert!(d.iter().all(|x| num(x, "spin_rpm") == 10000.0));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The bearing design's new flags are refused where they do not apply,
/// before anything is designed or written.
#[test]
fn compare_plot_and_method_are_refused_where_they_do_not_apply() {
    let dir = scratch("bearing-refuse");
    let png = dir.join("x.png");
    let pp = png.to_str().expect("utf-8");
    let svg = dir.join("x.svg");
    let sp = svg.to_str().expect("utf-8");
    for (args, want) in [
        (
            vec!["design", "--plot", pp],
            "--plot is for the bearing rig",
        ),
        (
            vec!["design", "--method", "hadamard"],
            "--method is for the bearing rig",
        ),
        (
            vec!["design", "--rig", "pushpull", "--compare"],
            "--compare is for the bearing rig",
        ),
        (
            vec!["design", "--rig", "bearing", "--compare", "--out", "k.toml"],
            "--out does not apply to it",
        ),
        (
            vec!["design", "--rig", "bearing", "--compare", "--spin-rpm", "0"],
            "--spin-rpm does not apply to it",
        ),
        (
            vec!["design", "--rig", "bearing", "--alpha", "100"],
            "--alpha and --order are for --method hadamard",
        ),
        (
            vec!["design", "--rig", "bearing", "--plot", sp],
            "ending in .png",
        ),
        (
            vec![
                "design", "--rig", "bearing", "--method", "hadamard", "--order", "0",
            ],
            "--order 0",
        ),
        (
            vec![
                "design", "--rig", "bearing", "--method", "hadamard", "--alpha", "-1",
            ],
            "--alpha",
        ),
    ] {
        let out = supervisor(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    assert!(!png.exists());
    assert!(!std::path::Path::new("k.toml").exists());
    // A plot that cannot be written: named, and the controller file of the
    // same command is not written either.
    let k = dir.join("k.toml");
    let out = supervisor(&[
        "design",
        "--rig",
        "bearing",
        "--out",
        k.to_str().expect("utf-8"),
        "--plot",
        "/nonexistent/dir/p.png",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("/nonexistent/dir/p.png"), "{err}");
    assert!(!k.exists(), "the controller file was written");
    // A controller file that cannot be put in place (its name is a
    // directory) after the plot was drawn: neither is left, nor a
    // temporary file.
    let taken = dir.join("taken");
    std::fs::create_dir(&taken).expect("dir");
    let out = supervisor(&[
        "design",
        "--rig",
        "bearing",
        "--out",
        taken.to_str().expect("utf-8"),
        "--plot",
        pp,
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("cannot write"), "{err}");
    assert!(!png.exists(), "the plot was left behind");
    let left: Vec<_> = std::fs::read_dir(&dir)
        .expect("dir")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left, [std::ffi::OsString::from("taken")], "{left:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

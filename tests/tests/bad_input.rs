//! Bad input: a clear error naming the problem, a non-zero exit, nothing
//! started and nothing left in /dev/shm.

use maglev_tests::{assert_nothing_left, bin_dir, scratch, supervisor, unique_name, Scratch};

/// Runs `supervisor run` expecting refusal; returns stderr.
fn refused(name: &str, args: &[&str]) -> String {
    let mut all = vec![
        "run",
        "--name",
        name,
        "--clock",
        "lockstep",
        "--duration",
        "0.1",
        "--rt",
        "off",
    ];
    all.extend_from_slice(args);
    let out = supervisor(&all);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "{all:?} was accepted: {err}");
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    if maglev_bus::StackName::new(name).is_ok() {
        assert_nothing_left(name);
    }
    err
}

/// The suspension's rig file with `from` replaced by `to`, in the scratch
/// directory returned beside it.
fn rig_with(tag: &str, from: &str, to: &str) -> (Scratch, String) {
    other_rig_with(tag, "suspension", from, to)
}

#[test]
fn bad_rig_files_are_refused_by_field() {
    for (tag, from, to, must_say) in [
        (
            "unknown",
            "mass_kg = 5.10",
            "mass_kg = 5.10\nmass_lb = 11.2",
            "mass_lb",
        ),
        (
            "negmass",
            "mass_kg = 5.10",
            "mass_kg = -5.10",
            "magnet.mass_kg",
        ),
        (
            "zeror",
            "resistance_ohm = 35.6",
            "resistance_ohm = 0.0",
            "magnet.resistance_ohm",
        ),
        ("missing", "resistance_ohm = 35.6", "", "resistance_ohm"),
        (
            "restgap",
            "rest_gap_m = 0.012",
            "rest_gap_m = 0.0001",
            "mechanics.rest_gap_m",
        ),
        ("syntax", "mass_kg = 5.10", "mass_kg = = 5.10", "malformed"),
    ] {
        let (_dir, rig) = rig_with(tag, from, to);
        let err = refused(&unique_name(tag), &["--rig", &rig]);
        assert!(err.contains(must_say), "{tag}: {err}");
    }
    let err = refused(&unique_name("norig"), &["--rig", "/nonexistent/rig.toml"]);
    assert!(err.contains("/nonexistent/rig.toml"), "{err}");
    let err = refused(&unique_name("badname"), &["--rig", "suspensoin"]);
    assert!(err.contains("suspension"), "{err}");
}

#[test]
fn bad_specs_are_refused() {
    for (tag, flag, spec, must_say) in [
        ("unitless", "--reference", "const:6", "unit"),
        ("wrongunit", "--reference", "const:6N", "length"),
        ("kind", "--reference", "ramp:6mm:7mm", "unknown profile"),
        ("shape", "--reference", "square:6mm:1Hz", "malformed"),
        ("outside", "--reference", "square:6mm:7mm:1Hz", "outside"),
        ("face", "--reference", "const:0.1mm", "outside"),
        ("beyond", "--reference", "const:13mm", "outside"),
        ("nan", "--reference", "const:NaNmm", "not"),
        ("force", "--force", "const:2mm", "force"),
    ] {
        let err = refused(&unique_name(tag), &[flag, spec]);
        assert!(err.to_lowercase().contains(must_say), "{tag} {spec}: {err}");
    }
    let name = unique_name("dur");
    let out = supervisor(&[
        "run",
        "--name",
        &name,
        "--clock",
        "lockstep",
        "--duration=-1",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--duration"), "{err}");
    assert_nothing_left(&name);
    let err = refused("bad/name", &[]);
    assert!(err.contains("bad/name"), "{err}");
}

/// The built-in rig file `rig` with `from` replaced by `to`, in the
/// scratch directory returned beside it.
fn other_rig_with(tag: &str, rig: &str, from: &str, to: &str) -> (Scratch, String) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../rigs")
        .join(format!("{rig}.toml"));
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "{from} not in {}", path.display());
    let dir = scratch(tag);
    let out = dir.join("rig.toml");
    std::fs::write(&out, text.replacen(from, to, 1)).unwrap();
    let out = out.to_str().unwrap().to_string();
    (dir, out)
}

/// Each value is acceptable alone, but the design is not: an
/// equilibrium the amplifier cannot produce, or a figure that is not
/// finite. Every command that loads the rig refuses it alike.
#[test]
fn rigs_whose_design_cannot_hold_are_refused_by_figure() {
    for (tag, from, to, must_say) in [
        (
            "heavy",
            "mass_kg = 5.10",
            "mass_kg = 1e308",
            "is beyond amplifier.max_output_v",
        ),
        (
            "light",
            "mass_kg = 5.10",
            "mass_kg = 5e-300",
            "is below amplifier.min_output_v",
        ),
    ] {
        let (_dir, rig) = rig_with(tag, from, to);
        let err = refused(&unique_name(tag), &["--rig", &rig]);
        assert!(err.contains("E0") && err.contains(must_say), "{tag}: {err}");
        for args in [
            vec!["design", "--rig", &rig],
            vec!["run", "--clock", "sim", "--duration", "0.1", "--rig", &rig],
        ] {
            let out = supervisor(&args);
            let e = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{args:?}: {e}");
            assert!(e.contains("E0"), "{args:?}: {e}");
        }
    }
    for (tag, rig, from, to, must_say) in [
        (
            "pp-static",
            "pushpull",
            "static_force_n = 0.0",
            "static_force_n = 100.0",
            "rotor.static_force_n",
        ),
        (
            "pp-k",
            "pushpull",
            "force_constant_n_m2_a2 = 1.5424e-6",
            "force_constant_n_m2_a2 = 1e308",
            "ks (the negative stiffness",
        ),
        (
            "bearing-mass",
            "bearing",
            "mass_kg = 13.9",
            "mass_kg = 1e308",
            "the weight's share at the left end (N) = inf is not finite",
        ),
    ] {
        let (_dir, file) = other_rig_with(tag, rig, from, to);
        let out = supervisor(&["design", "--rig", &file]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{tag}: {err}");
        assert!(
            err.contains(must_say) && err.contains(&file),
            "{tag}: {err}"
        );
        let err = refused(&unique_name(tag), &["--rig", &file]);
        assert!(err.contains(must_say), "{tag}: {err}");
    }
    // A sweep's refused case carries the refusal in its row; the others run.
    let out = supervisor(&[
        "sweep",
        "--set",
        "magnet.mass_kg=1e308,5.1",
        "--duration",
        "1",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let case0 = text.lines().nth(1).expect("case 0");
    assert!(
        case0.starts_with("0,1e308,") && case0.contains("E0") && case0.ends_with('"'),
        "{case0}"
    );
    assert!(
        text.lines().nth(2).expect("case 1").contains(",true,"),
        "{text}"
    );
}

/// `run` holds its profiles to what `ctl` and the sampling allow, and its
/// duration to what the clock counts; a negative number is a value.
#[test]
fn out_of_reach_profiles_and_durations_are_refused_by_value() {
    for (tag, flag, value, must_say) in [
        (
            "fconst",
            "--force",
            "const:-1e9N",
            "--force const:-1e9N: force -1000000000.0 N exceeds ±500 N",
        ),
        (
            "fstep",
            "--force",
            "step:0N:1e9N@1s",
            "--force step:0N:1e9N@1s: force 1000000000.0 N exceeds ±500 N",
        ),
        (
            "rfast",
            "--reference",
            "sine:6mm:0.1mm:1e300Hz",
            "1e300 Hz is not below 2500 Hz, the Nyquist limit",
        ),
        (
            "rsquare",
            "--reference",
            "square:6mm:0.1mm:2.5kHz",
            "2500 Hz is not below 2500 Hz",
        ),
        (
            "ffast",
            "--force",
            "sine:0N:1N:3kHz",
            "--force sine:0N:1N:3kHz: 3000 Hz is not below",
        ),
        (
            "dhuge",
            "--duration",
            "1e30",
            "--duration 1e30 is beyond what the clock counts",
        ),
        (
            "dneg",
            "--duration",
            "-1",
            "--duration -1 must be a positive, finite number of seconds",
        ),
        (
            "dninf",
            "--duration",
            "-inf",
            "--duration -inf must be a positive",
        ),
        (
            "dnan",
            "--duration",
            "NaN",
            "--duration NaN must be a positive",
        ),
        (
            "dtiny",
            "--duration",
            "1e-9",
            "--duration 1e-9 is shorter than one tick",
        ),
    ] {
        let name = unique_name(tag);
        let mut args = vec!["run", "--name", &name, "--clock", "lockstep", "--rt", "off"];
        if flag != "--duration" {
            args.extend(["--duration", "0.1"]);
        }
        args.extend([flag, value]);
        let out = supervisor(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(must_say), "{tag}: {err}");
        assert_nothing_left(&name);
    }
    let out = supervisor(&["monitor", "--json", "--duration", "-1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--duration -1 must be a positive"), "{err}");
    for args in [
        ["monitor", "--json", "--count", "0"].as_slice(),
        &["record", "--out", "never.csv", "--count", "0"],
    ] {
        let out = supervisor(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains("--count 0"), "{args:?}: {err}");
    }
    assert!(!std::path::Path::new("never.csv").exists());
}

#[test]
fn a_name_starting_with_a_dash_is_refused_as_a_name() {
    for args in [
        vec![
            "run",
            "--name",
            "-x",
            "--clock",
            "lockstep",
            "--duration",
            "0.1",
        ],
        vec!["clean", "--name", "-x"],
        vec!["ctl", "--name", "-x", "status"],
    ] {
        let out = supervisor(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("stack name \"-x\" starts with '-'"),
            "{args:?}: {err}"
        );
    }
}

/// `--rt strict` holds the rig file's cores to what it holds `--cores` to.
#[test]
fn strict_real_time_refuses_the_rig_files_unusable_cores() {
    // Where this process may use core 5, the rig's cores are usable.
    if maglev_stack::placement::allowed_cpus().contains(&5) {
        return;
    }
    let (_dir, rig) = rig_with("strictcores", "cores = [0, 1]", "cores = [5, 9]");
    let name = unique_name("strictcores");
    for (args, must_say) in [
        (
            vec!["--rig", rig.as_str()],
            "the rig file's realtime.cores (--rt strict): this process may not run on core",
        ),
        (
            vec!["--cores", "5,9"],
            "--cores: this process may not run on core",
        ),
    ] {
        let mut all = vec![
            "run",
            "--name",
            &name,
            "--rt",
            "strict",
            "--duration",
            "0.1",
        ];
        all.extend(args);
        let out = supervisor(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{all:?}: {err}");
        assert!(err.contains(must_say), "{all:?}: {err}");
        assert_nothing_left(&name);
    }
}

#[test]
fn a_missing_child_binary_is_named() {
    // A supervisor alone in a directory: its children are not beside it.
    let dir = scratch("lonely");
    let lonely = dir.join("supervisor");
    std::fs::copy(bin_dir().join("supervisor"), &lonely).unwrap();
    let name = unique_name("lonely");
    // Another test thread may fork while the copy is still open for
    // writing in this process, and the child then holds it: exec fails
    // with ETXTBSY until that child has exec'd too. Retry briefly.
    let mut tries = 0;
    let out = loop {
        let run = std::process::Command::new(&lonely)
            .args([
                "run",
                "--name",
                &name,
                "--clock",
                "lockstep",
                "--duration",
                "0.1",
            ])
            .output();
        match run {
            Err(e) if e.raw_os_error() == Some(libc::ETXTBSY) && tries < 100 => {
                tries += 1;
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            other => break other.unwrap(),
        }
    };
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("plant-proc") && err.contains("missing"),
        "{err}"
    );
    assert_nothing_left(&name);
}

//! Bad input: a clear error naming the problem, a non-zero exit, nothing
//! started and nothing left in /dev/shm.

use maglev_tests::{assert_nothing_left, bin_dir, scratch, supervisor, unique_name};

const RIG: &str = include_str!("../../rigs/suspension.toml");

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

fn rig_with(tag: &str, from: &str, to: &str) -> String {
    assert!(RIG.contains(from), "{from} not in the rig file");
    let path = scratch(tag).join("rig.toml");
    std::fs::write(&path, RIG.replacen(from, to, 1)).unwrap();
    path.to_str().unwrap().to_string()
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
        let rig = rig_with(tag, from, to);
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

//! The lock-step (and `--clock sim`) recordings are the safety net of
//! every refactoring: these SHA-256 digests were taken from recordings made
//! before the loops moved into one runtime, and a change that alters a
//! single bit of a lock-step or sim run fails here. A change that means to alter the physics, the sensors
//! or a controller updates the digest in the same commit and says why.

use maglev_tests::{run_ok, scratch, unique_name};
use sha2::{Digest, Sha256};

fn sha256_of(path: &std::path::Path) -> String {
    let bytes = std::fs::read(path).expect("recording");
    hex::encode(Sha256::digest(&bytes))
}

/// Records `args` with each clock that steps the rig one tick at a time
/// (four processes in lock-step; the supervisor alone with `sim`) and
/// checks both recordings against `digest`.
fn assert_recordings(tag: &str, args: &[&str], digest: &str) {
    let dir = scratch(tag);
    for clock in ["lockstep", "sim"] {
        let csv = dir.join(format!("{clock}.csv"));
        let mut full = vec!["--clock", clock, "--record", csv.to_str().expect("utf-8")];
        full.extend_from_slice(args);
        run_ok(&unique_name(tag), &full);
        assert_eq!(sha256_of(&csv), digest, "{tag}, --clock {clock}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Rig 1, 1 s of the paper's 1 Hz square wave with a force step, seed 7.
#[test]
fn suspension_recordings_are_unchanged() {
    assert_recordings(
        "gold-s",
        &[
            "--duration",
            "1",
            "--reference",
            "square:6mm:0.75mm:1Hz",
            "--force",
            "step:0N:2N@0.7s",
            "--seed",
            "7",
        ],
        SUSPENSION_SHA256,
    );
}

/// Rig 3 with a K_LSDP controller file kept with the tests (as `supervisor
/// design --rig bearing --out FILE` wrote it), so that the digest checks
/// the loops, not the last bits of the design's numerics; 0.3 s (the 100 N
/// step of the built-in rig is at 0.5 s; this covers the lift from the
/// steady state).
#[test]
fn bearing_recordings_are_unchanged() {
    let k = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/k_lsdp.toml");
    assert_recordings(
        "gold-b",
        &["--rig", "bearing", "--controller", k, "--duration", "0.3"],
        BEARING_SHA256,
    );
}

/// Rig 2 with its design's PD law (the rig file's gains and calibration), 1 s: the lift off the
/// touch-down bearing. Taken from a recording equal to the in-process
/// reference (`every_rig`).
#[test]
fn pushpull_recordings_are_unchanged() {
    assert_recordings(
        "gold-p",
        &["--rig", "pushpull", "--duration", "1"],
        PUSHPULL_SHA256,
    );
}

const SUSPENSION_SHA256: &str = "9aafc0ceae259363bd7beeb4e12dac90f22c6552b46275803fb061a52b89c84f";
const BEARING_SHA256: &str = "b1f37e8e83e13678f8b4cec0c10ac0aa517b38bb84747a244a14cabbf7276da7";
const PUSHPULL_SHA256: &str = "8adf750970f1f47e2ed43219b230f25c4e1857318b1b4d3c2725e6082131d8b8";

//! The lock-step recordings are the safety net of every refactoring: these
//! SHA-256 digests were taken from recordings made before the loops moved
//! into one runtime, and a change that alters a single bit of a lock-step
//! run fails here. A change that means to alter the physics, the sensors
//! or a controller updates the digest in the same commit and says why.

use maglev_tests::{run_ok, scratch, supervisor_ok, unique_name};
use sha2::{Digest, Sha256};

fn sha256_of(path: &std::path::Path) -> String {
    let bytes = std::fs::read(path).expect("recording");
    hex::encode(Sha256::digest(&bytes))
}

/// Rig 1, 1 s of the paper's 1 Hz square wave with a force step, seed 7.
#[test]
fn suspension_lockstep_recording_is_unchanged() {
    let dir = scratch("golden-suspension");
    let csv = dir.join("suspension.csv");
    run_ok(
        &unique_name("gold-s"),
        &[
            "--clock",
            "lockstep",
            "--duration",
            "1",
            "--reference",
            "square:6mm:0.75mm:1Hz",
            "--force",
            "step:0N:2N@0.7s",
            "--seed",
            "7",
            "--record",
            csv.to_str().expect("utf-8"),
        ],
    );
    assert_eq!(sha256_of(&csv), SUSPENSION_SHA256);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Rig 3 with the built-in K_LSDP design, 0.3 s (the 100 N step of the
/// built-in rig is at 0.5 s; this covers the lift from the steady state).
#[test]
fn bearing_lockstep_recording_is_unchanged() {
    let dir = scratch("golden-bearing");
    let k = dir.join("k_lsdp.toml");
    let csv = dir.join("bearing.csv");
    supervisor_ok(&[
        "design",
        "--rig",
        "bearing",
        "--out",
        k.to_str().expect("utf-8"),
    ]);
    run_ok(
        &unique_name("gold-b"),
        &[
            "--rig",
            "bearing",
            "--clock",
            "lockstep",
            "--controller",
            k.to_str().expect("utf-8"),
            "--duration",
            "0.3",
            "--record",
            csv.to_str().expect("utf-8"),
        ],
    );
    assert_eq!(sha256_of(&csv), BEARING_SHA256);
    let _ = std::fs::remove_dir_all(&dir);
}

const SUSPENSION_SHA256: &str = "9aafc0ceae259363bd7beeb4e12dac90f22c6552b46275803fb061a52b89c84f";
const BEARING_SHA256: &str = "b1f37e8e83e13678f8b4cec0c10ac0aa517b38bb84747a244a14cabbf7276da7";

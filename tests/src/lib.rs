//! Helpers for the integration tests: find the built binaries, give every
//! test its own stack, run the supervisor, read its recording, and check
//! that nothing of a stack is left behind.

use maglev::record::Recording;
use maglev_bus::StackName;
use std::path::PathBuf;
use std::process::{Command, Output};

/// Directory holding the workspace's binaries (target/<profile>/).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target dir")
        .to_path_buf();
    for name in ["supervisor", "plant-proc", "sensor-proc", "control-proc"] {
        assert!(
            dir.join(name).is_file(),
            "{} is missing: run `cargo build --release --workspace` before the tests (see README)",
            dir.join(name).display()
        );
    }
    dir
}

/// A stack name no other test (or concurrent test run) uses.
pub fn unique_name(tag: &str) -> String {
    format!("{tag}-{}", std::process::id())
}

/// A scratch directory for one test.
pub fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("maglev-test-{}", unique_name(tag)));
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

pub fn supervisor(args: &[&str]) -> Output {
    Command::new(bin_dir().join("supervisor"))
        .args(args)
        .output()
        .expect("start supervisor")
}

/// Runs `supervisor run --name NAME ARGS…` and asserts it succeeded and left nothing.
pub fn run_ok(name: &str, args: &[&str]) -> Output {
    let mut all = vec!["run", "--name", name, "--rt", "off"];
    all.extend_from_slice(args);
    let out = supervisor(&all);
    assert!(
        out.status.success(),
        "supervisor {all:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_nothing_left(name);
    out
}

/// Asserts the stack left nothing in /dev/shm or under its root path.
pub fn assert_nothing_left(name: &str) {
    let stack = StackName::new(name).expect("valid stack name");
    let left = maglev_bus::leftovers(&stack);
    assert!(left.is_empty(), "stack {name} left {left:?}");
}

pub fn read_recording(path: &std::path::Path) -> Recording {
    let text = std::fs::read_to_string(path).expect("read recording");
    Recording::parse(&text).expect("parse recording")
}

pub fn column<'a>(rec: &'a Recording, name: &str) -> &'a [f64] {
    rec.column(name)
        .unwrap_or_else(|| panic!("recording has no column {name}"))
}

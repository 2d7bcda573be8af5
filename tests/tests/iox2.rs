//! iceoryx2's own command line sees a running stack: `iox2 node list` and
//! `iox2 service list`, run in the stack's root (where its
//! `config/iceoryx2.toml` is), list its four nodes and its topics.
//!
//! `iox2` is not part of the workspace: it comes with `cargo install
//! iceoryx2-cli`, which `.ci/run` runs when it is missing. Without it on
//! the PATH this test says so and passes: the config file it would read
//! is checked by `maglev-bus`'s unit test
//! `the_config_file_reads_back_as_the_stacks_config` in every case.

use maglev_tests::{assert_nothing_left, spawn_run, supervisor_ok, unique_name, wait_exit};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// `iox2 ARGS -f JSON` run in `dir`, parsed.
fn iox2_json(dir: &Path, args: &[&str]) -> serde_json::Value {
    let out = Command::new("iox2")
        .args(args)
        .args(["-f", "JSON"])
        .current_dir(dir)
        .output()
        .unwrap_or_else(|e| panic!("cannot run iox2: {e}"));
    assert!(
        out.status.success(),
        "iox2 {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("iox2 {args:?}: {e}: {text}"))
}

/// Whether `iox2` is on the PATH (it runs at all).
fn iox2_installed() -> bool {
    Command::new("iox2").arg("--version").output().is_ok()
}

#[test]
fn iox2_lists_the_nodes_and_services_of_a_running_stack() {
    if !iox2_installed() {
        eprintln!(
            "skipped: iox2 is not installed (cargo install iceoryx2-cli --version 0.10.0; .ci/run does it)"
        );
        return;
    }
    let name = unique_name("iox2");
    let mut sup = spawn_run(&name, &["--clock", "lockstep"]);
    let root = maglev_bus::StackName::new(&name)
        .expect("stack name")
        .root_path();
    let nodes = iox2_json(&root, &["node", "list"]);
    let services = iox2_json(&root, &["service", "list"]);
    supervisor_ok(&["ctl", "--name", &name, "stop"]);
    let status = wait_exit(&mut sup, Duration::from_secs(30));
    assert!(status.success(), "the supervisor ended with {status}");
    assert_nothing_left(&name);

    let mut alive: Vec<String> = nodes["details"]
        .as_array()
        .unwrap_or_else(|| panic!("no node details: {nodes}"))
        .iter()
        .filter(|n| n["state"] == "Alive")
        .filter_map(|n| n["name"].as_str().map(str::to_string))
        .collect();
    alive.sort();
    assert_eq!(
        alive,
        ["control-proc", "plant-proc", "sensor-proc", "supervisor"],
        "{nodes}"
    );
    let listed = services.to_string();
    for topic in [
        "suspension/state",
        "suspension/measurement",
        "suspension/command",
        "drive",
        "telemetry",
        "ctl",
    ] {
        assert!(
            listed.contains(&format!("\"{topic}\"")),
            "{topic} not in {listed}"
        );
    }
}

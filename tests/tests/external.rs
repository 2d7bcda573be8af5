//! A controller of one's own in its own process (`run --controller-cmd`),
//! written in Python on the PyPI `iceoryx2` package with the repository's
//! helper (`python/maglev_controller.py`): the port of the suspension's
//! law records the built-in controller's bytes in lock-step; a NaN it
//! publishes gets the safe state and an event while the run goes on; a PD
//! designed from the push-pull axis's interface centres the rotor; and in
//! real time a kill -9 of it is answered with a restart and the gap back.
//! A controller of one's own in Rust, on the runtime's controller trait,
//! runs the same way.

use maglev_tests::{
    assert_nothing_left, assert_refused, bin_dir, pids_where, read_events, read_recording, run_ok,
    scratch, supervisor, unique_name, wait_exit, wait_for, window,
};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn example(name: &str) -> String {
    repo()
        .join("examples/python")
        .join(name)
        .display()
        .to_string()
}

/// The PyPI `iceoryx2` package is what the helper stands on (`.ci/run`
/// installs it).
fn require_python_iceoryx2() {
    let ok = Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "python3 cannot import iceoryx2: `pip install iceoryx2==0.10.0` (.ci/run does)"
    );
}

/// The suspension's design values as a law file, in `dir`.
fn law_file(dir: &Path) -> PathBuf {
    let k = dir.join("k.toml");
    let out = supervisor(&[
        "design",
        "--rig",
        "suspension",
        "--out",
        k.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "design --out: {out:?}");
    k
}

/// A lock-step run of the suspension with `args` and then `extra`,
/// recorded as `dir/TAG.csv`.
fn record(dir: &Path, tag: &str, args: &[&str], extra: &[&str]) -> PathBuf {
    let csv = dir.join(format!("{tag}.csv"));
    let mut all = vec!["--rig", "suspension", "--clock", "lockstep"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--record", csv.to_str().expect("utf-8")]);
    all.extend_from_slice(extra);
    run_ok(&unique_name(&format!("x{tag}")), &all);
    csv
}

#[test]
fn the_python_port_of_the_suspension_law_records_the_built_in_bytes_in_lockstep() {
    let _alone = maglev_tests::alone();
    require_python_iceoryx2();
    let dir = scratch("ext-bytes");
    let k = law_file(&dir);
    let cmd = format!("python3 {} {}", example("suspension_law.py"), k.display());
    let args = ["--duration", "1", "--reference", "square:6mm:0.75mm:2Hz"];
    let files: Vec<Vec<u8>> = [("bi", vec![]), ("py", vec!["--controller-cmd", &cmd])]
        .iter()
        .map(|(tag, extra)| std::fs::read(record(&dir, tag, &args, extra)).expect("recording"))
        .collect();
    assert!(
        files[0].len() > 1000 && files[0] == files[1],
        "the Python port records other bytes than the built-in law"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The port again, its commands 2000..2050 NaN: the plant applies the safe
/// state, the run records a `refused` event and one when the commands are
/// good again, and goes on to hold the gap.
#[test]
fn a_nan_from_an_external_controller_gets_the_safe_state_and_an_event() {
    let _alone = maglev_tests::alone();
    require_python_iceoryx2();
    let dir = scratch("ext-nan");
    let k = law_file(&dir);
    let script = dir.join("nan_controller.py");
    std::fs::write(
        &script,
        format!(
            "import math, runpy, sys\nsys.path.insert(0, {python:?})\nimport maglev_controller\n\
             run = maglev_controller.run\n\
             def nan_run(step, stack=None):\n    def nan_step(m, d, c):\n        step(m, d, c)\n        \
             if 2000 <= m.seq < 2050:\n            c.voltage_v = math.nan\n    return run(nan_step, stack)\n\
             maglev_controller.run = nan_run\nsys.argv = ['suspension_law.py', {k:?}]\n\
             runpy.run_path({law:?}, run_name='__main__')\n",
            python = repo().join("python").display().to_string(),
            k = k.display().to_string(),
            law = example("suspension_law.py"),
        ),
    )
    .expect("write the script");
    let csv = dir.join("nan.csv");
    let cmd = format!("python3 {}", script.display());
    let out = run_ok(
        &unique_name("xnan"),
        &[
            "--rig",
            "suspension",
            "--clock",
            "lockstep",
            "--duration",
            "1.5",
            "--record",
            csv.to_str().expect("utf-8"),
            "--controller-cmd",
            &cmd,
            "--json",
        ],
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("--json");
    assert_eq!(summary["refused_commands"], 50, "{summary}");
    let ev = read_events(&csv);
    let refused: Vec<_> = ev.iter().filter(|e| e.1 == "control-proc").collect();
    assert_eq!(refused.len(), 2, "{ev:?}");
    assert!(
        refused[0]
            .2
            .starts_with("command 2000 refused: its voltage_v is NaN")
            && (refused[0].0 - 0.4).abs() < 1e-9,
        "{ev:?}"
    );
    assert!(
        refused[1]
            .2
            .starts_with("commands good again from 2050: 50 refused"),
        "{ev:?}"
    );
    let rec = read_recording(&csv);
    // The chopper latches its safe state at its next period (2 ms).
    let safe = window(&rec, "amp_safe", 0.4, 0.412);
    assert!(safe.contains(&1.0), "the amplifier never went safe");
    assert!(window(&rec, "amp_safe", 0.3, 0.4).iter().all(|s| *s == 0.0));
    let late = window(&rec, "gap_m", 1.3, 1.5);
    assert!(
        late.iter().all(|g| (g - 6e-3).abs() < 0.05e-3),
        "the gap did not come back to 6 mm: {:?}",
        late.first()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_python_pd_from_the_interface_centres_the_push_pull_rotor() {
    let _alone = maglev_tests::alone();
    require_python_iceoryx2();
    let dir = scratch("ext-pd");
    let csv = dir.join("pd.csv");
    let cmd = format!("python3 {}", example("pushpull_pd.py"));
    run_ok(
        &unique_name("xpd"),
        &[
            "--rig",
            "pushpull",
            "--clock",
            "lockstep",
            "--duration",
            "1",
            "--record",
            csv.to_str().expect("utf-8"),
            "--controller-cmd",
            &cmd,
        ],
    );
    let rec = read_recording(&csv);
    let x = window(&rec, "x_m", 0.3, 1.0);
    let worst = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(worst < 5e-6, "the rotor is {worst:e} m off centre");
    assert!(window(&rec, "amp_safe", 0.3, 1.0).iter().all(|s| *s == 0.0));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A controller of one's own in Rust (`maglev-runtime/examples/own_controller.rs`,
/// built by `cargo test`): Table 2's law with an integral of the gap error
/// brings the gap back to 6 mm under a 2 N force, where the built-in law
/// holds it 0.7 mm off.
#[test]
fn a_rust_controller_of_ones_own_removes_the_offset_a_force_leaves() {
    let _alone = maglev_tests::alone();
    let bin = bin_dir().join("examples/own_controller");
    assert!(
        bin.is_file(),
        "{} is missing: `cargo build --release --example own_controller` (`cargo test` builds it)",
        bin.display()
    );
    let dir = scratch("ext-own");
    let args = ["--duration", "3", "--force", "step:0N:2N@1s"];
    let own = vec!["--controller-cmd", bin.to_str().expect("utf-8")];
    let after: Vec<f64> = [("ob", vec![]), ("ow", own)]
        .iter()
        .map(|(tag, extra)| {
            let rec = read_recording(&record(&dir, tag, &args, extra));
            let gap = window(&rec, "gap_m", 2.5, 3.0);
            gap.iter().sum::<f64>() / gap.len() as f64
        })
        .collect();
    assert!(
        after[0] - 6e-3 > 0.5e-3,
        "the built-in law's offset under 2 N: {} m",
        after[0]
    );
    assert!(
        (after[1] - 6e-3).abs() < 0.01e-3,
        "the integral leaves the gap at {} m",
        after[1]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_controller_command_is_refused_where_it_cannot_run() {
    let _alone = maglev_tests::alone();
    assert_refused(
        &["run", "--clock", "sim", "--controller-cmd", "python3 x.py"],
        "--controller-cmd: a --clock sim run is one process",
    );
    assert_refused(
        &[
            "run",
            "--clock",
            "lockstep",
            "--controller-cmd",
            "python3 x.py",
            "--controller",
            "k.toml",
        ],
        "--controller-cmd and --controller",
    );
    assert_refused(
        &["run", "--clock", "lockstep", "--controller-cmd", " "],
        "--controller-cmd: the command is empty",
    );
}

/// A command that dies before its handshake fails the start, naming it.
#[test]
fn a_controller_command_that_dies_at_once_fails_the_start() {
    let _alone = maglev_tests::alone();
    let name = unique_name("xdie");
    let out = supervisor(&[
        "run",
        "--name",
        &name,
        "--rt",
        "off",
        "--clock",
        "lockstep",
        "--duration",
        "1",
        "--controller-cmd",
        "exit 7",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("control-proc exited while starting (exit status: 7)"),
        "{err}"
    );
    assert_nothing_left(&name);
}

/// Real time: kill -9 of the Python controller; the supervisor puts the
/// amplifier in its safe state (its watchdog), restarts it, and the gap
/// comes back to 6 mm.
#[test]
fn kill_9_of_a_python_controller_restarts_it_and_the_gap_comes_back() {
    let _alone = maglev_tests::alone();
    require_python_iceoryx2();
    let dir = scratch("ext-kill");
    let k = law_file(&dir);
    let csv = dir.join("rt.csv");
    let name = unique_name("xkill");
    let cmd = format!("python3 {} {}", example("suspension_law.py"), k.display());
    let mut sup = Command::new(bin_dir().join("supervisor"))
        .args([
            "run",
            "--name",
            &name,
            "--rig",
            "suspension",
            "--duration",
            "6",
        ])
        .args([
            "--record",
            csv.to_str().expect("utf-8"),
            "--controller-cmd",
            &cmd,
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start supervisor");
    let key = k.display().to_string();
    let controllers = || pids_where(|words| words.contains(&key));
    assert!(
        maglev_tests::wait_rig_time(&name, 2.0, Duration::from_secs(120)),
        "the run did not reach 2 s"
    );
    let first = controllers();
    assert_eq!(first.len(), 1, "one controller process: {first:?}");
    // Its place is the command's: no file is switched to there.
    let said = supervisor(&["ctl", "--name", &name, "controller"]);
    assert!(
        String::from_utf8_lossy(&said.stdout).contains("the controller command `python3"),
        "{said:?}"
    );
    let load = supervisor(&["ctl", "--name", &name, "controller", "load", &key]);
    assert!(
        !load.status.success()
            && String::from_utf8_lossy(&load.stderr).contains("control-proc's place is"),
        "{load:?}"
    );
    // SAFETY: SIGKILL to this test's own controller process.
    unsafe { libc::kill(first[0] as libc::pid_t, libc::SIGKILL) };
    assert!(
        wait_for(
            || controllers().iter().any(|p| *p != first[0]),
            Duration::from_secs(60)
        ),
        "no new controller process"
    );
    let status = wait_exit(&mut sup, Duration::from_secs(120));
    let mut err = String::new();
    if let Some(mut e) = sup.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    assert!(status.success(), "{err}");
    assert!(controllers().is_empty(), "the controller outlived the run");
    assert_nothing_left(&name);
    let ev = read_events(&csv);
    let of = |what: &str| {
        ev.iter()
            .find(|e| e.1 == "control-proc" && e.2.starts_with(what))
            .unwrap_or_else(|| panic!("no {what} of the controller: {ev:?}"))
            .0
    };
    let (exited, recovered) = (of("exited"), of("recovered"));
    assert!(exited < recovered, "{ev:?}");
    let rec = read_recording(&csv);
    // Without commands the amplifier's watchdog takes its safe state.
    assert!(
        window(&rec, "amp_safe", exited, recovered).contains(&1.0),
        "no safe state between the kill ({exited} s) and the recovery ({recovered} s)"
    );
    let after = window(&rec, "gap_m", recovered + 1.0, recovered + 1.5);
    let worst = after.iter().fold(0.0f64, |m, g| m.max((g - 6e-3).abs()));
    assert!(
        worst < 0.1e-3,
        "the gap is {worst:e} m off 6 mm 1 s after the restart; events {ev:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

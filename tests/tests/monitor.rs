//! `supervisor monitor` follows a running stack without disturbing it:
//! `--json` prints one object per telemetry sample, the terminal UI (under
//! tmux) shows the stack and its processes and keeps changing, q quits it,
//! and the stack still stops cleanly afterwards with nothing left behind.

use maglev_tests::{
    assert_nothing_left, bin_dir, require_tmux, scratch, unique_name, wait_for, Tmux,
};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn wait_exit(child: &mut Child, timeout: Duration, what: &str) -> ExitStatus {
    let mut status = None;
    let exited = wait_for(
        || {
            status = child.try_wait().ok().flatten();
            status.is_some()
        },
        timeout,
    );
    assert!(exited, "{what} did not exit within {timeout:?}");
    status.expect("exit status")
}

fn sigterm(child: &Child) {
    // SAFETY: signalling a child process we started.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
}

/// The supervisor of the test's stack; SIGTERMed and reaped on drop, so a
/// failing assertion leaves no stack running.
struct Stack {
    child: Child,
    name: String,
    stderr: PathBuf,
}

impl Stack {
    fn start(name: &str, dir: &Path) -> Stack {
        let stderr = dir.join("supervisor.stderr");
        let child = Command::new(bin_dir().join("supervisor"))
            .args(["run", "--name", name, "--clock", "lockstep", "--rt", "off"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).expect("stderr file"))
            .spawn()
            .expect("start supervisor");
        Stack {
            child,
            name: name.to_string(),
            stderr,
        }
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Fails with the supervisor's messages if it has exited.
    fn assert_running(&mut self) {
        if let Ok(Some(status)) = self.child.try_wait() {
            panic!(
                "supervisor run --name {} exited with {status}: {}",
                self.name,
                self.stderr()
            );
        }
    }
}

impl Drop for Stack {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            sigterm(&self.child);
            let end = Instant::now() + Duration::from_secs(10);
            while Instant::now() < end {
                if let Ok(Some(_)) = self.child.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// `supervisor monitor --name NAME --json` for about `for_` after its first
/// line, then SIGTERM: its lines, and its exit status.
/// Reads `monitor --json` until it has printed `min_lines` (or for 60 s, on
/// a machine too loaded for that), then stops it.
fn json_monitor(name: &str, min_lines: usize) -> (Vec<String>, ExitStatus, String) {
    let mut mon = Command::new(bin_dir().join("supervisor"))
        .args(["monitor", "--name", name, "--json"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start supervisor monitor --json");
    let stdout = mon.stdout.take().expect("monitor stdout");
    let stderr = mon.stderr.take().expect("monitor stderr");
    let (tx, rx) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let errors = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut BufReader::new(stderr), &mut s);
        s
    });
    let mut lines = vec![];
    // The stack may still be starting: the monitor waits up to 5 s for it.
    if let Ok(first) = rx.recv_timeout(Duration::from_secs(10)) {
        lines.push(first);
        let end = Instant::now() + Duration::from_secs(60);
        while lines.len() < min_lines {
            let Some(left) = end.checked_duration_since(Instant::now()) else {
                break;
            };
            match rx.recv_timeout(left) {
                Ok(line) => lines.push(line),
                Err(mpsc::RecvTimeoutError::Timeout) => break,
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
        }
    }
    sigterm(&mon);
    let status = wait_exit(
        &mut mon,
        Duration::from_secs(5),
        "supervisor monitor --json",
    );
    let _ = reader.join();
    lines.extend(rx.try_iter());
    let errors = errors.join().unwrap_or_default();
    (lines, status, errors)
}

#[test]
fn monitor_follows_a_running_stack_in_json_and_in_the_terminal() {
    require_tmux();
    let name = unique_name("mon");
    let dir = scratch("mon");
    let mut stack = Stack::start(&name, &dir);
    // The monitor gives a stack 5 s to publish; a loaded host may take
    // longer to start one, which is not what this test is about.
    assert!(
        maglev_tests::wait_rig_time(&name, 0.0, Duration::from_secs(60)),
        "the stack did not answer status within 60 s: {}",
        stack.stderr()
    );

    // (a) --json: one object per line, time going forward.
    let (lines, status, errors) = json_monitor(&name, 10);
    stack.assert_running();
    assert!(
        status.success(),
        "monitor --json on SIGTERM gave {status}: {errors}"
    );
    assert!(
        lines.len() >= 10,
        "monitor --json printed {} lines in 60 s: {errors}\nsupervisor: {}",
        lines.len(),
        stack.stderr()
    );
    let mut last_t = f64::NEG_INFINITY;
    for line in &lines {
        let v: serde_json::Value =
            serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"));
        let t = v["t_s"]
            .as_f64()
            .unwrap_or_else(|| panic!("no t_s: {line}"));
        assert!(t > last_t, "t_s went from {last_t} to {t}");
        last_t = t;
        let gap = v["gap_m"].as_f64().unwrap_or(f64::NAN);
        assert!(gap.is_finite(), "gap_m not finite: {line}");
        let procs = v["procs"]
            .as_array()
            .unwrap_or_else(|| panic!("no procs: {line}"));
        let names: Vec<&str> = procs.iter().filter_map(|p| p["name"].as_str()).collect();
        assert_eq!(
            names,
            ["plant-proc", "sensor-proc", "control-proc"],
            "{line}"
        );
        assert!(v["latency"]["loops.plant.wakeup"].is_object(), "{line}");
    }

    // (b) the terminal UI under tmux: it shows the stack, keeps changing,
    // and q ends it (exit 0).
    let tmux = Tmux::new("mon");
    let rc_file = dir.join("tui.rc");
    let err_file = dir.join("tui.stderr");
    let shell = format!(
        "'{}' monitor --name {name} 2>'{}'; echo $? >'{}'",
        bin_dir().join("supervisor").display(),
        err_file.display(),
        rc_file.display()
    );
    tmux.start(&shell);
    let tui_errors = || std::fs::read_to_string(&err_file).unwrap_or_default();
    let mut first = String::new();
    let shown = wait_for(
        || {
            first = tmux.capture();
            first.contains("plant-proc") && first.contains(&name)
        },
        Duration::from_secs(30),
    );
    assert!(
        shown,
        "the monitor never showed stack {name} and plant-proc; pane:\n{first}\nstderr: {}",
        tui_errors()
    );
    let mut second = String::new();
    let changed = wait_for(
        || {
            second = tmux.capture();
            second != first
        },
        Duration::from_secs(30),
    );
    assert!(second.contains("plant-proc"), "pane:\n{second}");
    assert!(changed, "the monitor's screen did not change in 30 s");
    stack.assert_running();

    let out = tmux.cmd(&["send-keys", "-t", &tmux.session, "q"]);
    assert!(out.status.success(), "tmux send-keys failed");
    assert!(
        wait_for(|| !tmux.alive(), Duration::from_secs(5)),
        "q did not end the monitor; pane:\n{}",
        tmux.capture()
    );
    let rc = std::fs::read_to_string(&rc_file).unwrap_or_default();
    assert_eq!(
        rc.trim(),
        "0",
        "the monitor exited with {rc:?}: {}",
        tui_errors()
    );

    // (c) the stack ran on undisturbed and stops cleanly.
    stack.assert_running();
    sigterm(&stack.child);
    let status = wait_exit(&mut stack.child, Duration::from_secs(10), "the supervisor");
    assert!(
        status.success(),
        "SIGTERM gave {status}: {}",
        stack.stderr()
    );
    assert_nothing_left(&name);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn monitor_of_a_stack_that_is_not_running_fails_clearly_and_leaves_nothing() {
    let name = unique_name("mon-none");
    let started = Instant::now();
    let out = Command::new(bin_dir().join("supervisor"))
        .args(["monitor", "--name", &name, "--json"])
        .stdin(Stdio::null())
        .output()
        .expect("start supervisor monitor");
    let stderr = String::from_utf8_lossy(&out.stderr);
    // No such stack: exit 4.
    assert_eq!(out.status.code(), Some(4), "stderr: {stderr}");
    assert!(out.stdout.is_empty());
    assert!(
        stderr.contains(&format!("no telemetry from stack {name}"))
            && stderr.contains(&format!("supervisor run --name {name}")),
        "stderr: {stderr}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(15),
        "took {:?}",
        started.elapsed()
    );
    assert_nothing_left(&name);
}

/// Monitors must not change the run: a lock-step run with 50 monitors
/// attaching and detaching, and one held stopped (SIGSTOP) for 5 s, records
/// exactly what the same run records alone, and it still finishes. Both
/// runs go on until `ctl stop` (lock-step is far faster than the churn's
/// 5 s of wall time, and a monitor killed after its stack ended would
/// leave its own files), so the recordings agree on the rows both have.
#[test]
fn monitors_coming_going_and_stopped_change_nothing() {
    let dir = maglev_tests::scratch("mon-churn");
    let run = |tag: &str, churn: bool| -> Vec<u8> {
        let name = maglev_tests::unique_name(tag);
        let csv = dir.join(format!("{tag}.csv"));
        let mut sup = std::process::Command::new(maglev_tests::bin_dir().join("supervisor"))
            .args([
                "run", "--name", &name, "--clock", "lockstep", "--rt", "off", "--seed", "3",
            ])
            .args([
                "--reference",
                "square:6mm:0.5mm:1Hz",
                "--record",
                csv.to_str().unwrap(),
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("start supervisor");
        if churn {
            let monitor = || {
                std::process::Command::new(maglev_tests::bin_dir().join("supervisor"))
                    .args(["monitor", "--name", &name, "--json"])
                    .stdout(std::process::Stdio::null())
                    .stderr(std::process::Stdio::null())
                    .spawn()
                    .expect("start monitor")
            };
            let mut stopped = monitor();
            std::thread::sleep(std::time::Duration::from_millis(300));
            // SAFETY: signals to a monitor this test started.
            unsafe { libc::kill(stopped.id() as libc::pid_t, libc::SIGSTOP) };
            let t0 = std::time::Instant::now();
            for _ in 0..50 {
                let mut m = monitor();
                std::thread::sleep(std::time::Duration::from_millis(40));
                let _ = m.kill();
                let _ = m.wait();
            }
            while t0.elapsed() < std::time::Duration::from_secs(5) {
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            unsafe { libc::kill(stopped.id() as libc::pid_t, libc::SIGCONT) };
            let _ = stopped.kill();
            let _ = stopped.wait();
        } else {
            std::thread::sleep(std::time::Duration::from_secs(2));
        }
        // Rows enough to compare, however slow a loaded machine makes the
        // run (the recorder writes in chunks: these are on disk).
        let on_disk =
            || std::fs::read(&csv).map_or(0, |b| b.iter().filter(|c| **c == b'\n').count());
        assert!(
            maglev_tests::wait_for(|| on_disk() > 10_001, std::time::Duration::from_secs(300)),
            "{tag}: fewer than 10000 rows recorded in 300 s"
        );
        assert!(
            sup.try_wait().expect("try_wait").is_none(),
            "{tag}: the run ended before it was stopped"
        );
        maglev_tests::supervisor_ok(&["ctl", "--name", &name, "stop"]);
        let status = sup.wait().expect("wait");
        assert!(status.success(), "{tag}: the run failed");
        maglev_tests::assert_nothing_left(&name);
        std::fs::read(&csv).expect("recording")
    };
    let alone = run("mon-alone", false);
    let watched = run("mon-watched", true);
    // The rows both runs recorded (each stops at a row boundary).
    let (common, same) = maglev_tests::common_rows(&alone, &watched);
    assert!(common > 10_000, "only {common} rows in common");
    assert!(same, "monitors changed the recording");
}

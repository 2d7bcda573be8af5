//! `supervisor ctl` against a running stack: every command, every refusal,
//! and that a refusal changes nothing.

use maglev_tests::{assert_nothing_left, bin_dir, into_closed_pipe, supervisor, unique_name};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn ctl(name: &str, words: &[&str]) -> (bool, String, String) {
    let mut args = vec!["ctl", "--name", name];
    args.extend_from_slice(words);
    let out = supervisor(&args);
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

fn wait_until(mut f: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + Duration::from_secs(10);
    while Instant::now() < end {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

#[test]
fn commands_and_refusals() {
    let name = unique_name("ctl");
    let mut sup = Command::new(bin_dir().join("supervisor"))
        .args(["run", "--name", &name, "--clock", "lockstep", "--rt", "off"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start supervisor");
    assert!(
        wait_until(|| ctl(&name, &["status"]).0),
        "the stack never answered status"
    );
    let (ok, text, _) = ctl(&name, &["status"]);
    assert!(
        ok && text.contains("plant-proc") && text.contains("reference 6.000 mm"),
        "{text}"
    );
    // No command panics on a closed pipe: the output is dropped, the exit
    // code is the command's own.
    for args in [
        vec!["ctl", "--name", &name, "status"],
        vec!["design", "--rig", "suspension"],
        vec!["design", "--rig", "suspension", "--json"],
    ] {
        let out = into_closed_pipe(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.success() && !err.contains("panicked"),
            "{args:?}: {:?} {err}",
            out.status
        );
    }

    let (ok, text, err) = ctl(&name, &["setpoint", "5.5mm"]);
    assert!(ok, "{err}");
    assert!(text.contains("5.500 mm"), "{text}");
    let (ok, _, err) = ctl(&name, &["force", "1.5N"]);
    assert!(ok, "{err}");
    // The rig follows: the status reports the new reference and force.
    assert!(wait_until(|| {
        let t = ctl(&name, &["status"]).1;
        t.contains("reference 5.500 mm (set by ctl)") && t.contains("force 1.50 N")
    }));

    for (words, says) in [
        (vec!["setpoint", "13mm"], "outside the gap"),
        (vec!["setpoint", "0.1mm"], "outside the gap"),
        (vec!["setpoint", "5.5"], "length"),
        (vec!["setpoint", "NaNmm"], "not finite"),
        (vec!["force", "abc"], "force"),
        (vec!["force", "1000N"], "exceeds"),
        (vec!["jump"], "unknown command"),
        (vec!["restart", "nosuch-proc"], "unknown process"),
        (
            vec!["restart", "control-proc"],
            "lock-step run cannot restart",
        ),
        (vec![], "no command"),
    ] {
        let (ok, _, err) = ctl(&name, &words);
        assert!(!ok, "{words:?} was accepted");
        assert!(err.contains(says), "{words:?}: {err}");
    }
    // Nothing changed by the refusals.
    let text = ctl(&name, &["status"]).1;
    assert!(
        text.contains("reference 5.500 mm") && text.contains("force 1.50 N"),
        "{text}"
    );

    let (ok, text, _) = ctl(&name, &["stop"]);
    assert!(ok && text.contains("stopping"));
    let end = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(st) = sup.try_wait().expect("wait") {
            break st;
        }
        assert!(Instant::now() < end, "the supervisor did not stop");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success());
    assert_nothing_left(&name);
}

#[test]
fn a_stack_that_is_not_running_is_named_and_nothing_is_created() {
    let name = unique_name("ctl-none");
    let (ok, _, err) = ctl(&name, &["status"]);
    assert!(!ok);
    assert!(
        err.contains("no stack named") && err.contains(&name),
        "{err}"
    );
    assert_nothing_left(&name);
}

#[test]
fn a_daemon_detaches_writes_its_pid_file_and_stops_on_request() {
    let name = unique_name("dmn");
    let _stop = maglev_tests::StopOnDrop(name.clone());
    let pid_file = std::env::temp_dir().join(format!("maglev-test-{name}.pid"));
    let out = supervisor(&[
        "run",
        "--daemon",
        "--name",
        &name,
        "--clock",
        "lockstep",
        "--rt",
        "off",
        "--pid-file",
        pid_file.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("runs detached"));
    assert!(
        wait_until(|| ctl(&name, &["status"]).0),
        "the daemon never answered"
    );
    let pid: i32 = std::fs::read_to_string(&pid_file)
        .expect("pid file")
        .trim()
        .parse()
        .expect("a pid");
    // SAFETY: signal 0 only checks that the process exists.
    assert_eq!(
        unsafe { libc::kill(pid, 0) },
        0,
        "the daemon's pid is not alive"
    );
    assert!(ctl(&name, &["stop"]).0);
    assert!(
        wait_until(|| !pid_file.exists()),
        "the pid file outlived the daemon"
    );
    assert!(
        wait_until(|| unsafe { libc::kill(pid, 0) } != 0),
        "the daemon did not exit"
    );
    assert_nothing_left(&name);
    // The log stays for `supervisor logs`; the test's own goes.
    let _ = std::fs::remove_file(format!("/tmp/maglev/{name}.log"));
}

/// One name, one stack, detached too: a second `run --daemon` of a running
/// daemon's name is refused (exit 1) with the first one's pid, and the
/// first one goes on untouched: its pid file, its log and its recording.
/// A daemon whose stack cannot start fails in the foreground with the
/// detached supervisor's own error and exit code.
#[test]
fn a_second_daemon_of_a_name_is_refused_and_a_failed_start_is_reported() {
    let name = unique_name("dmn2");
    let _stop = maglev_tests::StopOnDrop(name.clone());
    let dir = maglev_tests::scratch("dmn2");
    let csv = dir.join("first.csv");
    let pid_file = dir.join("first.pid");
    let daemon = |extra: &[&str]| {
        let mut args = vec!["run", "--daemon", "--name", &name, "--clock", "lockstep"];
        args.extend(["--rt", "off"]);
        args.extend_from_slice(extra);
        supervisor(&args)
    };
    let first = daemon(&[
        "--record",
        csv.to_str().unwrap(),
        "--pid-file",
        pid_file.to_str().unwrap(),
    ]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    // It returns once the stack runs: ctl answers at once.
    assert!(
        ctl(&name, &["status"]).0,
        "the daemon did not run when run --daemon returned"
    );
    let pid = std::fs::read_to_string(&pid_file).expect("pid file");
    let log = std::path::PathBuf::from(format!("/tmp/maglev/{name}.log"));
    let log_before = std::fs::metadata(&log).map(|m| m.len()).unwrap_or(0);

    let second = daemon(&[]);
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("is run by supervisor pid {}", pid.trim())),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&pid_file).expect("pid file"), pid);
    assert!(std::fs::metadata(&log).map(|m| m.len()).unwrap_or(0) >= log_before);
    assert!(ctl(&name, &["stop"]).0);
    assert!(
        wait_until(|| !pid_file.exists()),
        "the first daemon did not end"
    );
    let rec = maglev_tests::read_recording(&csv);
    assert!(maglev_tests::column(&rec, "t_s").len() > 10);
    assert_nothing_left(&name);

    // A recording that cannot be written: the detached supervisor's error,
    // and its exit code (1, refused input), from `run --daemon` itself.
    let bad = daemon(&["--record", "/nonexistent/dir/r.csv"]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the detached supervisor ended before its stack ran")
            && err.contains("/nonexistent/dir"),
        "{err}"
    );
    assert_nothing_left(&name);
    let _ = std::fs::remove_file(&log);
}

/// Two `run --daemon` of one name started at the same instant: one runs,
/// the other is refused with the running one's pid, and the pid file and
/// the log (both 0600) are the running one's. A log another user put in
/// the name's place is refused, naming its owner, and left as it is.
#[test]
fn daemons_started_together_leave_one_owner_and_a_squatted_log_is_refused() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let name = unique_name("dmn3");
    let _stop = maglev_tests::StopOnDrop(name.clone());
    let start = || {
        Command::new(bin_dir().join("supervisor"))
            .args(["run", "--daemon", "--name", &name, "--clock", "lockstep"])
            .args(["--rt", "off"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("supervisor run --daemon")
    };
    let (a, b) = (start(), start());
    let starters = [a.id(), b.id()];
    let outs = [a, b].map(|c| c.wait_with_output().expect("run --daemon"));
    let codes: Vec<Option<i32>> = outs.iter().map(|o| o.status.code()).collect();
    let said = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        codes.contains(&Some(0)) && codes.contains(&Some(1)),
        "{codes:?}: {} | {}",
        said(&outs[0]),
        said(&outs[1])
    );
    let pid_file = std::path::PathBuf::from(format!("/tmp/maglev/{name}.pid"));
    let log = std::path::PathBuf::from(format!("/tmp/maglev/{name}.log"));
    let pid = std::fs::read_to_string(&pid_file).expect("pid file");
    // The refusal names the running supervisor, or, in the moment before
    // it has started, the command starting it.
    let refused = outs
        .iter()
        .position(|o| o.status.code() == Some(1))
        .unwrap();
    let holders = [pid.trim().to_string(), starters[1 - refused].to_string()];
    assert!(
        holders
            .iter()
            .any(|p| said(&outs[refused]).contains(&format!("is run by supervisor pid {p}"))),
        "{holders:?}: {}",
        said(&outs[refused])
    );
    for f in [&pid_file, &log] {
        let mode = std::fs::metadata(f)
            .expect("daemon file")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600, "{}", f.display());
    }
    assert!(ctl(&name, &["status"]).0, "the running one does not answer");
    assert!(ctl(&name, &["stop"]).0);
    assert!(wait_until(|| !pid_file.exists()), "the daemon did not end");
    assert_nothing_left(&name);
    std::fs::remove_file(&log).expect("the log");

    // Root can hand the file to another user; others cannot test this.
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return;
    }
    std::fs::write(&log, b"not yours\n").expect("squatted log");
    std::os::unix::fs::chown(&log, Some(65534), Some(65534)).expect("chown");
    let out = Command::new(bin_dir().join("supervisor"))
        .args(["run", "--daemon", "--name", &name, "--clock", "lockstep"])
        .args(["--rt", "off"])
        .output()
        .expect("run --daemon");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("uid 65534"), "{err}");
    assert_eq!(std::fs::read(&log).expect("log"), b"not yours\n");
    assert_eq!(std::fs::metadata(&log).expect("log").uid(), 65534);
    let logs = supervisor(&["logs", "--name", &name]);
    assert_ne!(logs.status.code(), Some(0));
    assert!(
        String::from_utf8_lossy(&logs.stderr).contains("uid 65534"),
        "{}",
        String::from_utf8_lossy(&logs.stderr)
    );
    std::fs::remove_file(&log).expect("the squatted log");
    assert_nothing_left(&name);
}

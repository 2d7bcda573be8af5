//! How a stack ends: on SIGTERM it stops cleanly; when one of its processes
//! is killed it stops with an error naming it. Either way nothing of the
//! stack remains and no child outlives it.

use maglev_tests::{
    assert_nothing_left, bin_dir, children_of, pid_of, poll_every, unique_name, wait_exit,
    wait_for, STATUS_POLL,
};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn start(name: &str, clock: &str) -> Child {
    start_with(name, &["--clock", clock])
}

/// `supervisor run --name NAME --rt off EXTRA…`, its stderr piped.
fn start_with(name: &str, extra: &[&str]) -> Child {
    Command::new(bin_dir().join("supervisor"))
        .args(["run", "--name", name, "--rt", "off"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start supervisor")
}

/// Waits until stack `name` runs: its children are up and its
/// supervisor answers `ctl status` with a recorded row. A fault injected
/// earlier would hit a child still starting, which the run reports as a
/// failed start (exit 1), not as the run-time fault under test.
fn wait_running(name: &str) {
    assert!(
        wait_for(|| children_of(name).len() == 3, Duration::from_secs(30)),
        "children did not start"
    );
    assert!(
        maglev_tests::wait_rig_time(name, 0.0, Duration::from_secs(30)),
        "{name} did not answer status within 30 s"
    );
}

#[test]
fn sigterm_stops_the_stack_cleanly() {
    let _alone = maglev_tests::alone();
    for clock in ["lockstep", "realtime"] {
        let name = unique_name(&format!("term-{clock}"));
        let mut sup = start(&name, clock);
        assert!(
            wait_for(|| children_of(&name).len() == 3, Duration::from_secs(10)),
            "children did not start"
        );
        std::thread::sleep(Duration::from_millis(500));
        // SAFETY: signalling a child process we started.
        unsafe { libc::kill(sup.id() as libc::pid_t, libc::SIGTERM) };
        let status = wait_exit(&mut sup, Duration::from_secs(10));
        assert!(status.success(), "{clock}: SIGTERM gave {status}");
        assert!(
            children_of(&name).is_empty(),
            "{clock}: children outlived the supervisor"
        );
        assert_nothing_left(&name);
    }
}

/// A closed terminal (SIGHUP) or Ctrl-C (SIGINT) ends a recorded run as
/// SIGTERM does: exit 0, the children gone, nothing left, and the MCAP
/// recording finished (its summary written: `export` reads it).
#[test]
fn sighup_and_sigint_end_a_recorded_run_cleanly() {
    let _alone = maglev_tests::alone();
    let dir = maglev_tests::scratch("hangup");
    for (clock, sig, what) in [
        ("realtime", libc::SIGHUP, "SIGHUP"),
        ("lockstep", libc::SIGINT, "SIGINT"),
    ] {
        let name = unique_name(&format!("hup-{clock}"));
        let mcap = dir.join(format!("{clock}.mcap"));
        let mut sup = Command::new(bin_dir().join("supervisor"))
            .args([
                "run", "--name", &name, "--clock", clock, "--rt", "off", "--record",
            ])
            .arg(&mcap)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start supervisor");
        wait_running(&name);
        // SAFETY: signalling a child process we started.
        unsafe { libc::kill(sup.id() as libc::pid_t, sig) };
        let status = wait_exit(&mut sup, Duration::from_secs(20));
        assert!(status.success(), "{clock}: {what} gave {status}");
        assert!(
            children_of(&name).is_empty(),
            "{clock}: children outlived the supervisor"
        );
        assert_nothing_left(&name);
        let csv = dir.join(format!("{clock}.csv"));
        let out = maglev_tests::supervisor(&[
            "export",
            mcap.to_str().expect("utf-8"),
            "--csv",
            csv.to_str().expect("utf-8"),
        ]);
        assert!(
            out.status.success(),
            "{clock}: the recording after {what} is not complete: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            maglev_tests::read_recording(&csv).data.len() > 10,
            "{clock}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The events file of a CSV recording is written as each event comes: a
/// supervisor killed with -9 after a child's restart leaves the fault in
/// it, and the rows recorded before it in the CSV.
#[test]
fn a_kill_9_of_the_supervisor_keeps_the_events_so_far() {
    let _alone = maglev_tests::alone();
    let dir = maglev_tests::scratch("events-kept");
    let name = unique_name("evkept");
    let csv = dir.join("run.csv");
    let mut sup = Command::new(bin_dir().join("supervisor"))
        .args(["run", "--name", &name, "--rt", "off", "--record"])
        .arg(&csv)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start supervisor");
    wait_running(&name);
    signal(&name, "control-proc", libc::SIGKILL);
    let events = dir.join("run.events.csv");
    let restarted =
        || std::fs::read_to_string(&events).is_ok_and(|t| t.contains("control-proc,\"restarting"));
    assert!(
        wait_for(restarted, Duration::from_secs(20)),
        "no restart event on disk"
    );
    // SAFETY: a process this test started.
    unsafe { libc::kill(sup.id() as libc::pid_t, libc::SIGKILL) };
    let _ = wait_exit(&mut sup, Duration::from_secs(10));
    let text = std::fs::read_to_string(&events).expect("events file");
    assert!(text.starts_with("t_s,process,event\n"), "{text}");
    assert!(text.contains("control-proc,\"exited"), "{text}");
    // The rows recorded before each event reach the file with it.
    let rows = std::fs::read_to_string(&csv).expect("csv");
    assert!(
        rows.starts_with("t_s,") && rows.lines().count() >= 2,
        "{rows}"
    );
    // The children die with the supervisor; `clean` takes what it left.
    assert!(wait_for(
        || children_of(&name).is_empty(),
        Duration::from_secs(10)
    ));
    assert!(maglev_tests::supervisor(&["clean", "--name", &name])
        .status
        .success());
    assert_nothing_left(&name);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Children load the rig and controller files the run started with
/// (copies in the stack's root): deleting the user's rig file during a
/// run does not stop a killed child from coming back.
#[test]
fn a_restarted_child_runs_the_rig_the_run_started_with() {
    let _alone = maglev_tests::alone();
    let dir = maglev_tests::scratch("snapshot");
    let rig = dir.join("mine.toml");
    std::fs::write(&rig, maglev::rigs::pushpull::BUILT_IN_TEXT).expect("rig file");
    let name = unique_name("snap");
    let mut sup = Command::new(bin_dir().join("supervisor"))
        .args([
            "run",
            "--name",
            &name,
            "--rt",
            "off",
            "--duration",
            "20",
            "--rig",
        ])
        .arg(&rig)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start supervisor");
    wait_running(&name);
    std::fs::remove_file(&rig).expect("remove the rig file");
    let before = pid_of(&name, "control-proc");
    signal(&name, "control-proc", libc::SIGKILL);
    let back = || {
        children_of(&name).into_iter().any(|p| {
            p != before
                && std::fs::read(format!("/proc/{p}/cmdline"))
                    .is_ok_and(|c| String::from_utf8_lossy(&c).contains("control-proc"))
        }) && maglev_tests::status_value(&name, "t_s").is_some()
    };
    assert!(
        wait_for(back, Duration::from_secs(20)),
        "control-proc did not come back"
    );
    assert!(maglev_tests::supervisor(&["ctl", "--name", &name, "stop"])
        .status
        .success());
    let status = wait_exit(&mut sup, Duration::from_secs(20));
    assert!(status.success(), "{status}");
    assert_nothing_left(&name);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A recording that cannot be written (here, to a full device) ends the
/// run with exit 3, saying how many rows the file holds; the stack leaves
/// nothing behind.
#[test]
fn a_full_disk_ends_the_run_saying_what_the_recording_kept() {
    let dir = maglev_tests::scratch("full-disk");
    let csv = dir.join("full.csv");
    std::os::unix::fs::symlink("/dev/full", &csv).expect("symlink to /dev/full");
    let name = unique_name("fulldisk");
    let out = maglev_tests::supervisor(&[
        "run",
        "--name",
        &name,
        "--rt",
        "off",
        "--clock",
        "lockstep",
        "--duration",
        "0.5",
        "--record",
        csv.to_str().expect("utf-8"),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(err.contains("it holds at most the first"), "{err}");
    assert!(err.contains("of 2500 rows"), "{err}");
    assert_nothing_left(&name);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_child_ends_the_run_with_its_name_and_leaves_nothing() {
    let _alone = maglev_tests::alone();
    for victim in ["plant-proc", "sensor-proc", "control-proc"] {
        let name = unique_name(&format!("kill-{}", &victim[..4]));
        let mut sup = start(&name, "lockstep");
        wait_running(&name);
        let pid = pid_of(&name, victim);
        // SAFETY: SIGKILL to a process of this test's stack.
        unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
        let status = wait_exit(&mut sup, Duration::from_secs(10));
        let mut err = String::new();
        use std::io::Read;
        sup.stderr
            .take()
            .expect("stderr")
            .read_to_string(&mut err)
            .expect("read stderr");
        // The stack failed at run time: exit 3.
        assert_eq!(status.code(), Some(3), "{victim}: {err}");
        assert!(err.contains(victim), "{victim} not named: {err}");
        assert!(
            children_of(&name).is_empty(),
            "children outlived the supervisor"
        );
        assert_nothing_left(&name);
    }
}

#[test]
fn a_stopped_child_stalls_lockstep_with_a_message_naming_what_is_missing() {
    let _alone = maglev_tests::alone();
    let name = unique_name("stall");
    let mut sup = start(&name, "lockstep");
    wait_running(&name);
    let sensor = pid_of(&name, "sensor-proc");
    // SAFETY: SIGSTOP to a process of this test's stack.
    unsafe { libc::kill(sensor as libc::pid_t, libc::SIGSTOP) };
    let status = wait_exit(&mut sup, Duration::from_secs(20));
    let mut err = String::new();
    use std::io::Read;
    sup.stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut err)
        .expect("read stderr");
    assert_eq!(status.code(), Some(3), "{err}");
    assert!(
        err.contains("stalled") && err.contains("measurement"),
        "{err}"
    );
    assert!(
        children_of(&name).is_empty(),
        "children outlived the supervisor"
    );
    assert_nothing_left(&name);
}

/// A real-time run with a recording; `fault` runs once the mass levitates.
fn realtime_with_fault(
    tag: &str,
    fault: impl FnOnce(&str),
) -> (maglev::record::Recording, Vec<(f64, String, String)>) {
    let name = unique_name(tag);
    let dir = maglev_tests::scratch(tag);
    let csv = dir.join("run.csv");
    let mut sup = Command::new(bin_dir().join("supervisor"))
        .args(["run", "--name", &name, "--record", csv.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start supervisor");
    wait_running(&name);
    // Lift-off takes 0.12 s and settling about 0.3 s more. The fault waits
    // for 1.2 s of the recording and three polls in a row with the mass
    // within 0.1 mm of its 6 mm setpoint, not for the wall: a cold start or
    // a stalled host may delay the first tick by a large part of a second.
    let mut settled = 0;
    assert!(
        poll_every(
            STATUS_POLL,
            || {
                let up = maglev_tests::status_values(&name, &["t_s", "gap_m"])
                    .is_some_and(|v| v[0] >= 1.2 && (v[1] - 0.006).abs() < 0.1e-3);
                settled = if up { settled + 1 } else { 0 };
                settled == 3
            },
            Duration::from_secs(20)
        ),
        "the stack did not levitate at 6 mm after 1.2 s of rig time, within 20 s"
    );
    fault(&name);
    // The run goes on for 2.5 s of rig time after the fault, however long
    // a stalled host makes that, and is then stopped: recovery takes well
    // under that, and a run that ends while a child restarts is a failure.
    let t_fault = maglev_tests::status_value(&name, "t_s");
    if let Some(t_fault) = t_fault {
        maglev_tests::wait_rig_time(&name, t_fault + 2.5, Duration::from_secs(60));
    }
    let _ = maglev_tests::supervisor(&["ctl", "--name", &name, "stop"]);
    let status = wait_exit(&mut sup, Duration::from_secs(30));
    let mut err = String::new();
    use std::io::Read;
    sup.stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut err)
        .expect("read stderr");
    assert!(status.success(), "{err}");
    assert!(
        children_of(&name).is_empty(),
        "children outlived the supervisor"
    );
    assert_nothing_left(&name);
    let events_text = std::fs::read_to_string(dir.join("run.events.csv")).expect("events file");
    let events = events_text
        .lines()
        .skip(1)
        .map(|l| {
            let mut f = l.splitn(3, ',');
            let t: f64 = f.next().unwrap().parse().unwrap();
            (
                t,
                f.next().unwrap().to_string(),
                f.next().unwrap().trim_matches('"').to_string(),
            )
        })
        .collect();
    (maglev_tests::read_recording(&csv), events)
}

fn signal(name: &str, process: &str, sig: libc::c_int) {
    // SAFETY: a signal to a process of this test's stack.
    unsafe { libc::kill(pid_of(name, process) as libc::pid_t, sig) };
}

/// Mean gap over recording rows with t in [a, b).
fn mean_gap(rec: &maglev::record::Recording, a: f64, b: f64) -> f64 {
    let v = maglev_tests::window(rec, "gap_m", a, b);
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn kill_9_of_control_proc_is_safe_lands_restarts_and_relevitates() {
    let _alone = maglev_tests::alone();
    let (rec, events) =
        realtime_with_fault("k9ctl", |name| signal(name, "control-proc", libc::SIGKILL));
    let exited = events
        .iter()
        .find(|e| e.1 == "control-proc" && e.2.starts_with("exited"))
        .expect("exit event");
    assert!(
        events
            .iter()
            .any(|e| e.1 == "control-proc" && e.2.starts_with("restarting")),
        "{events:?}"
    );
    assert!(
        events
            .iter()
            .any(|e| e.1 == "control-proc" && e.2.starts_with("recovered")),
        "{events:?}"
    );
    let t = maglev_tests::column(&rec, "t_s");
    let cmd = maglev_tests::column(&rec, "command_v");
    let safe = maglev_tests::column(&rec, "amp_safe");
    let gap = maglev_tests::column(&rec, "gap_m");
    // The kill: the last command of the old controller, before its exit was seen.
    let last = (0..t.len())
        .rev()
        .find(|&i| t[i] < exited.0 && cmd[i].is_finite())
        .expect("commands before the kill");
    let t_kill = t[last];
    let before = mean_gap(&rec, t_kill - 0.3, t_kill);
    assert!(
        (before - 0.006).abs() < 0.3e-3,
        "not levitating before the kill: {before}"
    );
    // Safe within 2 chopper periods of plant time: at most 20 executed ticks (rows).
    let first_safe = (last..t.len())
        .find(|&i| safe[i] == 1.0)
        .expect("the chopper never went safe");
    assert!(
        first_safe - last <= 21,
        "safe only {} plant ticks after the last command",
        first_safe - last
    );
    // The mass comes down onto its support.
    assert!(
        gap[last..].iter().any(|g| *g >= 0.012),
        "the mass did not land"
    );
    // And is back within 0.3 mm of the setpoint within 1.5 s of the kill.
    let back = mean_gap(&rec, t_kill + 1.3, t_kill + 1.5);
    assert!(
        (back - 0.006).abs() < 0.3e-3,
        "1.5 s after the kill the gap is {back}"
    );
}

#[test]
fn kill_9_of_sensor_then_plant_is_detected_safe_restarted_relevitated() {
    let _alone = maglev_tests::alone();
    for victim in ["sensor-proc", "plant-proc"] {
        let (rec, events) = realtime_with_fault(&format!("k9{}", &victim[..4]), |name| {
            signal(name, victim, libc::SIGKILL)
        });
        let exited = events
            .iter()
            .find(|e| e.1 == victim && e.2.starts_with("exited"))
            .unwrap_or_else(|| panic!("{victim}: {events:?}"));
        assert!(
            events
                .iter()
                .any(|e| e.1 == victim && e.2.starts_with("recovered")),
            "{victim}: {events:?}"
        );
        let t_end = *maglev_tests::column(&rec, "t_s").last().unwrap();
        assert!(t_end > exited.0 + 1.5, "{victim}: the run ended too soon");
        let back = mean_gap(&rec, exited.0 + 1.3, exited.0 + 1.5);
        assert!(
            (back - 0.006).abs() < 0.3e-3,
            "{victim}: 1.5 s after the exit the gap is {back}"
        );
    }
}

#[test]
fn sigstop_of_control_proc_is_detected_as_stalled() {
    let _alone = maglev_tests::alone();
    let (_rec, events) = realtime_with_fault("stopctl", |name| {
        signal(name, "control-proc", libc::SIGSTOP)
    });
    assert!(
        events
            .iter()
            .any(|e| e.1 == "control-proc" && e.2.starts_with("stalled")),
        "{events:?}"
    );
    assert!(
        events
            .iter()
            .any(|e| e.1 == "control-proc" && e.2.starts_with("recovered")),
        "{events:?}"
    );
}

/// Events of `process` whose text starts with `what`.
fn count(events: &[(f64, String, String)], process: &str, what: &str) -> usize {
    events
        .iter()
        .filter(|e| e.1 == process && e.2.starts_with(what))
        .count()
}

#[test]
fn a_slow_restart_blames_nobody_but_the_slow_child() {
    let _alone = maglev_tests::alone();
    // The replacement controller is held stopped for 0.8 s right after
    // it is spawned: the others go on and are watched through it.
    let (_rec, events) = realtime_with_fault("slowctl", |name| {
        let old = pid_of(name, "control-proc");
        signal(name, "control-proc", libc::SIGKILL);
        let mut new = None;
        assert!(
            wait_for(
                || {
                    new = children_of(name).into_iter().find(|p| {
                        *p != old
                            && std::fs::read(format!("/proc/{p}/cmdline"))
                                .is_ok_and(|c| String::from_utf8_lossy(&c).contains("control-proc"))
                    });
                    new.is_some()
                },
                Duration::from_secs(5)
            ),
            "no new control-proc"
        );
        let pid = new.unwrap_or(0) as libc::pid_t;
        // SAFETY: signals to a process of this test's stack.
        unsafe { libc::kill(pid, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(800));
        unsafe { libc::kill(pid, libc::SIGCONT) };
    });
    for healthy in ["plant-proc", "sensor-proc"] {
        assert_eq!(count(&events, healthy, "stalled"), 0, "{events:?}");
        assert_eq!(count(&events, healthy, "exited"), 0, "{events:?}");
    }
    assert!(
        count(&events, "control-proc", "recovered") >= 1,
        "{events:?}"
    );
}

#[test]
fn a_stopped_sensor_is_blamed_and_the_controller_it_feeds_is_not() {
    let _alone = maglev_tests::alone();
    let (_rec, events) = realtime_with_fault("stopsen", |name| {
        let pid = pid_of(name, "sensor-proc") as libc::pid_t;
        // SAFETY: signals to a process of this test's stack.
        unsafe { libc::kill(pid, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_secs(2));
        // Killed as stalled by now; a late SIGCONT to it changes nothing.
        unsafe { libc::kill(pid, libc::SIGCONT) };
    });
    assert_eq!(count(&events, "sensor-proc", "stalled"), 1, "{events:?}");
    assert!(
        count(&events, "sensor-proc", "recovered") >= 1,
        "{events:?}"
    );
    for healthy in ["plant-proc", "control-proc"] {
        assert_eq!(count(&events, healthy, "stalled"), 0, "{events:?}");
        assert_eq!(count(&events, healthy, "exited"), 0, "{events:?}");
    }
}

/// Starts a lock-step stack `name`, then SIGKILLs its supervisor (and, with
/// `with_children`, its children first: their nodes are then dead ones,
/// for iceoryx2's clean-up); returns once no child of it is left.
fn kill_9_running_stack(name: &str, with_children: bool) {
    let mut sup = start(name, "lockstep");
    wait_running(name);
    if with_children {
        for pid in children_of(name) {
            // SAFETY: SIGKILL to a process of this test's stack.
            unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
        }
    }
    // SAFETY: SIGKILL to the supervisor this test started.
    unsafe { libc::kill(sup.id() as libc::pid_t, libc::SIGKILL) };
    let _ = sup.wait();
    // Its children follow it (parent-death signal).
    assert!(
        wait_for(|| children_of(name).is_empty(), Duration::from_secs(5)),
        "children outlived a killed supervisor"
    );
}

/// A short lock-step run of stack `name`, which must succeed and leave
/// nothing; its stderr.
fn next_start(name: &str) -> String {
    let out = maglev_tests::run_ok(name, &["--clock", "lockstep", "--duration", "0.2"]);
    String::from_utf8_lossy(&out.stderr).to_string()
}

#[test]
fn what_a_killed_supervisor_leaves_is_cleaned_by_clean_or_the_next_start() {
    let _alone = maglev_tests::alone();
    for how in ["clean", "next start"] {
        let name = unique_name(&format!("left-{}", &how[..4]));
        kill_9_running_stack(&name, false);
        let stack = maglev_bus::StackName::new(&name).unwrap();
        assert!(
            !maglev_bus::leftovers(&stack).is_empty(),
            "a SIGKILLed supervisor left nothing to clean?"
        );
        if how == "clean" {
            let out = maglev_tests::supervisor(&["clean", "--name", &name]);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
        } else {
            next_start(&name);
        }
        assert_nothing_left(&name);
    }
}

/// What of stack `name` is on disk, counted here rather than by the code
/// under test: files in /dev/shm with its prefix, files under its root at
/// any depth, and the root's directories (the root included).
fn on_disk(name: &str) -> (usize, usize, usize) {
    let stack = maglev_bus::StackName::new(name).expect("valid stack name");
    let prefix = stack.prefix();
    let shm = std::fs::read_dir(maglev_bus::stack::SHM_DIR)
        .expect("read /dev/shm")
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .count();
    let (mut files, mut dirs) = (0, 0);
    let mut todo = vec![stack.root_path()];
    while let Some(dir) = todo.pop() {
        let Ok(rd) = std::fs::read_dir(&dir) else {
            continue;
        };
        dirs += 1;
        for e in rd.flatten() {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                todo.push(e.path());
            } else {
                files += 1;
            }
        }
    }
    (shm, files, dirs)
}

/// The numbers of the supervisor's "removed what an earlier stack … left
/// behind (D dead nodes, F files (S in /dev/shm, R under the root) and N
/// directories)" line: (D, F, S, R, N).
fn reclaim_report(stderr: &str) -> Option<[usize; 5]> {
    let line = stderr.lines().find(|l| l.contains("left behind"))?;
    let numbers: Vec<usize> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    // The stack's name carries the test's pid: the last five are the counts.
    numbers
        .get(numbers.len().checked_sub(5)?..)?
        .try_into()
        .ok()
}

#[test]
fn the_next_start_reports_exactly_what_a_killed_supervisor_left() {
    let _alone = maglev_tests::alone();
    // The supervisor alone (its children then stop by themselves), and the
    // supervisor with its children.
    for with_children in [false, true] {
        let name = unique_name(if with_children { "k9all" } else { "k9sup" });
        kill_9_running_stack(&name, with_children);
        let (shm, files, dirs) = on_disk(&name);
        assert!(shm + files > 0, "a SIGKILLed supervisor left nothing?");
        let err = next_start(&name);
        let [dead, f, s, r, d] =
            reclaim_report(&err).unwrap_or_else(|| panic!("no reclaim report: {err}"));
        assert_eq!(
            (f, s, r, d),
            (shm + files, shm, files, dirs),
            "with_children {with_children}: {err}"
        );
        if with_children {
            assert!(dead >= 1, "no dead node reported: {err}");
        }
        assert_nothing_left(&name);
    }
}

/// A restart whose child cannot be started (its binary not executable for
/// a moment, as while a rebuild replaces it) is one failure with backoff,
/// not the run's end: the next attempt, once the binary is back, recovers.
#[test]
fn a_restart_that_cannot_start_its_child_is_retried_after_the_backoff() {
    let _alone = maglev_tests::alone();
    use std::os::unix::fs::PermissionsExt;
    let name = unique_name("respawn-fails");
    let dir = maglev_tests::scratch("respawn-fails");
    // A private copy of the binaries, so that only this run's control-proc
    // is made unstartable.
    let bins = dir.join("bin");
    std::fs::create_dir_all(&bins).unwrap();
    for b in ["supervisor", "plant-proc", "sensor-proc", "control-proc"] {
        std::fs::copy(bin_dir().join(b), bins.join(b)).unwrap();
    }
    let csv = dir.join("run.csv");
    let events_csv = dir.join("run.events.csv");
    let mut sup = Command::new(bins.join("supervisor"))
        .args(["run", "--name", &name, "--rt", "off", "--duration", "8"])
        .args(["--set", "supervision.backoff_ms=1000", "--record"])
        .arg(&csv)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start supervisor");
    wait_running(&name);
    let control = bins.join("control-proc");
    std::fs::set_permissions(&control, std::fs::Permissions::from_mode(0o644)).unwrap();
    signal(&name, "control-proc", libc::SIGKILL);
    let said = wait_for(
        || std::fs::read_to_string(&events_csv).is_ok_and(|t| t.contains("could not be restarted")),
        Duration::from_secs(20),
    );
    std::fs::set_permissions(&control, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert!(said, "no failed restart was reported");
    let status = wait_exit(&mut sup, Duration::from_secs(60));
    let mut err = String::new();
    use std::io::Read;
    if let Some(mut e) = sup.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    assert!(status.success(), "{err}");
    let events = maglev_tests::read_events(&csv);
    let failed = events
        .iter()
        .position(|e| e.1 == "control-proc" && e.2.starts_with("could not be restarted"))
        .expect("the failed restart's event");
    assert!(
        events[failed].2.contains("cannot start control-proc"),
        "{:?}",
        events[failed]
    );
    assert!(
        events[failed..]
            .iter()
            .any(|e| e.1 == "control-proc" && e.2.starts_with("recovered")),
        "{events:?}"
    );
    assert!(
        children_of(&name).is_empty(),
        "children outlived the supervisor"
    );
    assert_nothing_left(&name);
}

/// A child that is stopped (SIGSTOP, as a debugger leaves it) when its
/// supervisor is killed dies with it, and `clean` then takes what is left:
/// a stopped process cannot act on a SIGTERM, so the kernel sends SIGKILL.
#[test]
fn a_stopped_child_dies_with_a_killed_supervisor() {
    let _alone = maglev_tests::alone();
    let name = unique_name("stopped-orphan");
    // With a Foxglove bridge, the supervisor's fourth child.
    let mut sup = start_with(&name, &["--foxglove", "127.0.0.1:0"]);
    wait_running(&name);
    let bridge = || {
        maglev_tests::pids_where(|a| {
            a.get(1).is_some_and(|b| b == "bridge") && maglev_tests::names_stack(a, &name)
        })
    };
    assert!(
        wait_for(|| !bridge().is_empty(), Duration::from_secs(30)),
        "no bridge started"
    );
    let stopped = [pid_of(&name, "control-proc"), bridge()[0]];
    // SAFETY: signals to processes this test started.
    unsafe {
        for pid in stopped {
            libc::kill(pid as libc::pid_t, libc::SIGSTOP);
        }
        libc::kill(sup.id() as libc::pid_t, libc::SIGKILL);
    }
    let _ = wait_exit(&mut sup, Duration::from_secs(10));
    assert!(
        wait_for(
            || children_of(&name).is_empty() && bridge().is_empty(),
            Duration::from_secs(10)
        ),
        "a child outlived its killed supervisor: {:?} {:?}",
        children_of(&name),
        bridge()
    );
    let cleaned = maglev_tests::supervisor(&["clean", "--name", &name]);
    assert!(
        cleaned.status.success(),
        "{}",
        String::from_utf8_lossy(&cleaned.stderr)
    );
    assert_nothing_left(&name);
}

/// Restarts asked for through `ctl` count against the restart budget: with
/// `supervision.max_restarts = 2`, two `ctl restart control-proc` restart
/// it, the third is refused (exit 1, naming the policy) and changes
/// nothing, and the stack runs on.
#[test]
fn ctl_restarts_count_against_the_restart_budget() {
    let _alone = maglev_tests::alone();
    let name = unique_name("budget");
    let mut sup = start_with(
        &name,
        &["--duration", "60", "--set", "supervision.max_restarts=2"],
    );
    wait_running(&name);
    let ctl = |words: &[&str]| {
        let mut args = vec!["ctl", "--name", name.as_str()];
        args.extend_from_slice(words);
        maglev_tests::supervisor(&args)
    };
    // control-proc as the supervisor sees it: (pid, state, restarts).
    let control = || -> Option<(u64, String, u64)> {
        let out = ctl(&["status", "--json"]);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
        let p = v["procs"]
            .as_array()?
            .iter()
            .find(|p| p["name"] == "control-proc")?
            .clone();
        Some((
            p["pid"].as_u64()?,
            p["state"].as_str()?.to_string(),
            p["restarts"].as_u64()?,
        ))
    };
    for k in 1..=2u64 {
        let out = ctl(&["restart", "control-proc"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // Back and running, its restart counted, before the next one: a
        // restart still under way is no state to judge the next by.
        let back = || control().is_some_and(|(_, state, n)| state == "running" && n == k);
        assert!(
            wait_for(back, Duration::from_secs(30)),
            "control-proc did not come back running after restart {k}: {:?}",
            control()
        );
    }
    let before = control().expect("control-proc's status");
    let out = ctl(&["restart", "control-proc"]);
    let said = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{said}");
    assert!(
        said.contains("max_restarts") && said.contains("nothing changed"),
        "{said}"
    );
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(control(), Some(before), "restarted anyway");
    assert!(ctl(&["status"]).status.success(), "the stack stopped");
    assert!(ctl(&["stop"]).status.success());
    let status = wait_exit(&mut sup, Duration::from_secs(20));
    assert!(status.success(), "{status}");
    assert_nothing_left(&name);
}

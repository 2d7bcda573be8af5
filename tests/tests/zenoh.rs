//! Stacks watched, recorded and steered over Zenoh (`--zenoh-listen`,
//! `--connect`): remote clients in a mount namespace whose `/dev/shm` and
//! `/tmp` are empty tmpfs (no way to the stacks but TCP) read status and
//! telemetry and list both stacks, steer the one that allows it and are
//! refused by the other; a killed bridge leaves the stack and its
//! lock-step recording untouched, and a new bridge resumes the stream.

use maglev_tests::{
    bin_dir, bridges_of, column, lockstep_run, read_recording, run_time, scratch, stop_run,
    supervisor, unique_name, wait_for, Proc, PATIENCE,
};
use serde_json::Value;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// A loopback endpoint on a port free a moment ago.
fn free_endpoint() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind a free port");
    format!("tcp/{}", l.local_addr().expect("its address"))
}

/// `supervisor ARGS…` in a new mount namespace with empty tmpfs on
/// `/dev/shm` and `/tmp`. Started from the binaries' directory, which stays
/// reachable as the working directory when it lies under the hidden
/// `/tmp`. Its stderr ends with a line `left: N`, the count of what it left
/// in those two.
fn in_namespace(args: &[&str]) -> Output {
    let script =
        "cd \"$0\" && mount -t tmpfs none /dev/shm && mount -t tmpfs none /tmp || exit 97; \
                  ./supervisor \"$@\"; rc=$?; \
                  echo \"left: $(find /dev/shm /tmp -mindepth 1 | wc -l)\" >&2; exit $rc";
    Command::new("unshare")
        .args(["--mount", "--propagation", "private", "sh", "-c", script])
        .arg(bin_dir())
        .args(args)
        .output()
        .expect("start unshare")
}

/// Whether this process may make mount namespaces (root, `unshare` there).
fn can_unshare() -> bool {
    Command::new("unshare")
        .args(["--mount", "true"])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// A namespaced run that succeeded and left nothing in /dev/shm or /tmp.
fn remote_ok(args: &[&str]) -> String {
    let o = in_namespace(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        o.status.success(),
        "supervisor {args:?} in a namespace failed ({}): {err}",
        o.status
    );
    assert!(
        err.trim_end().ends_with("left: 0"),
        "{args:?} left files: {err}"
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The names `list --connect --json` shows.
fn listed(endpoints: &[&str]) -> Vec<String> {
    let mut args = vec!["list", "--json"];
    for e in endpoints {
        args.extend(["--connect", e]);
    }
    let v: Value = serde_json::from_str(&remote_ok(&args)).expect("list JSON");
    let mut names: Vec<String> = v["stacks"]
        .as_array()
        .expect("stacks")
        .iter()
        .map(|s| s["name"].as_str().expect("name").to_string())
        .collect();
    names.sort();
    names
}

#[test]
fn remote_clients_without_shared_memory_watch_list_and_steer_only_where_allowed() {
    // Each test here runs lock-step stacks and their bridges, all at the
    // default policy (`--rt off`), and their waits are counted in the
    // stacks' own time: beside another test's stacks on two cores a busy
    // host slows them further.
    let _alone = maglev_tests::alone();
    if !can_unshare() {
        eprintln!("skipped: this test needs root for `unshare --mount` (CI runs it as root)");
        return;
    }
    let dir = scratch("zenoh-remote");
    let (a, b) = (unique_name("zr-a"), unique_name("zr-b"));
    let (ea, eb) = (free_endpoint(), free_endpoint());
    let (ra, rb) = (dir.join("a.csv"), dir.join("b.csv"));
    let (ra_s, rb_s) = (ra.display().to_string(), rb.display().to_string());
    let mut run_a = lockstep_run(
        &a,
        &["--zenoh-listen", &ea, "--allow-control", "--record", &ra_s],
    );
    let mut run_b = lockstep_run(&b, &["--zenoh-listen", &eb, "--record", &rb_s]);
    run_a.line_with("Zenoh on");
    run_b.line_with("Zenoh on");

    // The namespace has no way to the stack but the network.
    let local = in_namespace(&["ctl", "--name", &a, "status"]);
    assert_eq!(local.status.code(), Some(4), "{local:?}");
    let status = remote_ok(&["ctl", "--connect", &ea, "--name", &a, "status"]);
    assert!(status.contains(&format!("stack {a}")), "{status}");
    assert!(status.contains("control-proc"), "{status}");

    let lines = remote_ok(&[
        "monitor",
        "--connect",
        &ea,
        "--name",
        &a,
        "--json",
        // 1 s of the stack's time at 100 Hz, however long it takes: on a
        // loaded host the lock-step stacks and their bridges run slower
        // than the wall clock.
        "--count",
        "100",
        "--duration",
        "300",
    ]);
    let samples: Vec<Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(samples.len(), 100, "--count 100");
    let t: Vec<f64> = samples
        .iter()
        .map(|s| s["t_s"].as_f64().expect("t_s"))
        .collect();
    assert!(t.windows(2).all(|w| w[1] > w[0]), "run time goes forward");
    assert!(samples
        .iter()
        .all(|s| s["rig"] == "suspension" && s["stack"] == a.as_str()));
    assert!(samples.iter().all(|s| s["gap_m"].as_f64().is_some()));
    // One host, one clock: published, then sent by the bridge, then received.
    assert!(
        samples.iter().all(|s| {
            let (whole, bridge) = (s["delay_us"].as_f64(), s["bridge_delay_us"].as_f64());
            whole.zip(bridge).is_some_and(|(w, b)| w >= b && b >= 0.0)
        }),
        "every sample stamped, in order: {}",
        samples[0]
    );

    assert_eq!(listed(&[&ea, &eb]), {
        let mut both = vec![a.clone(), b.clone()];
        both.sort();
        both
    });

    // Allowed: the reference moves. Refused: exit 1, nothing moves.
    let moved = remote_ok(&["ctl", "--connect", &ea, "--name", &a, "setpoint", "5.5mm"]);
    assert!(moved.contains("5.5"), "{moved}");
    let refused = in_namespace(&["ctl", "--connect", &eb, "--name", &b, "setpoint", "5.5mm"]);
    let said = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(1), "{said}");
    assert!(
        said.contains("--allow-control") && said.contains("nothing changed"),
        "{said}"
    );
    // A bad word is refused by the client's parser, before the network.
    let bad = in_namespace(&["ctl", "--connect", &ea, "--name", &a, "setpoint", "far"]);
    assert!(!bad.status.success());

    // A remote recording: rows as the bridge sent them, each one a row of
    // the stack's own recording.
    let remote_csv = dir.join("remote.csv");
    let remote_s = remote_csv.display().to_string();
    let rec = supervisor(&[
        "record",
        "--connect",
        &ea,
        "--name",
        &a,
        "--out",
        &remote_s,
        "--count",
        "50",
        "--duration",
        "300",
        "--json",
    ]);
    assert!(rec.status.success(), "{rec:?}");
    let summary: Value = serde_json::from_slice(&rec.stdout).expect("record JSON");
    assert_eq!(summary["rows"].as_u64(), Some(50), "{summary}");

    // Let both runs go on a while past the command, then stop b and see
    // it leave the list.
    let t0 = run_time(&a).expect("a answers");
    assert!(wait_for(
        || run_time(&a).is_some_and(|t| t > t0 + 1.0),
        PATIENCE * 3
    ));
    // How long a `list` takes while nothing changes (the namespace, the
    // process, the session, the queries), which the time to see b gone
    // includes and the 2 s do not.
    let asked = Instant::now();
    assert_eq!(listed(&[&ea, &eb]).len(), 2);
    let one_list = asked.elapsed();
    stop_run(&mut run_b, &b);
    let stopped = Instant::now();
    assert_eq!(listed(&[&ea, &eb]), std::slice::from_ref(&a));
    let gone_after = stopped.elapsed();
    assert!(
        gone_after < Duration::from_secs(2) + one_list,
        "b left the list {gone_after:?} after it stopped (one list takes {one_list:?})"
    );
    stop_run(&mut run_a, &a);

    let rec_a = read_recording(&ra);
    let reference = column(&rec_a, "reference_m");
    assert_eq!(reference.first().copied(), Some(6e-3));
    assert_eq!(
        reference.last().copied(),
        Some(5.5e-3),
        "the remote setpoint moved a"
    );
    let own = std::fs::read_to_string(&ra).expect("a's recording");
    let own_rows: std::collections::HashSet<&str> = own.lines().collect();
    let remote = std::fs::read_to_string(&remote_csv).expect("the remote recording");
    assert_eq!(remote.lines().next(), own.lines().next(), "the same header");
    let foreign = remote.lines().filter(|l| !own_rows.contains(l)).count();
    assert_eq!(foreign, 0, "rows of the remote recording not in a's own");
    let rec_b = read_recording(&rb);
    assert!(column(&rec_b, "reference_m").iter().all(|r| *r == 6e-3));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The stderr lines of a remote monitor, and its JSON lines' run times.
fn remote_monitor(endpoint: &str, name: &str) -> (Proc, std::sync::mpsc::Receiver<f64>) {
    let mut child = Command::new(bin_dir().join("supervisor"))
        .args(["monitor", "--connect", endpoint, "--name", name, "--json"])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start a remote monitor");
    let out = child.stdout.take().expect("stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            let t = serde_json::from_str::<Value>(&line)
                .ok()
                .and_then(|v| v["t_s"].as_f64());
            if let Some(t) = t {
                if tx.send(t).is_err() {
                    return;
                }
            }
        }
    });
    (Proc::adopt(child, "remote monitor"), rx)
}

#[test]
fn a_killed_bridge_changes_nothing_in_the_run_and_a_new_one_resumes_the_stream() {
    let _alone = maglev_tests::alone();
    let dir = scratch("zenoh-kill");
    let name = unique_name("zk");
    let endpoint = free_endpoint();
    let (with, without) = (dir.join("with.csv"), dir.join("without.csv"));
    let with_s = with.display().to_string();
    // Ended by `ctl stop` once the stream resumed, however long that took:
    // the run without a bridge then runs as far, and the recording with
    // the bridges is the first part of its own.
    let mut run = lockstep_run(&name, &["--zenoh-listen", &endpoint, "--record", &with_s]);
    run.line_with("Zenoh on");
    let (_monitor, times) = remote_monitor(&endpoint, &name);
    let first = times.recv_timeout(PATIENCE).expect("remote telemetry");

    let bridge = bridges_of(&name);
    assert_eq!(bridge.len(), 1, "one bridge: {bridge:?}");
    // SAFETY: killing a process this test's stack started.
    unsafe { libc::kill(bridge[0] as libc::pid_t, libc::SIGKILL) };
    assert!(wait_for(|| bridges_of(&name).is_empty(), PATIENCE));
    // The stack runs on.
    let status = supervisor(&["ctl", "--name", &name, "status"]);
    assert!(status.status.success(), "{status:?}");
    let before: Vec<f64> = times.try_iter().collect();

    let mut again = Proc::start(
        &["bridge", "--name", &name, "--zenoh-listen", &endpoint],
        "a second bridge",
    );
    again.line_with("Zenoh on");
    // The same monitor, which never stopped, receives again.
    let last_before = before.last().copied().unwrap_or(first);
    let resumed = (0..).find_map(|_| {
        let t = times.recv_timeout(PATIENCE).ok()?;
        (t > last_before).then_some(t)
    });
    assert!(resumed.is_some(), "no telemetry after the new bridge");

    // Not `stop_run`: this run's stderr tells of the bridge killed above.
    let stop = supervisor(&["ctl", "--name", &name, "stop"]);
    assert!(stop.status.success(), "{stop:?}");
    let st = run.wait(PATIENCE);
    assert!(st.success(), "the run failed: {}", run.stderr());
    assert!(wait_for(|| bridges_of(&name).is_empty(), PATIENCE));
    maglev_tests::assert_nothing_left(&name);

    // The same run without any bridge, a little further.
    let recorded = read_recording(&with);
    let t_end = column(&recorded, "t_s").last().copied().expect("rows");
    let without_s = without.display().to_string();
    let further = format!("{}", t_end + 0.01);
    let mut plain = lockstep_run(&name, &["--record", &without_s, "--duration", &further]);
    assert!(plain.wait(PATIENCE * 10).success(), "{}", plain.stderr());
    let (a, b) = (
        std::fs::read(&with).expect("the recording with bridges"),
        std::fs::read(&without).expect("the recording without"),
    );
    assert!(a.len() > 1000, "a recording of {} bytes", a.len());
    assert!(
        b.len() > a.len() && b.starts_with(&a) && a.ends_with(b"\n"),
        "the recording with a killed and restarted bridge is not the first {} bytes of the one without ({} bytes)",
        a.len(),
        b.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

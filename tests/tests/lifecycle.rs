//! How a stack ends: on SIGTERM it stops cleanly; when one of its processes
//! is killed it stops with an error naming it. Either way nothing of the
//! stack remains and no child outlives it.

use maglev_tests::{assert_nothing_left, bin_dir, unique_name};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn start(name: &str, clock: &str) -> Child {
    Command::new(bin_dir().join("supervisor"))
        .args(["run", "--name", name, "--clock", clock, "--rt", "off"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start supervisor")
}

/// Pids of the children running for stack `name` (by their command line).
fn children_of(name: &str) -> Vec<u32> {
    let mut pids = vec![];
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmd
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).to_string())
            .collect();
        let is_child = args.first().is_some_and(|a| a.ends_with("-proc"));
        let same_stack = args.windows(2).any(|w| w[0] == "--name" && w[1] == name);
        if is_child && same_stack {
            pids.push(pid);
        }
    }
    pids
}

fn wait_for(mut cond: impl FnMut() -> bool, timeout: Duration) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

fn wait_exit(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
    let mut status = None;
    assert!(
        wait_for(
            || {
                status = child.try_wait().ok().flatten();
                status.is_some()
            },
            timeout
        ),
        "the supervisor did not exit within {timeout:?}"
    );
    status.expect("exit status")
}

#[test]
fn sigterm_stops_the_stack_cleanly() {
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

#[test]
fn a_killed_child_ends_the_run_with_its_name_and_leaves_nothing() {
    for victim in ["plant-proc", "sensor-proc", "control-proc"] {
        let name = unique_name(&format!("kill-{}", &victim[..4]));
        let mut sup = start(&name, "lockstep");
        assert!(
            wait_for(|| children_of(&name).len() == 3, Duration::from_secs(10)),
            "children did not start"
        );
        std::thread::sleep(Duration::from_millis(300));
        let pid = children_of(&name)
            .into_iter()
            .find(|pid| {
                std::fs::read(format!("/proc/{pid}/cmdline"))
                    .map(|c| String::from_utf8_lossy(&c).contains(victim))
                    .unwrap_or(false)
            })
            .expect("victim pid");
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
        assert_eq!(status.code(), Some(1), "{victim}: {err}");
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
    let name = unique_name("stall");
    let mut sup = start(&name, "lockstep");
    assert!(
        wait_for(|| children_of(&name).len() == 3, Duration::from_secs(10)),
        "children did not start"
    );
    std::thread::sleep(Duration::from_millis(300));
    let sensor = children_of(&name)
        .into_iter()
        .find(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| String::from_utf8_lossy(&c).contains("sensor-proc"))
                .unwrap_or(false)
        })
        .expect("sensor pid");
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
    assert_eq!(status.code(), Some(1), "{err}");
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

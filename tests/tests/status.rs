//! What `supervisor run` tells a terminal: once, how to watch and steer
//! it, and a live status line; and nothing of either when stderr is not a
//! terminal (a pipe here, a daemon's log file).

use maglev_tests::{
    assert_nothing_left, bin_dir, require_tmux, run_ok, scratch, supervisor_ok, unique_name,
    wait_for, Tmux,
};
use std::time::Duration;

#[test]
fn a_run_on_a_terminal_shows_the_hint_and_a_status_line() {
    require_tmux();
    let name = unique_name("status");
    let dir = scratch("status");
    let rc_file = dir.join("rc");
    let shell = format!(
        "'{}' run --name {name} --clock lockstep --rt off; echo $? >'{}'",
        bin_dir().join("supervisor").display(),
        rc_file.display()
    );
    let tmux = Tmux::new("status");
    tmux.start(&shell);
    let mut pane = String::new();
    let shown = wait_for(
        || {
            pane = tmux.capture_joined();
            pane.contains("steer it with") && pane.contains("| current ")
        },
        Duration::from_secs(60),
    );
    let hint = format!("`supervisor ctl --name {name} status|setpoint 6mm|force 1N|stop`");
    let status_line = pane
        .lines()
        .find(|l| l.starts_with("t ") && l.contains("| gap "))
        .map(str::to_string);
    supervisor_ok(&["ctl", "--name", &name, "stop"]);
    let ended = wait_for(|| rc_file.exists(), Duration::from_secs(30));
    assert!(shown, "no hint and status line within 60 s; pane:\n{pane}");
    assert!(pane.contains(&hint), "pane:\n{pane}");
    assert!(
        pane.contains(&format!("watch it with `supervisor monitor --name {name}`")),
        "pane:\n{pane}"
    );
    let line = status_line.unwrap_or_else(|| panic!("no status line; pane:\n{pane}"));
    assert!(
        line.contains(" mm, reference ") && line.contains(" A"),
        "{line}"
    );
    assert!(ended, "the run did not end after `ctl stop`");
    let rc = std::fs::read_to_string(&rc_file).unwrap_or_default();
    assert_eq!(rc.trim(), "0", "the run's exit code");
    assert_nothing_left(&name);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_whose_stderr_is_a_pipe_shows_neither() {
    let name = unique_name("status-pipe");
    let out = run_ok(&name, &["--clock", "lockstep", "--duration", "0.5"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("watch it with"), "{err}");
    assert!(
        !err.contains("steer it with") && !err.contains("| current ") && !err.contains('\r'),
        "{err}"
    );
}

#[test]
fn quiet_leaves_only_warnings_and_errors() {
    let name = unique_name("status-q");
    let mut args = vec!["-q", "run", "--name", &name, "--rt", "off"];
    args.extend(["--clock", "lockstep", "--duration", "0.2"]);
    let out = supervisor_ok(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.is_empty(), "{err}");
    assert!(!out.stdout.is_empty(), "the summary is still printed");
    assert_nothing_left(&name);
}

//! Two stacks on one host: a running stack publishes its children's cores
//! under its root, and the next one chooses others or, when there are
//! none (this 2-core machine), warns that they share, naming the first.

use maglev_tests::{assert_nothing_left, spawn_run, unique_name, wait_exit, wait_for};
use std::io::Read;
use std::time::Duration;

#[test]
fn the_second_stack_names_the_first_whose_cores_it_shares() {
    let (a, b) = (unique_name("cores-a"), unique_name("cores-b"));
    // --rt off: no SCHED_FIFO on a shared machine; the choice is the same.
    let realtime = ["--clock", "realtime", "--cores", "0,1"];
    let mut first = spawn_run(&a, &realtime);
    let file = maglev_bus::StackName::new(&a)
        .expect("valid stack name")
        .root_path()
        .join(maglev_stack::placement::CORES_FILE);
    let mut published = String::new();
    assert!(
        wait_for(
            || {
                published = std::fs::read_to_string(&file).unwrap_or_default();
                !published.is_empty()
            },
            Duration::from_secs(10)
        ),
        "stack {a} published no cores"
    );
    assert_eq!(
        published,
        format!("pid {}\nplant 0\nsensor 1\ncontrol 1\n", first.id())
    );

    let mut args = realtime.to_vec();
    args.extend(["--duration", "0.5"]);
    let second = maglev_tests::run_ok(&b, &args);
    let err = String::from_utf8_lossy(&second.stderr);
    let warning = err
        .lines()
        .find(|l| l.contains("warning: this stack shares cores"))
        .unwrap_or_else(|| panic!("no warning: {err}"));
    assert!(
        warning.contains(&format!("stack '{a}'")) && warning.contains("cores 0,1"),
        "{warning}"
    );

    // SAFETY: SIGTERM to the supervisor this test started.
    unsafe { libc::kill(first.id() as libc::pid_t, libc::SIGTERM) };
    let status = wait_exit(&mut first, Duration::from_secs(10));
    let mut err_a = String::new();
    if let Some(mut e) = first.stderr.take() {
        let _ = e.read_to_string(&mut err_a);
    }
    assert!(status.success(), "{err_a}");
    // The first started alone: nothing to warn about.
    assert!(!err_a.contains("shares cores"), "{err_a}");
    assert_nothing_left(&a);
}

/// One name, one stack: a second supervisor of a running stack's name, and
/// `clean` of it, are refused with the first one's pid before they touch
/// anything, and the first run goes on: its lock-step recording has every
/// tick, and its name leaves nothing behind, its lock included.
#[test]
fn a_second_supervisor_of_a_running_name_is_refused_with_the_first_ones_pid() {
    let a = unique_name("one-name");
    let dir = maglev_tests::scratch("one-name");
    let csv = dir.join("first.csv");
    let csv_arg = csv.display().to_string();
    let mut first = spawn_run(&a, &["--clock", "lockstep", "--record", &csv_arg]);
    let says = format!("is run by supervisor pid {}", first.id());
    for args in [
        vec![
            "run",
            "--name",
            &a,
            "--rt",
            "off",
            "--clock",
            "lockstep",
            "--duration",
            "0.5",
        ],
        vec!["clean", "--name", &a],
    ] {
        let out = maglev_tests::supervisor(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(&says), "{args:?}: {err}");
    }
    assert_eq!(children_of_running(&a), 3, "the first stack lost a child");
    // It goes on running: let it record a while.
    assert!(
        wait_for(
            || std::fs::metadata(&csv).is_ok_and(|m| m.len() > 100_000),
            Duration::from_secs(60)
        ),
        "the first run recorded too little"
    );

    // SAFETY: SIGTERM to the supervisor this test started.
    unsafe { libc::kill(first.id() as libc::pid_t, libc::SIGTERM) };
    let status = wait_exit(&mut first, Duration::from_secs(30));
    let mut err_a = String::new();
    if let Some(mut e) = first.stderr.take() {
        let _ = e.read_to_string(&mut err_a);
    }
    assert!(status.success(), "{err_a}");
    let rec = maglev_tests::read_recording(&csv);
    let t = maglev_tests::column(&rec, "t_s");
    assert!(t.len() > 10, "only {} rows", t.len());
    let period = t[1] - t[0];
    assert!(
        t.windows(2).all(|w| ((w[1] - w[0]) - period).abs() < 1e-9),
        "the first run's recording has a gap"
    );
    assert_nothing_left(&a);
    let lock = std::path::Path::new(maglev_bus::stack::ROOT_BASE).join(format!("{a}.lock"));
    assert!(!lock.exists(), "{} is left", lock.display());
}

fn children_of_running(name: &str) -> usize {
    maglev_tests::children_of(name).len()
}

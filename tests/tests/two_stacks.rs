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

//! `apply_rt` in its own process, because it locks the process's memory.

use maglev_bus::rt::{apply_rt, RtMode};

/// A CPU index that passes argument checks but no machine here has.
const MISSING_CPU: usize = 1000;

#[test]
fn warn_collects_and_strict_fails() {
    let warnings = apply_rt(RtMode::Warn, None, Some(MISSING_CPU)).unwrap();
    assert!(
        warnings.iter().any(|w| w.contains("pin to CPU 1000")),
        "{warnings:?}"
    );
    let err = apply_rt(RtMode::Strict, None, Some(MISSING_CPU)).unwrap_err();
    // Either memory locking or pinning refused first; both name what failed.
    let msg = err.to_string();
    assert!(msg.starts_with("cannot "), "{msg}");
}

/// A thread made real-time for a while gets its ordinary policy back.
#[test]
fn sched_restore_puts_the_policy_back() {
    std::thread::spawn(|| {
        let before = unsafe { libc::sched_getscheduler(0) };
        {
            let _restore = maglev_bus::rt::SchedRestore::save();
            if maglev_bus::rt::set_fifo_priority(5).is_err() {
                eprintln!("skipped: SCHED_FIFO is not permitted here");
                return;
            }
            assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_FIFO);
        }
        assert_eq!(unsafe { libc::sched_getscheduler(0) }, before);
    })
    .join()
    .unwrap();
}

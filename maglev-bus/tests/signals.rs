//! Shutdown signals in their own process: SIGTERM sets the flag even after
//! iceoryx2 initialised its own process-wide signal handler (which replaces
//! SIGINT/SIGTERM handlers installed before it), and interrupts blocking
//! waits.

use std::time::Duration;

mod common;

use common::READINGS;
use maglev_bus::bus::{BusNode, Wake};
use maglev_bus::clock::{monotonic_ns, sleep_until_ns, Slept};
use maglev_bus::signals::{install_shutdown_handler, shutdown_requested};
use maglev_bus::stack::{self, StackName};

/// Sends SIGTERM to `thread` after `delay`.
fn sigterm_later(thread: libc::pthread_t, delay: Duration) -> std::thread::JoinHandle<()> {
    let thread = thread as usize;
    std::thread::spawn(move || {
        std::thread::sleep(delay);
        // SAFETY: the target thread is alive (it is blocked waiting for us).
        unsafe { libc::pthread_kill(thread as libc::pthread_t, libc::SIGTERM) };
    })
}

fn sigterm_handler() -> usize {
    // SAFETY: querying only; `old` is a valid out-parameter.
    unsafe {
        let mut old: libc::sigaction = std::mem::zeroed();
        libc::sigaction(libc::SIGTERM, std::ptr::null(), &mut old);
        old.sa_sigaction
    }
}

#[test]
fn sigterm_interrupts_wait_and_sleep() {
    let flag = install_shutdown_handler().unwrap();
    let ours = sigterm_handler();
    // What a WaitSet or `Node::wait` does first; without the precaution in
    // `install_shutdown_handler` it would replace our handler here.
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    assert_eq!(sigterm_handler(), ours, "iceoryx2 replaced the handler");
    let s = StackName::new(&format!("t{}sig", std::process::id())).unwrap();
    {
        let n = BusNode::new(&s, "sig-node").unwrap();
        let rx = n.subscriber(READINGS, 4).unwrap();
        let _tx = n.publisher(READINGS).unwrap();
        assert!(!shutdown_requested());

        // SAFETY: pthread_self has no preconditions.
        let me = unsafe { libc::pthread_self() };
        let killer = sigterm_later(me, Duration::from_millis(100));
        let woke = rx.wait(Duration::from_secs(10)).unwrap();
        killer.join().unwrap();
        assert_eq!(woke, Wake::Interrupted);
        assert!(shutdown_requested());
        assert!(flag.load(std::sync::atomic::Ordering::SeqCst));

        // Once shut down, wait does not block.
        assert_eq!(rx.wait(Duration::from_secs(10)).unwrap(), Wake::Interrupted);
    }
    stack::clean(&s).unwrap();
    assert!(stack::leftovers(&s).is_empty());

    // A signal during an absolute sleep ends it when shutdown is requested.
    // SAFETY: as above.
    let me = unsafe { libc::pthread_self() };
    let killer = sigterm_later(me, Duration::from_millis(100));
    let start = monotonic_ns();
    let slept = sleep_until_ns(start + 10_000_000_000);
    killer.join().unwrap();
    assert_eq!(slept, Slept::Shutdown);
}

//! The bus end to end in one process: two nodes per stack, each test on its
//! own stack (name includes the pid) so tests run in parallel.

use std::path::Path;
use std::time::Duration;

mod common;

use common::{Order, Reading, ORDERS, READINGS};
use maglev_bus::bus::{BusNode, Topic, Wake, SUBSCRIBER_MAX_BUFFER};
use maglev_bus::clock::FixedRate;
use maglev_bus::stack::{self, StackName, SHM_DIR};
use maglev_bus::BusError;

fn stack(tag: &str) -> StackName {
    StackName::new(&format!("t{}{tag}", std::process::id())).unwrap()
}

/// Removes the stack's files even when an assertion failed.
struct Cleanup(StackName);
impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = stack::clean(&self.0);
    }
}

fn shm_with_prefix(s: &StackName) -> Vec<String> {
    let prefix = s.prefix();
    std::fs::read_dir(SHM_DIR)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

fn measurement(seq: u64) -> Reading {
    Reading {
        seq,
        t_sim_ns: seq * 200_000,
        state_seq: seq + 7,
        t_plant_publish_ns: 11,
        t_sensor_sample_ns: 12,
        gap_m: 0.012_5,
        velocity_m_s: -0.25,
        current_a: 1.5 + seq as f64,
    }
}

#[test]
fn sample_round_trip_wait_latest_and_clean() {
    let s = stack("rt");
    let _guard = Cleanup(s.clone());
    stack::reclaim(&s).unwrap();
    {
        let a = BusNode::new(&s, "pub-node").unwrap();
        let b = BusNode::new(&s, "sub-node").unwrap();
        let rx = b.subscriber(READINGS, 16).unwrap();
        let tx = a.publisher(READINGS).unwrap();

        // Nothing sent: times out.
        assert_eq!(rx.wait(Duration::from_millis(20)).unwrap(), Wake::TimedOut);
        assert_eq!(rx.try_recv().unwrap(), None);

        // Fields intact.
        let m = measurement(1);
        assert_eq!(tx.send(&m).unwrap(), 1);
        assert_eq!(rx.wait(Duration::from_secs(2)).unwrap(), Wake::Notified);
        assert_eq!(rx.try_recv().unwrap(), Some(m));
        assert_eq!(rx.try_recv().unwrap(), None);
        // The event was consumed: the next wait blocks again.
        assert_eq!(rx.wait(Duration::from_millis(20)).unwrap(), Wake::TimedOut);

        // latest = newest of several, and the queue is then empty.
        for seq in 10..15 {
            tx.send(&measurement(seq)).unwrap();
        }
        assert_eq!(rx.latest().unwrap(), Some(measurement(14)));
        assert_eq!(rx.latest().unwrap(), None);

        // drain visits all, in order.
        for seq in 20..23 {
            tx.send(&measurement(seq)).unwrap();
        }
        let mut seen = Vec::new();
        assert_eq!(rx.drain(|m| seen.push(m.seq)).unwrap(), 3);
        assert_eq!(seen, vec![20, 21, 22]);

        // Pending samples make wait return at once even if their events were
        // consumed.
        tx.send(&measurement(30)).unwrap();
        assert_eq!(rx.wait(Duration::from_secs(2)).unwrap(), Wake::Notified);
        assert_eq!(rx.wait(Duration::from_secs(2)).unwrap(), Wake::Notified);
        assert_eq!(rx.try_recv().unwrap().map(|m| m.seq), Some(30));

        // A blocked wait wakes on a notify from another process-like thread
        // with its own node and publisher (same settings → opens the service).
        // The sender stays alive until the sample was read: samples of a
        // publisher that is gone before the subscriber saw it are lost.
        let s2 = s.clone();
        let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
        let sender = std::thread::spawn(move || -> Result<(), BusError> {
            let n = BusNode::new(&s2, "thread-pub")?;
            let tx = n.publisher(READINGS)?;
            std::thread::sleep(Duration::from_millis(100));
            tx.send(&measurement(40))?;
            let _ = done_rx.recv_timeout(Duration::from_secs(10));
            Ok(())
        });
        assert_eq!(rx.wait(Duration::from_secs(5)).unwrap(), Wake::Notified);
        assert_eq!(rx.try_recv().unwrap().map(|m| m.seq), Some(40));
        done_tx.send(()).unwrap();
        sender.join().unwrap().unwrap();

        // A live stack cannot be reclaimed.
        assert!(matches!(
            stack::reclaim(&s),
            Err(BusError::StackInUse { .. })
        ));
        assert!(!stack::leftovers(&s).is_empty());
    }
    assert!(stack::clean(&s).unwrap() > 0);
    assert!(
        stack::leftovers(&s).is_empty(),
        "{:?}",
        stack::leftovers(&s)
    );
    assert!(shm_with_prefix(&s).is_empty());
    assert!(!Path::new(&s.root_path()).exists());
}

#[test]
fn buffer_1024_at_5_khz() {
    let s = stack("5k");
    let _guard = Cleanup(s.clone());
    {
        let a = BusNode::new(&s, "pub-node").unwrap();
        let b = BusNode::new(&s, "recorder").unwrap();
        let rx = b.subscriber(READINGS, SUBSCRIBER_MAX_BUFFER).unwrap();
        assert_eq!(rx.buffer_size(), SUBSCRIBER_MAX_BUFFER);
        let tx = a.publisher(READINGS).unwrap();

        // 2000 samples at 5 kHz, recorded every 100: nothing lost, in order.
        let mut rate = FixedRate::new(maglev_bus::monotonic_ns(), 200_000, 0).unwrap();
        let mut next = 0u64;
        for seq in 0..2000u64 {
            rate.wait_next();
            tx.send(&measurement(seq)).unwrap();
            if seq % 100 == 99 {
                rx.drain(|m| {
                    assert_eq!(m.seq, next);
                    next += 1;
                })
                .unwrap();
            }
        }
        assert_eq!(next, 2000);

        // Nobody reads: safe overflow keeps exactly the newest 1024.
        for seq in 2000..3500u64 {
            tx.send(&measurement(seq)).unwrap();
        }
        let mut got = Vec::new();
        rx.drain(|m| got.push(m.seq)).unwrap();
        assert_eq!(got.len(), SUBSCRIBER_MAX_BUFFER);
        assert_eq!(
            got.first().copied(),
            Some(3500 - SUBSCRIBER_MAX_BUFFER as u64)
        );
        assert_eq!(got.last().copied(), Some(3499));
        assert!(got.windows(2).all(|w| w[1] == w[0] + 1));
    }
    assert!(stack::clean(&s).unwrap() > 0);
    assert!(stack::leftovers(&s).is_empty());
}

#[test]
fn late_subscriber_gets_new_samples_only() {
    let s = stack("late");
    let _guard = Cleanup(s.clone());
    {
        let a = BusNode::new(&s, "pub-node").unwrap();
        let tx = a.publisher(ORDERS).unwrap();
        for seq in 0..3 {
            let c = Order {
                seq,
                ..Order::default()
            };
            assert_eq!(tx.send(&c).unwrap(), 0);
        }
        let b = BusNode::new(&s, "late-sub").unwrap();
        let rx = b.subscriber(ORDERS, 4).unwrap();
        assert_eq!(rx.try_recv().unwrap(), None, "history is 0");
        let c = Order {
            seq: 99,
            voltage_v: 12.5,
        };
        assert_eq!(tx.send(&c).unwrap(), 1);
        assert_eq!(rx.wait(Duration::from_secs(2)).unwrap(), Wake::Notified);
        assert_eq!(rx.try_recv().unwrap(), Some(c));
    }
    stack::clean(&s).unwrap();
    assert!(stack::leftovers(&s).is_empty());
}

#[test]
fn bad_buffer_sizes_and_type_mismatch_are_errors() {
    let s = stack("err");
    let _guard = Cleanup(s.clone());
    {
        let n = BusNode::new(&s, "node").unwrap();
        assert!(matches!(
            n.subscriber(READINGS, 0),
            Err(BusError::BufferSize { .. })
        ));
        assert!(matches!(
            n.subscriber(READINGS, SUBSCRIBER_MAX_BUFFER + 1),
            Err(BusError::BufferSize { .. })
        ));
        let _tx = n.publisher(READINGS).unwrap();
        // The same service name with another payload type must be refused.
        let wrong: Topic<Order> = Topic::new(READINGS.name());
        let err = n.subscriber(wrong, 4).err().unwrap();
        assert!(matches!(err, BusError::Service { .. }), "{err}");
        assert!(err.to_string().contains("IncompatibleTypes"), "{err}");
    }
    stack::clean(&s).unwrap();
    assert!(stack::leftovers(&s).is_empty());
}

/// Child half of `reclaim_removes_a_crashed_node`: creates ports, then dies
/// without any cleanup, like a SIGKILLed process.
#[test]
fn crash_child() {
    let Ok(name) = std::env::var("MLV_CRASH_STACK") else {
        return;
    };
    let s = StackName::new(&name).unwrap();
    let n = BusNode::new(&s, "crasher").unwrap();
    let tx = n.publisher(READINGS).unwrap();
    tx.send(&measurement(1)).unwrap();
    // SAFETY: ends the process at once, skipping destructors on purpose.
    unsafe { libc::_exit(0) };
}

#[test]
fn reclaim_removes_a_crashed_node() {
    let s = stack("crash");
    let _guard = Cleanup(s.clone());
    let status = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "crash_child", "--nocapture", "--test-threads=1"])
        .env("MLV_CRASH_STACK", s.as_str())
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    assert!(!stack::leftovers(&s).is_empty(), "the crash left nothing?");

    let r = stack::reclaim(&s).unwrap();
    assert_eq!(r.dead_nodes, 1, "{r:?}");
    assert!(
        stack::leftovers(&s).is_empty(),
        "{:?}",
        stack::leftovers(&s)
    );

    // The stack is usable again.
    {
        let n = BusNode::new(&s, "after").unwrap();
        let rx = n.subscriber(READINGS, 2).unwrap();
        let tx = n.publisher(READINGS).unwrap();
        tx.send(&measurement(5)).unwrap();
        assert_eq!(rx.try_recv().unwrap().map(|m| m.seq), Some(5));
    }
    stack::clean(&s).unwrap();
    assert!(stack::leftovers(&s).is_empty());
}

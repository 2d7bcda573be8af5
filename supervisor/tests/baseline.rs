//! The raw iceoryx2 hop baseline, with the built supervisor binary as probe.

use maglev_bus::{leftovers, StackName};
use std::path::Path;
use std::time::Duration;
use supervisor::baseline::iceoryx2_hop_with_exe;

#[test]
fn hop_at_1khz_counts_its_samples_and_leaves_nothing() {
    let exe = Path::new(env!("CARGO_BIN_EXE_supervisor"));
    let name = format!("hop{}", std::process::id());
    let last = std::thread::available_parallelism().map_or(0, |n| n.get() - 1);
    let cores = [0, last.min(1)];
    let b =
        iceoryx2_hop_with_exe(exe, &name, Duration::from_secs(1), &cores, None, 1000.0).unwrap();
    let n = b.histogram.count;
    assert!(
        (700..=1300).contains(&n),
        "{n} samples, expected about 1000: {}",
        b.label
    );
    assert!(b.label.starts_with("iceoryx2 hop"), "{}", b.label);
    let stack = StackName::new(&name).unwrap();
    assert_eq!(leftovers(&stack), Vec::<std::path::PathBuf>::new());
}

#[test]
fn hop_with_a_probe_that_fails_leaves_nothing() {
    // `false` ignores its arguments and exits 1: both probes "fail".
    let name = format!("hopf{}", std::process::id());
    let r = iceoryx2_hop_with_exe(
        Path::new("/bin/false"),
        &name,
        Duration::from_secs(1),
        &[0],
        None,
        1000.0,
    );
    assert!(r.is_err());
    assert!(leftovers(&StackName::new(&name).unwrap()).is_empty());
}

/// Prints every baseline at SCHED_FIFO 80, idle and under load (needs root
/// and cyclictest/stress-ng for the full picture):
/// `cargo test --release -p supervisor --test baseline -- --ignored --nocapture`
#[test]
#[ignore]
fn print_baselines() {
    use supervisor::baseline::{cyclictest, own_timer_loop, CpuLoad};
    let exe = Path::new(env!("CARGO_BIN_EXE_supervisor"));
    let cores = [0, 1];
    let d = Duration::from_secs(2);
    let name = format!("hopp{}", std::process::id());
    for load in [false, true] {
        let _load = load.then(|| CpuLoad::start(&cores).unwrap());
        for b in [
            cyclictest(d, &cores, 80, 200).unwrap(),
            own_timer_loop(d, &cores, 80, 200).unwrap(),
            iceoryx2_hop_with_exe(exe, &name, d, &cores, Some(80), 5000.0).unwrap(),
        ] {
            println!("load={load} {}\n  {:?}", b.label, b.histogram.summary());
        }
    }
}

//! Where a stack's children run in real time: their cores and their
//! SCHED_FIFO priority, checked against what this process may use.

use anyhow::{bail, Context};

/// Where and how the children's loops run in real time: one SCHED_FIFO
/// priority for all three and a CPU for each of plant, sensor, controller.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Placement {
    pub priority: Option<i32>,
    pub cpus: [Option<usize>; 3],
}

/// Where the children run on `cores`: the plant alone on the first, sensor
/// and controller together on the second (the controller then wakes on the
/// core that just published its measurement, without a cross-core
/// wake-up), all at one SCHED_FIFO priority.
pub fn placement(cores: &[usize], priority: Option<i32>) -> Placement {
    let first = cores.first().copied();
    let second = cores.get(1).copied().or(first);
    Placement {
        priority,
        cpus: [first, second, second],
    }
}

/// Where a lock-step run's processes go on the `allowed` cores: the three
/// children together on the first, where each tick passes from one to the
/// next by a yield on the same core, and the supervisor (the recorder,
/// the heaviest of the four) alone on the second, where its polling
/// takes nothing from them. No priorities: lock-step has no deadlines.
/// On one core, nothing is placed. The measurement behind it is in
/// docs/timing.md.
pub fn lockstep_placement(allowed: &[usize]) -> (Placement, Option<usize>) {
    match allowed {
        [children, supervisor, ..] => (
            Placement {
                priority: None,
                cpus: [Some(*children); 3],
            },
            Some(*supervisor),
        ),
        _ => (Placement::default(), None),
    }
}

/// The calling thread pinned to one CPU; its former CPU mask comes back
/// when this is dropped.
pub struct PinnedThread {
    saved: libc::cpu_set_t,
}

impl PinnedThread {
    /// Pins the calling thread to `cpu`; `None` if the system refuses
    /// (the run is then only slower).
    pub fn pin(cpu: usize) -> Option<Self> {
        // SAFETY: a zeroed cpu_set_t is valid; sched_getaffinity fills it.
        let mut saved: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        let size = std::mem::size_of::<libc::cpu_set_t>();
        if unsafe { libc::sched_getaffinity(0, size, &mut saved) } != 0 {
            return None;
        }
        maglev_bus::rt::pin_to_cpu(cpu).ok()?;
        Some(Self { saved })
    }
}

impl Drop for PinnedThread {
    fn drop(&mut self) {
        // SAFETY: restores a mask sched_getaffinity returned.
        unsafe {
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &self.saved);
        }
    }
}

/// Parses `0,1` into core indices and checks them against this machine.
pub fn parse_cores(text: &str) -> anyhow::Result<Vec<usize>> {
    let mut cores = Vec::new();
    for part in text.split(',') {
        let c: usize = part.trim().parse().with_context(|| {
            format!("--cores {text}: '{part}' is not a core number (e.g. --cores 0,1)")
        })?;
        if !cores.contains(&c) {
            cores.push(c);
        }
    }
    check_cores("--cores", &cores)?;
    Ok(cores)
}

/// The CPUs this process may run on (its affinity mask, which a cgroup or
/// `taskset` may have narrowed), in order.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is valid; sched_getaffinity fills it and
    // CPU_ISSET only reads it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let rc =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        let n = std::thread::available_parallelism().map_or(1, |n| n.get());
        return (0..n).collect();
    }
    (0..libc::CPU_SETSIZE as usize)
        .filter(|c| unsafe { libc::CPU_ISSET(*c, &set) })
        .collect()
}

/// Refuses `cores` (given as `what`) that this process may not run on:
/// `--cores` always, the rig file's `realtime.cores` under `--rt strict`.
pub fn check_cores(what: &str, cores: &[usize]) -> anyhow::Result<()> {
    let allowed = allowed_cpus();
    if let Some(c) = cores.iter().find(|c| !allowed.contains(c)) {
        bail!("{what}: this process may not run on core {c}; it may use {allowed:?}");
    }
    Ok(())
}

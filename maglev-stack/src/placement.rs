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

/// The children's SCHED_FIFO priority in real time when neither
/// `--priority` nor the rig file's `realtime.priority` gives one:
/// cyclictest's customary 80, so that the baselines compare like with like.
pub const DEFAULT_PRIORITY: i32 = 80;

/// The supervisor's SCHED_FIFO priority in real time, below its
/// children's `children`: ahead of ordinary load, so that it sees a death
/// and restarts at once on a busy host, never ahead of a loop.
pub fn supervisor_priority(children: i32) -> i32 {
    (children - 10).max(1)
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

/// The SCHED_FIFO priority of a lock-step run's processes and its
/// recorder's writer, where the system permits it: the lowest, below every
/// real-time loop. Lock-step has no deadlines, but each tick passes between
/// four processes several times, each by a yield to the process that waits:
/// at SCHED_OTHER beside CPU hogs every yield hands the core to a hog for
/// its time slice (2 s of the suspension took 35 s beside `stress-ng --cpu
/// 2`, 0.7 s idle); at SCHED_FIFO a yield passes only to the stack's own
/// processes. The polls nap once a partner has been silent for 2 ms, so a
/// stopped stack does not hold a core.
pub const LOCKSTEP_PRIORITY: i32 = 1;

/// Where a lock-step run's processes go on the `allowed` cores: the three
/// children together on the first, where each tick passes from one to the
/// next by a yield on the same core, and the supervisor (the recorder,
/// the heaviest of the four) alone on the second, where its polling
/// takes nothing from them; all at [`LOCKSTEP_PRIORITY`]. On one core,
/// only the priority. The measurement behind it is in docs/timing.md.
pub fn lockstep_placement(allowed: &[usize]) -> (Placement, Option<usize>) {
    let priority = Some(LOCKSTEP_PRIORITY);
    match allowed {
        [children, supervisor, ..] => (
            Placement {
                priority,
                cpus: [Some(*children); 3],
            },
            Some(*supervisor),
        ),
        _ => (
            Placement {
                priority,
                cpus: [None; 3],
            },
            None,
        ),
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

/// The cores a running stack's children use in real time, as it publishes
/// them under its root (see [`publish`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InUse {
    pub stack: String,
    /// Its supervisor, which removes the file when it ends; a file whose
    /// supervisor is gone (SIGKILL) is not counted.
    pub pid: u32,
    /// The CPUs of plant, sensor and controller.
    pub cpus: [Option<usize>; 3],
}

/// The file under a stack's root that names its children's cores.
pub const CORES_FILE: &str = "maglev.cores";

const ROLES: [&str; 3] = ["plant", "sensor", "control"];

/// The text of [`CORES_FILE`]: `pid N`, then `plant C`, `sensor C`,
/// `control C` for each child that is pinned.
pub fn cores_text(pid: u32, cpus: &[Option<usize>; 3]) -> String {
    let mut t = format!("pid {pid}\n");
    for (role, cpu) in ROLES.iter().zip(cpus) {
        if let Some(c) = cpu {
            t += &format!("{role} {c}\n");
        }
    }
    t
}

/// Reads [`cores_text`] back; `None` when it is not that (another
/// program's file, a half-written one).
pub fn parse_cores_text(text: &str) -> Option<(u32, [Option<usize>; 3])> {
    let mut pid = None;
    let mut cpus = [None; 3];
    for line in text.lines() {
        let (key, value) = line.split_once(' ')?;
        let value: usize = value.trim().parse().ok()?;
        match ROLES.iter().position(|r| *r == key) {
            Some(i) => cpus[i] = Some(value),
            None if key == "pid" => pid = Some(u32::try_from(value).ok()?),
            None => return None,
        }
    }
    Some((pid?, cpus))
}

/// Where the children go given the cores other stacks use, and what to
/// tell the user.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoreChoice {
    pub placement: Placement,
    /// Moved off cores another stack uses: which, and where to.
    pub moved: Option<String>,
    /// Cores shared with other stacks after the choice: the warning.
    pub shared: Option<String>,
}

/// Chooses the children's cores beside the stacks `others`: `wanted` is
/// the plan's placement, `explicit` whether the user gave `--cores` (kept
/// as given), `allowed` the cores this process may use. Each distinct core
/// of `wanted` moves to a core no other stack uses (the plan's own first,
/// then the others in order) while there are such; a core left without
/// one stays where it was, unless another of ours already took it: then
/// it takes a core of the plan not taken yet, so that the plant stays
/// alone on its core. Whatever ends up on another stack's core is named in
/// the warning.
pub fn choose_cores(
    wanted: &Placement,
    explicit: bool,
    allowed: &[usize],
    others: &[InUse],
) -> CoreChoice {
    let busy = |c: usize| others.iter().any(|o| o.cpus.contains(&Some(c)));
    let mut distinct: Vec<usize> = Vec::new();
    for c in wanted.cpus.iter().flatten() {
        if !distinct.contains(c) {
            distinct.push(*c);
        }
    }
    let mut chosen: Vec<usize> = distinct.clone();
    if !explicit {
        let mut free: Vec<usize> = distinct.iter().copied().filter(|c| !busy(*c)).collect();
        free.extend(
            allowed
                .iter()
                .copied()
                .filter(|c| !busy(*c) && !distinct.contains(c)),
        );
        let mut free = free.into_iter();
        chosen.clear();
        for d in &distinct {
            let pick = match free.next() {
                Some(c) => c,
                None if !chosen.contains(d) => *d,
                None => distinct
                    .iter()
                    .copied()
                    .find(|c| !chosen.contains(c))
                    .unwrap_or(*d),
            };
            chosen.push(pick);
        }
    }
    let map = |c: usize| {
        distinct
            .iter()
            .position(|d| *d == c)
            .map_or(c, |i| chosen[i])
    };
    let placement = Placement {
        priority: wanted.priority,
        cpus: wanted.cpus.map(|c| c.map(map)),
    };
    let list = |cs: &[usize]| {
        cs.iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(",")
    };
    let moved = (chosen != distinct).then(|| {
        let names: Vec<String> = others.iter().map(|o| format!("'{}'", o.stack)).collect();
        let taken: Vec<usize> = distinct.iter().copied().filter(|c| busy(*c)).collect();
        format!(
            "cores {} are in use by stack {}: the children run on cores {} instead (plant on {})",
            list(&taken),
            names.join(", "),
            list(&chosen),
            list(&placement.cpus[0].into_iter().collect::<Vec<_>>())
        )
    });
    let sharing: Vec<String> = others
        .iter()
        .filter_map(|o| {
            let mut common: Vec<usize> = placement
                .cpus
                .iter()
                .flatten()
                .copied()
                .filter(|c| o.cpus.contains(&Some(*c)))
                .collect();
            common.sort_unstable();
            common.dedup();
            (!common.is_empty()).then(|| {
                format!(
                    "stack '{}' (supervisor pid {}) on cores {}",
                    o.stack,
                    o.pid,
                    list(&common)
                )
            })
        })
        .collect();
    let shared = (!sharing.is_empty()).then(|| {
        format!(
            "this stack shares cores with {}: both lose ticks to each other{}",
            sharing.join(", "),
            if explicit {
                "; give it other --cores"
            } else {
                "; no core is free of them here (give the stacks --cores of their own on a larger machine, or run one with --rt off)"
            }
        )
    });
    CoreChoice {
        placement,
        moved,
        shared,
    }
}

/// The stacks other than `me` that run now and publish their cores.
pub fn cores_of_others(me: &maglev_bus::StackName) -> Vec<InUse> {
    let Ok(rd) = std::fs::read_dir(maglev_bus::stack::ROOT_BASE) else {
        return Vec::new();
    };
    let mut found: Vec<InUse> = rd
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_str() != Some(me.as_str()))
        .filter_map(|e| {
            let text = std::fs::read_to_string(e.path().join(CORES_FILE)).ok()?;
            let (pid, cpus) = parse_cores_text(&text)?;
            crate::info::supervisor_runs(pid).then(|| InUse {
                stack: e.file_name().to_string_lossy().into_owned(),
                pid,
                cpus,
            })
        })
        .collect();
    found.sort_by(|a, b| a.stack.cmp(&b.stack));
    found
}

/// Writes `stack`'s [`CORES_FILE`] (mode 0600, replaced whole), naming this
/// process and `placement`'s cores; nothing when no child is pinned.
pub fn publish(stack: &maglev_bus::StackName, placement: &Placement) -> anyhow::Result<()> {
    if placement.cpus.iter().all(Option::is_none) {
        return Ok(());
    }
    maglev_bus::stack::prepare_root(stack)
        .with_context(|| format!("cannot create {}", stack.root_path().display()))?;
    let path = stack.root_path().join(CORES_FILE);
    let text = cores_text(std::process::id(), &placement.cpus);
    maglev_bus::stack::write_private(&path, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn other(stack: &str, cpus: [usize; 3]) -> InUse {
        InUse {
            stack: stack.into(),
            pid: 42,
            cpus: cpus.map(Some),
        }
    }

    #[test]
    fn the_cores_file_round_trips_and_refuses_what_it_is_not() {
        let cpus = [Some(0), Some(1), Some(1)];
        assert_eq!(parse_cores_text(&cores_text(7, &cpus)), Some((7, cpus)));
        assert_eq!(
            parse_cores_text(&cores_text(7, &[None, Some(3), None])),
            Some((7, [None, Some(3), None]))
        );
        for bad in [
            "",
            "plant 0\n",
            "pid x\n",
            "pid 1\nplant -1\n",
            "pid 1\nmagnet 2\n",
            "pid 1\nplant\n",
        ] {
            assert_eq!(parse_cores_text(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn a_second_stack_moves_to_free_cores_when_there_are_any() {
        let wanted = placement(&[0, 1], Some(80));
        let first = [other("a", [0, 1, 1])];
        let c = choose_cores(&wanted, false, &[0, 1, 2, 3], &first);
        assert_eq!(c.placement.cpus, [Some(2), Some(3), Some(3)]);
        assert_eq!(c.placement.priority, Some(80));
        assert!(c
            .moved
            .is_some_and(|m| m.contains("stack 'a'") && m.contains("cores 2,3 instead")));
        assert_eq!(c.shared, None);
        // Alone, it keeps its cores and says nothing.
        let c = choose_cores(&wanted, false, &[0, 1, 2, 3], &[]);
        assert_eq!((c.placement, c.moved, c.shared), (wanted, None, None));
        // A core of its own that is free stays first in line.
        let c = choose_cores(&wanted, false, &[0, 1, 2, 3], &[other("a", [0, 3, 3])]);
        assert_eq!(c.placement.cpus, [Some(1), Some(2), Some(2)]);
    }

    #[test]
    fn on_two_cores_the_second_stack_shares_and_names_the_first() {
        let wanted = placement(&[0, 1], Some(80));
        let first = [other("rig-a", [0, 1, 1])];
        let c = choose_cores(&wanted, false, &[0, 1], &first);
        assert_eq!(c.placement, wanted);
        assert_eq!(c.moved, None);
        let w = c.shared.expect("a warning");
        assert!(
            w.contains("stack 'rig-a'") && w.contains("cores 0,1"),
            "{w}"
        );
    }

    #[test]
    fn one_free_core_takes_the_plant_alone() {
        let wanted = placement(&[0, 1], Some(80));
        // Core 1 is free: the plant goes there, sensor and controller to 0.
        let c = choose_cores(&wanted, false, &[0, 1], &[other("a", [0, 0, 0])]);
        assert_eq!(c.placement.cpus, [Some(1), Some(0), Some(0)]);
        let m = c.moved.expect("a move");
        assert!(m.starts_with("cores 0 are in use"), "{m}");
        let w = c.shared.expect("a warning");
        assert!(w.contains("on cores 0") && !w.contains("0,1"), "{w}");
    }

    #[test]
    fn cores_the_user_gave_are_kept_and_a_sharing_is_named() {
        let wanted = placement(&[0, 1], None);
        let c = choose_cores(&wanted, true, &[0, 1, 2, 3], &[other("a", [1, 2, 2])]);
        assert_eq!((c.placement, c.moved), (wanted, None));
        let w = c.shared.expect("a warning");
        assert!(w.contains("cores 1") && w.contains("--cores"), "{w}");
        // Nothing pinned: nothing to choose.
        let none = Placement::default();
        let c = choose_cores(&none, false, &[0, 1], &[other("a", [0, 1, 1])]);
        assert_eq!((c.placement, c.moved, c.shared), (none, None, None));
    }
}

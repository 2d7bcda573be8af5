//! Real-time process setup. Each call says precisely what the system refused
//! and how to allow it, because on a laptop or CI runner most of this is
//! denied and the loops must still run (with a warning) unless asked not to.

use std::io;

use thread_priority::{
    set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ThreadPriority,
    ThreadPriorityValue, ThreadSchedulePolicy,
};

use crate::error::BusError;

fn rt_error(what: String, hint: &'static str) -> BusError {
    BusError::Rt {
        what,
        source: io::Error::last_os_error(),
        hint,
    }
}

/// Sets this thread's timer slack: with the default 50 µs, absolute sleeps
/// wake ~50 µs later than asked.
pub fn set_timer_slack_ns(ns: u64) -> Result<(), BusError> {
    // SAFETY: PR_SET_TIMERSLACK takes one unsigned long argument.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if rc != 0 {
        return Err(rt_error(
            format!("set timer slack to {ns} ns"),
            "prctl(PR_SET_TIMERSLACK) should always work on Linux",
        ));
    }
    Ok(())
}

/// Locks all current and future pages in RAM, so a page fault never stalls
/// a loop.
pub fn lock_memory() -> Result<(), BusError> {
    // SAFETY: plain syscall with flag arguments.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc != 0 {
        return Err(rt_error(
            "lock memory (mlockall)".to_string(),
            "raise the locked-memory limit (`ulimit -l unlimited`, memlock in /etc/security/limits.conf) or grant CAP_IPC_LOCK",
        ));
    }
    Ok(())
}

/// SCHED_FIFO as `thread-priority` names it.
const FIFO: ThreadSchedulePolicy =
    ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);

const FIFO_HINT: &str = "grant CAP_SYS_NICE (`setcap cap_sys_nice+ep <binary>`), raise rtprio (`ulimit -r 99`, rtprio in /etc/security/limits.conf), or run with --rt off";

fn check_fifo_priority(prio: i32) -> Result<(), BusError> {
    // sched_get_priority_min/max(SCHED_FIFO), through thread-priority.
    let edge = |r: Result<i32, thread_priority::Error>| {
        r.map_err(|e| BusError::Rt {
            what: "query the SCHED_FIFO priority range".to_string(),
            source: priority_io_error(e),
            hint: "sched_get_priority_min/max(SCHED_FIFO) should always work on Linux",
        })
    };
    let min = edge(ThreadPriority::min_value_for_policy(FIFO))?;
    let max = edge(ThreadPriority::max_value_for_policy(FIFO))?;
    if prio < min || prio > max {
        return Err(BusError::InvalidArgument(format!(
            "SCHED_FIFO priority {prio} is outside {min}..={max}"
        )));
    }
    Ok(())
}

/// A `thread-priority` error as the `io::Error` it stands for: the errno
/// itself when the system refused, so the message reads as before
/// ("Operation not permitted (os error 1)").
fn priority_io_error(e: thread_priority::Error) -> io::Error {
    match e {
        thread_priority::Error::OS(code) => io::Error::from_raw_os_error(code),
        other => io::Error::other(format!("thread-priority: {other}")),
    }
}

/// Maps a failure of `set_thread_priority_and_policy` for `prio` into
/// [`BusError`], naming the priority and what to do.
fn fifo_error(prio: i32, e: thread_priority::Error) -> BusError {
    let what = format!("set SCHED_FIFO priority {prio}");
    match e {
        thread_priority::Error::OS(_) => BusError::Rt {
            what,
            source: priority_io_error(e),
            hint: FIFO_HINT,
        },
        thread_priority::Error::PriorityNotInRange(range) => {
            BusError::InvalidArgument(format!(
                "SCHED_FIFO priority {prio} is outside {}..={}",
                range.start(),
                range.end()
            ))
        }
        // Priority/Ffi: thread-priority could not express the request.
        other => BusError::Rt {
            what,
            source: priority_io_error(other),
            hint: "thread-priority could not express this priority; this is a bug in maglev-bus, please report it",
        },
    }
}

fn check_cpu(cpu: usize) -> Result<(), BusError> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(BusError::InvalidArgument(format!(
            "CPU {cpu} is beyond CPU_SETSIZE ({})",
            libc::CPU_SETSIZE
        )));
    }
    Ok(())
}

/// Switches the calling thread to SCHED_FIFO at `prio` (1..=99 on Linux).
pub fn set_fifo_priority(prio: i32) -> Result<(), BusError> {
    set_fifo_priority_of(thread_native_id(), prio)
}

/// Switches thread `thread` of this process (a `pthread_t`, as
/// `JoinHandleExt::as_pthread_t` gives it) to SCHED_FIFO at `prio`.
pub fn set_fifo_priority_of(thread: libc::pthread_t, prio: i32) -> Result<(), BusError> {
    check_fifo_priority(prio)?;
    // For a real-time policy thread-priority passes a `Crossplatform` value
    // through unchanged as sched_priority (`ThreadPriority::to_posix` only
    // checks it against sched_get_priority_min/max; the 0..=99 → niceness
    // scaling is for the normal policies), so the thread gets exactly
    // `prio`. `ThreadPriority::Os` would say so more plainly, but its value
    // cannot be built on Unix (private field, constructor on Windows only).
    let value = u8::try_from(prio)
        .ok()
        .and_then(|p| ThreadPriorityValue::try_from(p).ok())
        .ok_or_else(|| {
            BusError::InvalidArgument(format!(
                "SCHED_FIFO priority {prio} is outside {}..={}",
                ThreadPriorityValue::MIN,
                ThreadPriorityValue::MAX
            ))
        })?;
    // pthread_setschedparam(thread, SCHED_FIFO, ..): that thread only.
    set_thread_priority_and_policy(thread, ThreadPriority::Crossplatform(value), FIFO)
        .map_err(|e| fifo_error(prio, e))
}

/// Pins the calling thread to CPU `cpu`.
pub fn pin_to_cpu(cpu: usize) -> Result<(), BusError> {
    // SAFETY: pthread_self has no preconditions.
    pin_thread_to_cpu(unsafe { libc::pthread_self() }, cpu)
}

/// Pins thread `thread` of this process (one that has not ended) to CPU
/// `cpu`.
pub fn pin_thread_to_cpu(thread: libc::pthread_t, cpu: usize) -> Result<(), BusError> {
    check_cpu(cpu)?;
    // SAFETY: cpu_set_t is plain data; zeroed is the empty set. CPU_SET is
    // in range (checked above); the caller names a live thread.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        libc::CPU_SET(cpu, &mut set);
        libc::pthread_setaffinity_np(thread, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc != 0 {
        return Err(BusError::Rt {
            what: format!("pin to CPU {cpu}"),
            source: io::Error::from_raw_os_error(rc),
            hint: "the CPU must exist and be in this process's allowed set (see `nproc`, `taskset -p $$`, the cgroup cpuset)",
        });
    }
    Ok(())
}

/// How hard to insist on real-time setup.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RtMode {
    /// Change nothing (tests, development).
    Off,
    /// Try everything, report what failed, carry on.
    #[default]
    Warn,
    /// Fail at the first refusal (timing measurements that must be valid).
    Strict,
}

impl std::str::FromStr for RtMode {
    type Err = BusError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "off" => Ok(Self::Off),
            "warn" => Ok(Self::Warn),
            "strict" => Ok(Self::Strict),
            _ => Err(BusError::InvalidArgument(format!(
                "real-time mode {s:?}: expected off, warn or strict"
            ))),
        }
    }
}

impl std::fmt::Display for RtMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Off => "off",
            Self::Warn => "warn",
            Self::Strict => "strict",
        })
    }
}

/// What [`apply_rt_outcome`] achieved: [`crate::samples::rt_bits`] and the
/// warnings for what it could not set.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtOutcome {
    pub achieved: u32,
    pub warnings: Vec<String>,
}

/// The environment variable that makes steps of the real-time setup fail
/// as if the system refused them (`fifo`, `pin`, `lock`, comma-separated):
/// how tests check `--rt strict` and `warn` without dropping root.
pub const DENY_ENV: &str = "MAGLEV_RT_DENY";

fn denied(step: &str, what: &str) -> Result<(), BusError> {
    let deny = std::env::var(DENY_ENV).unwrap_or_default();
    if deny.split(',').any(|s| s.trim() == step) {
        return Err(BusError::Rt {
            what: what.to_string(),
            source: std::io::Error::from_raw_os_error(libc::EPERM),
            hint: "refused on purpose because MAGLEV_RT_DENY names this step; unset it",
        });
    }
    Ok(())
}

/// [`apply_rt_outcome`], returning only the warnings.
pub fn apply_rt(
    mode: RtMode,
    prio: Option<i32>,
    cpu: Option<usize>,
) -> Result<Vec<String>, BusError> {
    apply_rt_outcome(mode, prio, cpu).map(|o| o.warnings)
}

/// Applies timer slack 1 ns, locked memory, CPU pinning (if `cpu`) and
/// SCHED_FIFO (if `prio`), in that order, to the calling thread. Call it in
/// the loop's thread, before the loop. Returns what it achieved and the
/// warnings (`Warn`), or the first failure (`Strict`). Invalid arguments
/// are an error in both modes: they are a configuration mistake, not a
/// refusal of the system.
pub fn apply_rt_outcome(
    mode: RtMode,
    prio: Option<i32>,
    cpu: Option<usize>,
) -> Result<RtOutcome, BusError> {
    use crate::samples::rt_bits;
    let mut out = RtOutcome::default();
    if mode == RtMode::Off {
        return Ok(out);
    }
    if let Some(p) = prio {
        check_fifo_priority(p)?;
    }
    if let Some(c) = cpu {
        check_cpu(c)?;
    }
    let mut step = |bit: u32, result: Result<(), BusError>| match result {
        Ok(()) => {
            out.achieved |= bit;
            Ok(())
        }
        Err(e) if mode == RtMode::Strict => Err(e),
        Err(e) => {
            out.warnings.push(format!("real-time setup: {e}"));
            Ok(())
        }
    };
    step(0, set_timer_slack_ns(1))?;
    step(
        rt_bits::LOCKED,
        denied("lock", "lock memory").and_then(|()| lock_memory()),
    )?;
    if let Some(c) = cpu {
        step(
            rt_bits::PINNED,
            denied("pin", &format!("pin to CPU {c}")).and_then(|()| pin_to_cpu(c)),
        )?;
    }
    if let Some(p) = prio {
        step(
            rt_bits::FIFO,
            denied("fifo", &format!("set SCHED_FIFO priority {p}"))
                .and_then(|()| set_fifo_priority(p)),
        )?;
    }
    Ok(out)
}

/// The calling thread's scheduling policy and priority when saved, put
/// back when dropped: for a thread that is real-time only for a while
/// (the supervisor through a run, then its baselines and reports).
pub struct SchedRestore {
    policy: libc::c_int,
    param: libc::sched_param,
}

impl SchedRestore {
    pub fn save() -> SchedRestore {
        let mut param = libc::sched_param { sched_priority: 0 };
        // SAFETY: pid 0 is the calling thread; `param` is a valid out
        // pointer. On failure the defaults (SCHED_OTHER, 0) are restored.
        let policy = unsafe {
            let p = libc::sched_getscheduler(0);
            if p < 0 || libc::sched_getparam(0, &mut param) != 0 {
                param.sched_priority = 0;
                libc::SCHED_OTHER
            } else {
                p
            }
        };
        SchedRestore { policy, param }
    }
}

impl Drop for SchedRestore {
    fn drop(&mut self) {
        // SAFETY: as in `save`; a refusal leaves the thread as it is.
        unsafe { libc::sched_setscheduler(0, self.policy, &self.param) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_does_nothing() {
        assert!(apply_rt(RtMode::Off, Some(200), Some(100_000))
            .unwrap()
            .is_empty());
    }

    #[test]
    fn timer_slack_works() {
        set_timer_slack_ns(1).unwrap();
        // SAFETY: PR_GET_TIMERSLACK returns the slack as the result.
        let slack = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
        assert_eq!(slack, 1);
    }

    #[test]
    fn bad_arguments_are_errors() {
        assert!(matches!(
            set_fifo_priority(1000),
            Err(BusError::InvalidArgument(_))
        ));
        assert!(matches!(
            pin_to_cpu(1 << 20),
            Err(BusError::InvalidArgument(_))
        ));
    }

    /// The policy and priority of the calling thread, read back with libc
    /// (not through thread-priority, which set them).
    fn own_policy_and_priority() -> (i32, i32) {
        // SAFETY: pid 0 is the calling thread; `param` is a valid out-pointer.
        unsafe {
            let policy = libc::sched_getscheduler(0);
            let mut param = libc::sched_param { sched_priority: -1 };
            assert_eq!(libc::sched_getparam(0, &mut param), 0);
            (policy, param.sched_priority)
        }
    }

    #[test]
    fn fifo_priority_is_exactly_the_one_asked_for() {
        let before = own_policy_and_priority();
        for prio in [1, 10, 50, 99] {
            // A thread of its own, which ends with its SCHED_FIFO.
            let got = std::thread::spawn(move || match set_fifo_priority(prio) {
                Err(BusError::Rt { source, .. }) if source.raw_os_error() == Some(libc::EPERM) => {
                    None
                }
                r => {
                    r.unwrap();
                    Some(own_policy_and_priority())
                }
            })
            .join()
            .unwrap();
            match got {
                None => {
                    eprintln!("skipped: SCHED_FIFO refused (EPERM); run as root or with CAP_SYS_NICE to check it");
                    return;
                }
                Some(got) => assert_eq!(got, (libc::SCHED_FIFO, prio), "priority {prio}"),
            }
        }
        // Only the calling thread changed.
        assert_eq!(own_policy_and_priority(), before);
    }

    #[test]
    fn refusal_names_the_priority_and_the_remedy() {
        let e = fifo_error(10, thread_priority::Error::OS(libc::EPERM)).to_string();
        assert!(
            e.starts_with("cannot set SCHED_FIFO priority 10: ")
                && e.contains("os error 1")
                && e.contains("CAP_SYS_NICE"),
            "{e}"
        );
        match fifo_error(0, thread_priority::Error::PriorityNotInRange(1..=99)) {
            BusError::InvalidArgument(m) => {
                assert!(m.contains("priority 0 is outside 1..=99"), "{m}")
            }
            other => panic!("{other}"),
        }
    }

    #[test]
    fn invalid_arguments_fail_before_touching_anything() {
        // Would otherwise mlockall the whole test process.
        for mode in [RtMode::Warn, RtMode::Strict] {
            assert!(matches!(
                apply_rt(mode, Some(1000), None),
                Err(BusError::InvalidArgument(_))
            ));
            assert!(matches!(
                apply_rt(mode, None, Some(1 << 20)),
                Err(BusError::InvalidArgument(_))
            ));
        }
    }

    #[test]
    fn mode_parses() {
        assert_eq!("Strict".parse::<RtMode>().unwrap(), RtMode::Strict);
        assert_eq!("off".parse::<RtMode>().unwrap(), RtMode::Off);
        assert!("fast".parse::<RtMode>().is_err());
    }
}

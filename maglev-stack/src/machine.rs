//! What this machine offers the real-time loops, and why a run may miss
//! its deadlines here: `supervisor doctor`. Each check reads what the
//! kernel says (the scheduler, limits, `/sys`, `/proc`) and judges it with
//! a pure function, so that the judgement is testable on any machine.

use serde::Serialize;
use std::path::{Path, PathBuf};

/// How a check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Ok,
    /// The loops run, with worse timing than the machine could give.
    Warn,
    /// What real time needs cannot be had: the loops run as ordinary
    /// processes (`--rt warn`) or not at all (`--rt strict`).
    Fail,
}

impl Status {
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Warn => "warn",
            Status::Fail => "FAIL",
        }
    }
}

/// One check: its name, its outcome, what was found and what to do.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    pub name: &'static str,
    pub status: Status,
    pub detail: String,
    /// What would make it `ok`; empty where it is.
    pub fix: String,
}

impl Finding {
    fn new(name: &'static str, status: Status, detail: impl Into<String>, fix: &str) -> Finding {
        Finding {
            name,
            status,
            detail: detail.into(),
            fix: match status {
                Status::Ok => String::new(),
                _ => fix.to_string(),
            },
        }
    }
}

/// The names of the checks, in the order [`survey`] makes them.
pub const CHECKS: [&str; 10] = [
    "sched_fifo",
    "memlock",
    "rt_throttling",
    "cores",
    "isolated_cores",
    "cpu_governor",
    "kernel_preemption",
    "hypervisor",
    "dev_shm",
    "cyclictest",
];

/// Every check, on this machine.
pub fn survey() -> Vec<Finding> {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    let governors: Vec<String> = crate::placement::allowed_cpus()
        .iter()
        .filter_map(|c| {
            read(&format!(
                "/sys/devices/system/cpu/cpu{c}/cpufreq/scaling_governor"
            ))
        })
        .map(|g| g.trim().to_string())
        .collect();
    vec![
        sched_fifo(probe_fifo()),
        memlock(memlock_limit(), is_root()),
        rt_throttling(
            read("/proc/sys/kernel/sched_rt_runtime_us").and_then(|t| t.trim().parse().ok()),
            read("/proc/sys/kernel/sched_rt_period_us").and_then(|t| t.trim().parse().ok()),
        ),
        cores(crate::placement::allowed_cpus().len()),
        isolated_cores(read("/sys/devices/system/cpu/isolated").as_deref()),
        cpu_governor(&governors),
        kernel_preemption(&kernel_version(), read("/sys/kernel/realtime").as_deref()),
        hypervisor(read("/proc/cpuinfo").as_deref().unwrap_or("")),
        dev_shm(shm_free_bytes(Path::new("/dev/shm"))),
        cyclictest(find_in_path("cyclictest")),
    ]
}

/// Whether a thread of this process may take SCHED_FIFO: tried on a
/// thread of its own, which ends at once.
fn probe_fifo() -> Result<(), String> {
    std::thread::spawn(|| maglev_bus::rt::set_fifo_priority(1).map_err(|e| e.to_string()))
        .join()
        .unwrap_or_else(|_| Err("the probe thread panicked".into()))
}

pub fn sched_fifo(probe: Result<(), String>) -> Finding {
    match probe {
        Ok(()) => Finding::new(
            "sched_fifo",
            Status::Ok,
            "this user may run threads at SCHED_FIFO",
            "",
        ),
        Err(e) => Finding::new(
            "sched_fifo",
            Status::Fail,
            format!(
                "SCHED_FIFO is refused ({}): the loops would run at SCHED_OTHER, behind every other process",
                e.split(';').next().unwrap_or(&e).trim()
            ),
            "run as root, or give the binaries CAP_SYS_NICE (setcap cap_sys_nice+ep target/release/*-proc target/release/supervisor), or allow rtprio 99 for this user in /etc/security/limits.conf",
        ),
    }
}

/// The soft RLIMIT_MEMLOCK, bytes; `None`: unlimited.
fn memlock_limit() -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes the struct it is given.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut r) };
    if rc != 0 || r.rlim_cur == libc::RLIM_INFINITY {
        return None;
    }
    Some(r.rlim_cur)
}

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// Memory the stack's processes lock (`mlockall`: code, heap, stacks and
/// the shared memory they map), each within the limit: VmLck of a
/// suspension run here was 21 MB for plant-proc and sensor-proc, 89 MB
/// for control-proc and 325 MB for the supervisor. Below this a lock fails.
pub const MEMLOCK_NEEDED: u64 = 512 << 20;

pub fn memlock(limit: Option<u64>, root: bool) -> Finding {
    match (limit, root) {
        (None, _) => Finding::new("memlock", Status::Ok, "no limit on locked memory", ""),
        (Some(_), true) => Finding::new(
            "memlock",
            Status::Ok,
            "root: the limit on locked memory does not apply (CAP_IPC_LOCK)",
            "",
        ),
        (Some(l), false) if l >= MEMLOCK_NEEDED => Finding::new(
            "memlock",
            Status::Ok,
            format!("{} MiB may be locked", l >> 20),
            "",
        ),
        (Some(l), false) => Finding::new(
            "memlock",
            Status::Fail,
            format!(
                "only {} KiB may be locked, where the supervisor locks about 325 MB: mlockall fails, and a page fault can stall a loop",
                l >> 10
            ),
            "raise memlock for this user (ulimit -l unlimited, or memlock unlimited in /etc/security/limits.conf)",
        ),
    }
}

pub fn rt_throttling(runtime_us: Option<i64>, period_us: Option<i64>) -> Finding {
    match (runtime_us, period_us) {
        (Some(-1), _) => Finding::new(
            "rt_throttling",
            Status::Ok,
            "off: a real-time thread may run the whole period",
            "",
        ),
        (Some(r), Some(p)) if p > 0 && r >= p => Finding::new(
            "rt_throttling",
            Status::Ok,
            "off (the runtime is the whole period): a real-time thread may run the whole period, and a runaway one keeps its core",
            "",
        ),
        (Some(r), Some(p)) if p > 0 => Finding::new(
            "rt_throttling",
            Status::Ok,
            format!(
                "real-time threads get at most {:.0} % of each {} ms (the loops use a fraction of it; a runaway one cannot hold its core)",
                100.0 * r as f64 / p as f64,
                p / 1000
            ),
            "",
        ),
        _ => Finding::new(
            "rt_throttling",
            Status::Warn,
            "the kernel does not say how real-time threads are throttled",
            "check /proc/sys/kernel/sched_rt_runtime_us",
        ),
    }
}

pub fn cores(n: usize) -> Finding {
    if n >= 2 {
        Finding::new(
            "cores",
            Status::Ok,
            format!("{n} cores this process may run on"),
            "",
        )
    } else {
        Finding::new(
            "cores",
            Status::Warn,
            format!("{n} core: the three loops and the supervisor take turns on it"),
            "give the stack two cores or more (taskset, the cgroup's cpuset)",
        )
    }
}

pub fn isolated_cores(isolated: Option<&str>) -> Finding {
    match isolated.map(str::trim) {
        Some(list) if !list.is_empty() => Finding::new(
            "isolated_cores",
            Status::Ok,
            format!("cores {list} are isolated: give them to the loops with --cores"),
            "",
        ),
        _ => Finding::new(
            "isolated_cores",
            Status::Warn,
            "no isolated cores: the loops share their cores with the rest of the machine",
            "boot with isolcpus=, nohz_full= and rcu_nocbs= on the cores for the loops, and run with --cores",
        ),
    }
}

pub fn cpu_governor(governors: &[String]) -> Finding {
    if governors.is_empty() {
        return Finding::new(
            "cpu_governor",
            Status::Ok,
            "no cpufreq governor (fixed clock, or a virtual machine's host decides)",
            "",
        );
    }
    let slow: Vec<&String> = governors.iter().filter(|g| *g != "performance").collect();
    match slow.first() {
        None => Finding::new(
            "cpu_governor",
            Status::Ok,
            "every core at the performance governor",
            "",
        ),
        Some(g) => Finding::new(
            "cpu_governor",
            Status::Warn,
            format!(
                "{} of {} cores at '{g}': a core waking from a low clock is late",
                slow.len(),
                governors.len()
            ),
            "cpupower frequency-set -g performance (or write performance to /sys/devices/system/cpu/cpu*/cpufreq/scaling_governor)",
        ),
    }
}

/// `uname -v` and `-r`: the kernel's build string names its preemption.
fn kernel_version() -> String {
    // SAFETY: a zeroed utsname is valid; uname fills it with NUL-ended strings.
    let mut u: libc::utsname = unsafe { std::mem::zeroed() };
    if unsafe { libc::uname(&mut u) } != 0 {
        return String::new();
    }
    let field = |f: &[libc::c_char]| {
        let bytes: Vec<u8> = f
            .iter()
            .take_while(|c| **c != 0)
            .map(|c| *c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    };
    format!("{} {}", field(&u.release), field(&u.version))
}

pub fn kernel_preemption(version: &str, realtime_flag: Option<&str>) -> Finding {
    if realtime_flag.map(str::trim) == Some("1") || version.contains("PREEMPT_RT") {
        return Finding::new("kernel_preemption", Status::Ok, "a PREEMPT_RT kernel", "");
    }
    let kind = if version.contains("PREEMPT_DYNAMIC") {
        "a PREEMPT_DYNAMIC kernel"
    } else if version.contains("PREEMPT") {
        "a PREEMPT kernel"
    } else {
        "a kernel without full preemption"
    };
    Finding::new(
        "kernel_preemption",
        Status::Warn,
        format!("{kind}, not PREEMPT_RT: a wake-up can wait behind the kernel for a millisecond or more"),
        "boot a PREEMPT_RT kernel (Debian: linux-image-rt-amd64) where the worst case matters",
    )
}

pub fn hypervisor(cpuinfo: &str) -> Finding {
    let virtual_machine = cpuinfo
        .lines()
        .filter(|l| l.starts_with("flags"))
        .any(|l| l.split_whitespace().any(|f| f == "hypervisor"));
    if virtual_machine {
        Finding::new(
            "hypervisor",
            Status::Warn,
            "a virtual machine: its host can stall a virtual CPU for milliseconds, which no setting here prevents (cyclictest shows it)",
            "measure on bare metal, or with dedicated, pinned virtual CPUs, where the tail matters",
        )
    } else {
        Finding::new("hypervisor", Status::Ok, "bare metal", "")
    }
}

/// Free bytes of the file system at `path`.
fn shm_free_bytes(path: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
    // SAFETY: a zeroed statvfs is valid; statvfs fills it.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return None;
    }
    Some(s.f_bavail as u64 * s.f_frsize as u64)
}

/// Room in /dev/shm a stack takes with room to spare: its services'
/// segments are some MiB.
pub const SHM_NEEDED: u64 = 64 << 20;

pub fn dev_shm(free: Option<u64>) -> Finding {
    match free {
        Some(f) if f >= SHM_NEEDED => Finding::new(
            "dev_shm",
            Status::Ok,
            format!("{} MiB free in /dev/shm", f >> 20),
            "",
        ),
        Some(f) => Finding::new(
            "dev_shm",
            Status::Fail,
            format!("only {} MiB free in /dev/shm: a stack's services cannot be made", f >> 20),
            "free /dev/shm (supervisor clean --name STACK for stacks that left files), or enlarge it (mount -o remount,size=256M /dev/shm)",
        ),
        None => Finding::new(
            "dev_shm",
            Status::Fail,
            "/dev/shm is missing: iceoryx2 keeps a stack's shared memory there",
            "mount a tmpfs on /dev/shm",
        ),
    }
}

fn find_in_path(program: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(program))
            .find(|p| p.is_file())
    })
}

pub fn cyclictest(found: Option<PathBuf>) -> Finding {
    match found {
        Some(p) => Finding::new(
            "cyclictest",
            Status::Ok,
            format!(
                "{}: `supervisor latency` measures its baseline with it",
                p.display()
            ),
            "",
        ),
        None => Finding::new(
            "cyclictest",
            Status::Warn,
            "not installed: `supervisor latency` reports no baseline of the machine's own wake-ups",
            "apt-get install rt-tests",
        ),
    }
}

/// The findings as a table, with what to do under each that is not ok.
pub fn text(findings: &[Finding]) -> String {
    let mut s = String::new();
    for f in findings {
        s.push_str(&format!(
            "{:<18} {:<5} {}\n",
            f.name,
            f.status.as_str(),
            f.detail
        ));
        if !f.fix.is_empty() {
            s.push_str(&format!("{:<18} {:<5} fix: {}\n", "", "", f.fix));
        }
    }
    let count = |st| findings.iter().filter(|f| f.status == st).count();
    s.push_str(&format!(
        "{} ok, {} warn, {} fail\n",
        count(Status::Ok),
        count(Status::Warn),
        count(Status::Fail)
    ));
    s
}

/// The findings as one JSON object: `checks`, and `ok` (no check failed).
pub fn json(findings: &[Finding]) -> serde_json::Value {
    serde_json::json!({
        "checks": findings,
        "ok": findings.iter().all(|f| f.status != Status::Fail),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_check_judges_what_the_kernel_says() {
        assert_eq!(sched_fifo(Ok(())).status, Status::Ok);
        let denied = sched_fifo(Err("Operation not permitted; grant CAP_SYS_NICE".into()));
        assert_eq!(denied.status, Status::Fail);
        assert!(
            denied.detail.contains("(Operation not permitted)"),
            "{}",
            denied.detail
        );
        assert!(denied.fix.contains("CAP_SYS_NICE"));

        assert_eq!(memlock(None, false).status, Status::Ok);
        assert_eq!(memlock(Some(64 << 10), true).status, Status::Ok);
        let low = memlock(Some(64 << 10), false);
        assert_eq!(low.status, Status::Fail);
        assert!(low.detail.contains("64 KiB"), "{}", low.detail);
        assert_eq!(memlock(Some(MEMLOCK_NEEDED), false).status, Status::Ok);

        let t = rt_throttling(Some(950_000), Some(1_000_000));
        assert!(
            t.status == Status::Ok && t.detail.contains("95 %"),
            "{}",
            t.detail
        );
        assert_eq!(rt_throttling(Some(-1), None).status, Status::Ok);
        let off = rt_throttling(Some(1_000_000), Some(1_000_000));
        assert!(off.detail.starts_with("off"), "{}", off.detail);
        assert_eq!(rt_throttling(None, None).status, Status::Warn);

        assert_eq!(cores(1).status, Status::Warn);
        assert_eq!(cores(2).status, Status::Ok);

        assert_eq!(isolated_cores(Some("\n")).status, Status::Warn);
        let iso = isolated_cores(Some("2-3\n"));
        assert!(iso.status == Status::Ok && iso.detail.contains("2-3"));

        assert_eq!(cpu_governor(&[]).status, Status::Ok);
        let g = |v: &[&str]| cpu_governor(&v.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        assert_eq!(g(&["performance", "performance"]).status, Status::Ok);
        let save = g(&["performance", "powersave"]);
        assert!(save.status == Status::Warn && save.detail.contains("1 of 2 cores at 'powersave'"));

        let rt = "6.12.0-rt #1 SMP PREEMPT_RT Debian";
        assert_eq!(kernel_preemption(rt, None).status, Status::Ok);
        assert_eq!(kernel_preemption("6.1.0", Some("1\n")).status, Status::Ok);
        let dynamic = kernel_preemption("6.12.0 #1 SMP PREEMPT_DYNAMIC Debian", None);
        assert!(dynamic.status == Status::Warn && dynamic.detail.contains("PREEMPT_DYNAMIC"));
        let none = kernel_preemption("5.10.0 #1 SMP Debian", None);
        assert!(
            none.detail.contains("without full preemption"),
            "{}",
            none.detail
        );

        let vm = "processor\t: 0\nflags\t\t: fpu vme hypervisor lahf_lm\n";
        assert_eq!(hypervisor(vm).status, Status::Warn);
        assert_eq!(
            hypervisor("flags\t\t: fpu vme lahf_lm\n").status,
            Status::Ok
        );
        // A model name that says "hypervisor" is not the flag.
        assert_eq!(
            hypervisor("model name\t: hypervisor cpu\n").status,
            Status::Ok
        );

        assert_eq!(dev_shm(Some(1 << 30)).status, Status::Ok);
        assert_eq!(dev_shm(Some(1 << 20)).status, Status::Fail);
        assert_eq!(dev_shm(None).status, Status::Fail);

        assert_eq!(cyclictest(None).status, Status::Warn);
        assert_eq!(
            cyclictest(Some("/usr/bin/cyclictest".into())).status,
            Status::Ok
        );
    }

    #[test]
    fn the_survey_makes_every_check_once_in_order() {
        let f = survey();
        let names: Vec<&str> = f.iter().map(|f| f.name).collect();
        assert_eq!(names, CHECKS);
        // A fix is given exactly where a check is not ok.
        assert!(f
            .iter()
            .all(|f| f.fix.is_empty() == (f.status == Status::Ok)));
        let t = text(&f);
        assert_eq!(
            t.lines().filter(|l| l.contains("fix:")).count(),
            f.iter().filter(|f| f.status != Status::Ok).count()
        );
        let v = json(&f);
        assert_eq!(v["checks"].as_array().map(Vec::len), Some(CHECKS.len()));
        assert_eq!(v["ok"], f.iter().all(|f| f.status != Status::Fail));
    }
}

//! The operating system's own latency floor, measured in the same run as the
//! stack so that the stack's hops can be compared with it:
//!
//! - [`cyclictest`]: timer wake-up latency (cyclictest, or our equivalent
//!   loop [`own_timer_loop`] when cyclictest is not installed);
//! - [`iceoryx2_hop`]: one raw iceoryx2 publish → event → wake-up hop between
//!   two processes on two cores, with nothing of the stack in between;
//! - [`CpuLoad`]: stress-ng load on chosen cores, for "under load" runs.
//!
//! Every result is a [`LatencyHistogram`] (1 µs buckets, cyclictest's
//! format) with a label saying what actually ran.

use anyhow::{anyhow, bail, Context};
use crossbeam::channel::{self, RecvTimeoutError};
use iceoryx2::prelude::ZeroCopySend;
use maglev_bus::bus::Topic;
use maglev_bus::rt::{pin_to_cpu, set_fifo_priority, set_timer_slack_ns};
use maglev_bus::stats::{LatencyHistogram, HIST_BUCKETS};
use maglev_bus::{monotonic_ns, BusNode, FixedRate, RtMode, StackName, Wake};
use maglev_runtime::child::{die_with_parent, ready_and_wait_for_start, START_WORD};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// One baseline measurement and what produced it.
#[derive(Debug, Clone)]
pub struct Baseline {
    /// What actually ran, e.g. the cyclictest command line.
    pub label: String,
    pub histogram: LatencyHistogram,
}

fn cores_csv(cores: &[usize]) -> String {
    cores
        .iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

/// `name` as an executable file in a directory of `PATH`.
fn find_on_path(name: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join(name))
        .find(|p| {
            p.metadata()
                .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
                .unwrap_or(false)
        })
}

fn check_timer_args(duration: Duration, cores: &[usize], interval_us: u64) -> anyhow::Result<()> {
    if cores.is_empty() {
        bail!("no cores given for the timer baseline: name at least one CPU");
    }
    if interval_us == 0 {
        bail!("timer baseline interval must be at least 1 µs");
    }
    if duration.is_zero() {
        bail!("timer baseline duration must be > 0");
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Timer wake-up latency: cyclictest, or our own loop.

/// Timer wake-up latency on `cores`, one thread per core at SCHED_FIFO
/// `priority`, waking every `interval_us`. Runs
/// `cyclictest -m -p PRIO -i INTERVAL -D SECS -q -h 10000 -a CORES -t N`
/// when cyclictest is on `PATH` (the duration is rounded up to whole
/// seconds, as cyclictest takes it), otherwise [`own_timer_loop`].
pub fn cyclictest(
    duration: Duration,
    cores: &[usize],
    priority: i32,
    interval_us: u64,
) -> anyhow::Result<Baseline> {
    check_timer_args(duration, cores, interval_us)?;
    let Some(exe) = find_on_path("cyclictest") else {
        return timer_loop(
            "own timer loop (cyclictest not installed)",
            duration,
            cores,
            priority,
            interval_us,
        );
    };
    let secs = duration.as_secs_f64().ceil().max(1.0) as u64;
    let args: Vec<String> = [
        "-m",
        "-p",
        &priority.to_string(),
        "-i",
        &interval_us.to_string(),
        "-D",
        &secs.to_string(),
        "-q",
        "-h",
        &HIST_BUCKETS.to_string(),
        "-a",
        &cores_csv(cores),
        "-t",
        &cores.len().to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let label = format!("cyclictest {}", args.join(" "));
    let out = Command::new(&exe)
        .args(&args)
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("cannot run {}", exe.display()))?;
    if !out.status.success() {
        bail!(
            "`{label}` failed ({}): {}; cyclictest needs root or CAP_SYS_NICE and CAP_IPC_LOCK for -p and -m, and the cores must exist",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let histogram = parse_cyclictest_histogram(&text)
        .with_context(|| format!("cannot read the histogram printed by `{label}`"))?;
    Ok(Baseline { label, histogram })
}

/// Parses what `cyclictest -q -h N` prints: `# Histogram`, one row per µs
/// bucket (`000017 000028<TAB>000157`: bucket, then one count per thread),
/// then `# Total:` (per-thread in-histogram counts), `# Min Latencies:`,
/// `# Avg Latencies:`, `# Max Latencies:` (µs) and `# Histogram Overflows:`.
/// The threads are merged into one histogram: bucket counts summed, count =
/// totals + overflows, exact min and max (µs resolution). The sum comes
/// from the per-thread averages (whole µs), so the mean is approximate.
/// Other `#` lines (overflow cycle numbers) are ignored.
pub fn parse_cyclictest_histogram(text: &str) -> anyhow::Result<LatencyHistogram> {
    fn numbers(rest: &str, what: &str) -> anyhow::Result<Vec<u64>> {
        rest.split_whitespace()
            .map(|w| {
                w.parse::<u64>()
                    .map_err(|_| anyhow!("'{w}' in the {what} line is not a number"))
            })
            .collect()
    }
    let mut h = LatencyHistogram::new();
    let mut threads: Option<usize> = None;
    let mut in_buckets: Vec<u64> = Vec::new();
    let (mut total, mut min, mut avg, mut max, mut over) = (None, None, None, None, None);
    let mut seen_header = false;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix('#') {
            let rest = rest.trim();
            let field = |name: &str| rest.strip_prefix(name).map(str::to_string);
            if rest == "Histogram" {
                seen_header = true;
            } else if let Some(r) = field("Total:") {
                total = Some(numbers(&r, "Total")?);
            } else if let Some(r) = field("Min Latencies:") {
                min = Some(numbers(&r, "Min Latencies")?);
            } else if let Some(r) = field("Avg Latencies:") {
                avg = Some(numbers(&r, "Avg Latencies")?);
            } else if let Some(r) = field("Max Latencies:") {
                max = Some(numbers(&r, "Max Latencies")?);
            } else if let Some(r) = field("Histogram Overflows:") {
                over = Some(numbers(&r, "Histogram Overflows")?);
            }
            continue;
        }
        if line.is_empty() || !seen_header {
            continue;
        }
        let row = numbers(line, &format!("histogram row {}", n + 1))?;
        let (&us, counts) = row
            .split_first()
            .ok_or_else(|| anyhow!("empty histogram row {}", n + 1))?;
        let t = *threads.get_or_insert(counts.len());
        if t == 0 || counts.len() != t {
            bail!(
                "histogram row {} has {} thread columns, expected {}",
                n + 1,
                counts.len(),
                t
            );
        }
        in_buckets.resize(t, 0);
        for (sum, c) in in_buckets.iter_mut().zip(counts) {
            *sum += c;
        }
        let c: u64 = counts.iter().sum();
        match h.buckets.get_mut(us as usize) {
            Some(b) => *b = b.saturating_add(u32::try_from(c).unwrap_or(u32::MAX)),
            None => h.overflows += c,
        }
    }
    let t = threads.ok_or_else(|| {
        anyhow!("no histogram rows after '# Histogram': was cyclictest run with -h?")
    })?;
    let need = |v: Option<Vec<u64>>, what: &str| -> anyhow::Result<Vec<u64>> {
        let v = v.ok_or_else(|| anyhow!("the '# {what}' line is missing"))?;
        if v.len() != t {
            bail!("'# {what}' has {} values for {t} threads", v.len());
        }
        Ok(v)
    };
    let total = need(total, "Total:")?;
    let min = need(min, "Min Latencies:")?;
    let max = need(max, "Max Latencies:")?;
    let over = need(over, "Histogram Overflows:")?;
    if total != in_buckets {
        bail!("'# Total:' says {total:?} but the rows add up to {in_buckets:?}: truncated output?");
    }
    let per_thread: Vec<u64> = total.iter().zip(&over).map(|(a, b)| a + b).collect();
    h.count = per_thread.iter().sum();
    h.overflows += over.iter().sum::<u64>();
    if h.count == 0 {
        return Ok(LatencyHistogram::new());
    }
    // A thread without samples reports meaningless min/max: skip it.
    let active = || per_thread.iter().enumerate().filter(|(_, c)| **c > 0);
    h.min_ns = active().map(|(i, _)| min[i] * 1000).min().unwrap_or(0);
    h.max_ns = active().map(|(i, _)| max[i] * 1000).max().unwrap_or(0);
    h.sum_ns = match avg {
        Some(a) if a.len() == t => active().map(|(i, c)| a[i] * 1000 * c).sum(),
        // No averages: bucket midpoints.
        _ => h
            .buckets
            .iter()
            .enumerate()
            .map(|(us, c)| (us as u64 * 1000 + 500) * u64::from(*c))
            .sum(),
    };
    Ok(h)
}

/// Our equivalent of cyclictest: one thread per core, pinned and at
/// SCHED_FIFO `priority` (a refusal is a warning, named in the label), with
/// timer slack 1 ns, sleeping to absolute deadlines every `interval_us`
/// ([`FixedRate`]) and recording `woke - scheduled`. Deadlines skipped
/// because a thread was late count as misses. Unlike `cyclictest -m` it
/// does not lock memory (that would lock the whole calling process).
pub fn own_timer_loop(
    duration: Duration,
    cores: &[usize],
    priority: i32,
    interval_us: u64,
) -> anyhow::Result<Baseline> {
    check_timer_args(duration, cores, interval_us)?;
    timer_loop("own timer loop", duration, cores, priority, interval_us)
}

fn timer_loop(
    what: &str,
    duration: Duration,
    cores: &[usize],
    priority: i32,
    interval_us: u64,
) -> anyhow::Result<Baseline> {
    let period_ns = interval_us.saturating_mul(1000);
    let duration_ns = u64::try_from(duration.as_nanos()).unwrap_or(u64::MAX);
    // Threads start 10 ms from now, on one epoch.
    let epoch = monotonic_ns() + 10_000_000;
    let end = epoch.saturating_add(duration_ns);
    let results: Vec<anyhow::Result<(Box<LatencyHistogram>, Vec<String>)>> =
        std::thread::scope(|s| {
            let handles: Vec<_> = cores
                .iter()
                .map(|&cpu| {
                    s.spawn(
                        move || -> anyhow::Result<(Box<LatencyHistogram>, Vec<String>)> {
                            let mut warnings = Vec::new();
                            for r in [
                                set_timer_slack_ns(1),
                                pin_to_cpu(cpu),
                                set_fifo_priority(priority),
                            ] {
                                if let Err(e) = r {
                                    warnings.push(format!("CPU {cpu}: {e}"));
                                }
                            }
                            let mut h = Box::new(LatencyHistogram::new());
                            let mut rate = FixedRate::new(epoch, period_ns, 0)?;
                            loop {
                                let tick = rate.wait_next();
                                if tick.shutdown || tick.scheduled_ns >= end {
                                    break;
                                }
                                h.misses += tick.missed;
                                h.record(tick.woke_ns.saturating_sub(tick.scheduled_ns));
                            }
                            Ok((h, warnings))
                        },
                    )
                })
                .collect();
            handles
                .into_iter()
                .map(|j| {
                    j.join()
                        .unwrap_or_else(|_| Err(anyhow!("a timer-loop thread panicked")))
                })
                .collect()
        });
    let mut histogram = LatencyHistogram::new();
    let mut warnings = Vec::new();
    for r in results {
        let (h, w) = r?;
        histogram.merge(&h);
        warnings.extend(w);
    }
    let mut label = format!(
        "{what}: {} thread(s) on CPU {}, SCHED_FIFO {priority}, interval {interval_us} µs",
        cores.len(),
        cores_csv(cores)
    );
    if !warnings.is_empty() {
        for w in &warnings {
            tracing::warn!("timer baseline: {w}");
        }
        label.push_str(&format!(" (refused: {})", warnings.join("; ")));
    }
    Ok(Baseline { label, histogram })
}

// ---------------------------------------------------------------------------
// The raw iceoryx2 hop between two processes.

/// The probe's sample: when it was sent, its index, and the end marker.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("maglev::baseline::HopSample")]
pub struct HopSample {
    pub t_sent_ns: u64,
    pub seq: u64,
    /// Non-zero: the last sample, not timed; the subscriber stops.
    pub stop: u64,
}

const HOP_TOPIC: Topic<HopSample> = Topic::new("baseline/hop");
const HOP_BUFFER: usize = 256;
/// How long the probes may take to print READY.
const READY_TIMEOUT: Duration = Duration::from_secs(10);
/// Time after the nominal end before the parent gives up on the probes.
const END_GRACE: Duration = Duration::from_secs(10);
/// Prefix of a probe's stdout line that reports a real-time refusal.
const WARN_PREFIX: &str = "WARN ";

/// Which end of the hop a probe process is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum HopRole {
    Pub,
    Sub,
}

impl HopRole {
    fn as_str(self) -> &'static str {
        match self {
            HopRole::Pub => "pub",
            HopRole::Sub => "sub",
        }
    }
}

/// A histogram as JSON: only the non-zero buckets, as (µs, count).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistogramJson {
    pub count: u64,
    pub min_ns: u64,
    pub max_ns: u64,
    pub sum_ns: u64,
    pub overflows: u64,
    pub misses: u64,
    pub buckets: Vec<(u32, u32)>,
    /// The non-zero tail buckets past 10 ms, as (index, count).
    #[serde(default)]
    pub tail: Vec<(u32, u32)>,
}

impl From<&LatencyHistogram> for HistogramJson {
    fn from(h: &LatencyHistogram) -> Self {
        HistogramJson {
            count: h.count,
            min_ns: h.min_ns,
            max_ns: h.max_ns,
            sum_ns: h.sum_ns,
            overflows: h.overflows,
            misses: h.misses,
            buckets: nonzero(&h.buckets),
            tail: nonzero(&h.tail),
        }
    }
}

/// The non-zero counts of `buckets`, as (index, count).
fn nonzero(buckets: &[u32]) -> Vec<(u32, u32)> {
    buckets
        .iter()
        .enumerate()
        .filter(|(_, c)| **c > 0)
        .map(|(i, c)| (i as u32, *c))
        .collect()
}

/// Sets `buckets` from (index, count) pairs; `what` names them in the
/// error for an index beyond them.
fn fill(buckets: &mut [u32], pairs: &[(u32, u32)], what: &str) -> anyhow::Result<()> {
    let n = buckets.len();
    for &(i, c) in pairs {
        *buckets
            .get_mut(i as usize)
            .ok_or_else(|| anyhow!("{what} {i} is beyond the {n} {what}s"))? = c;
    }
    Ok(())
}

impl TryFrom<&HistogramJson> for LatencyHistogram {
    type Error = anyhow::Error;
    fn try_from(j: &HistogramJson) -> anyhow::Result<Self> {
        let mut h = LatencyHistogram::new();
        h.count = j.count;
        h.min_ns = j.min_ns;
        h.max_ns = j.max_ns;
        h.sum_ns = j.sum_ns;
        h.overflows = j.overflows;
        h.misses = j.misses;
        fill(&mut h.buckets, &j.buckets, "1 µs histogram bucket")?;
        fill(&mut h.tail, &j.tail, "tail bucket")?;
        Ok(h)
    }
}

/// The raw two-process iceoryx2 hop with the supervisor's own executable
/// as the probe; see [`iceoryx2_hop_with_exe`].
pub fn iceoryx2_hop(
    stack_name: &str,
    duration: Duration,
    cores: &[usize],
    priority: Option<i32>,
    rate_hz: f64,
) -> anyhow::Result<Baseline> {
    let exe = std::env::current_exe().context("cannot find the supervisor's own executable")?;
    iceoryx2_hop_with_exe(&exe, stack_name, duration, cores, priority, rate_hz)
}

/// A probe process; killed and reaped if still running when dropped.
struct Probe {
    role: HopRole,
    child: Child,
    stdin: Option<ChildStdin>,
    status: Option<ExitStatus>,
}

impl Probe {
    fn exited(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }
}

impl Drop for Probe {
    fn drop(&mut self) {
        if self.exited().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// `exe hop-probe --role pub|sub ...` twice, in the stack `stack_name`
/// (reclaimed before, cleaned after, also on failure): the `pub` probe, on
/// `cores[0]`, publishes a timestamped [`HopSample`] at `rate_hz` on absolute
/// deadlines and notifies; the `sub` probe, on `cores[1 % len]`, sleeps on
/// the event and records `receive time - send time` per sample. With
/// `priority`, both run at SCHED_FIFO; refusals are named in the label.
/// Lost samples (sequence gaps) count as misses.
pub fn iceoryx2_hop_with_exe(
    exe: &Path,
    stack_name: &str,
    duration: Duration,
    cores: &[usize],
    priority: Option<i32>,
    rate_hz: f64,
) -> anyhow::Result<Baseline> {
    if cores.is_empty() {
        bail!("no cores given for the iceoryx2 hop: name at least one CPU");
    }
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        bail!("iceoryx2 hop rate must be a positive number of Hz, got {rate_hz}");
    }
    if duration.is_zero() {
        bail!("iceoryx2 hop duration must be > 0");
    }
    let stack = StackName::new(stack_name)?;
    let (_lock, _) = maglev_bus::stack::claim(&stack)
        .with_context(|| format!("cannot prepare stack '{stack}' for the iceoryx2 hop"))?;
    // Dropped after the probes below (declared before them).
    let _guard = maglev_bus::CleanOnDrop(&stack);

    let cpus = [cores[0], cores[1 % cores.len()]];
    // The probes print a few lines (warnings, READY, one result), and
    // `wait_for` reads all the time they run: 1024 lines of room means a
    // reader thread never blocks a probe's writes for long.
    let (tx, rx) = channel::bounded::<(usize, String)>(1024);
    let mut probes = Vec::new();
    for (idx, role) in [HopRole::Sub, HopRole::Pub].into_iter().enumerate() {
        let cpu = if role == HopRole::Pub {
            cpus[0]
        } else {
            cpus[1]
        };
        let mut cmd = Command::new(exe);
        cmd.args([
            "hop-probe",
            "--role",
            role.as_str(),
            "--name",
            stack.as_str(),
        ])
        .args(["--duration", &duration.as_secs_f64().to_string()])
        .args(["--rate", &rate_hz.to_string(), "--cpu", &cpu.to_string()]);
        if let Some(p) = priority {
            cmd.args(["--priority", &p.to_string()]);
        }
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("cannot start {} hop-probe", exe.display()))?;
        if let Some(out) = child.stdout.take() {
            let tx = tx.clone();
            let reader = std::thread::Builder::new().spawn(move || {
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    if tx.send((idx, line)).is_err() {
                        break;
                    }
                }
            });
            if let Err(e) = reader {
                let _ = child.kill();
                let _ = child.wait();
                return Err(anyhow::Error::new(e).context(format!(
                    "cannot start the thread that reads {}'s output",
                    exe.display()
                )));
            }
        }
        let stdin = child.stdin.take();
        probes.push(Probe {
            role,
            child,
            stdin,
            status: None,
        });
    }
    drop(tx);

    // Lines until `done` says stop; fails if a probe exits or time runs out.
    let mut warnings = Vec::new();
    let mut wait_for = |probes: &mut Vec<Probe>,
                        timeout: Duration,
                        what: &str,
                        done: &mut dyn FnMut(usize, &str) -> bool|
     -> anyhow::Result<()> {
        let deadline = Instant::now() + timeout;
        loop {
            match rx.recv_timeout(Duration::from_millis(20)) {
                Ok((idx, line)) => {
                    if let Some(w) = line.strip_prefix(WARN_PREFIX) {
                        warnings.push(format!("{}: {w}", probes[idx].role.as_str()));
                    } else if done(idx, &line) {
                        return Ok(());
                    }
                    continue;
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    bail!("both hop probes closed their output before {what}: see their messages above")
                }
            }
            for p in probes.iter_mut() {
                if let Some(st) = p.exited() {
                    if !st.success() {
                        bail!(
                            "the {} hop probe exited ({st}) before {what}: see its message above",
                            p.role.as_str()
                        );
                    }
                }
            }
            if Instant::now() >= deadline {
                bail!("the hop probes did not get to {what} within {timeout:?}");
            }
        }
    };

    let mut ready = [false; 2];
    wait_for(&mut probes, READY_TIMEOUT, "READY", &mut |idx, line| {
        if line.trim() == maglev_runtime::child::READY_LINE {
            ready[idx] = true;
        }
        ready.iter().all(|r| *r)
    })?;
    let epoch = monotonic_ns() + 20_000_000;
    for p in probes.iter_mut() {
        let stdin = p
            .stdin
            .as_mut()
            .ok_or_else(|| anyhow!("the {} hop probe has no stdin", p.role.as_str()))?;
        writeln!(stdin, "{START_WORD} {epoch}")
            .and_then(|()| stdin.flush())
            .with_context(|| format!("cannot start the {} hop probe", p.role.as_str()))?;
    }
    let mut json = None;
    wait_for(
        &mut probes,
        duration + END_GRACE,
        "its result",
        &mut |idx, line| {
            if idx == 0 && line.starts_with('{') {
                json = Some(line.to_string());
            }
            json.is_some()
        },
    )?;
    let json = json.ok_or_else(|| anyhow!("the sub hop probe printed no result"))?;
    // The publisher waits for its stdin to close, so it cannot take its
    // samples away before the subscriber has read them.
    for p in probes.iter_mut() {
        p.stdin.take();
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    for p in probes.iter_mut() {
        while p.exited().is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        match p.exited() {
            Some(st) if st.success() => {}
            Some(st) => bail!("the {} hop probe ended with {st}", p.role.as_str()),
            None => bail!("the {} hop probe did not exit", p.role.as_str()),
        }
    }
    drop(probes);
    maglev_bus::clean(&stack).with_context(|| {
        format!("cannot remove the files of stack '{stack}' after the iceoryx2 hop")
    })?;

    let parsed: HistogramJson = serde_json::from_str(&json)
        .with_context(|| format!("the sub hop probe printed an unreadable result: {json}"))?;
    let histogram = LatencyHistogram::try_from(&parsed)?;
    let mut label = format!(
        "iceoryx2 hop (publish + notify → event wake-up), {rate_hz} Hz, pub on CPU {}, sub on CPU {}, {}",
        cpus[0],
        cpus[1],
        match priority {
            Some(p) => format!("SCHED_FIFO {p}"),
            None => "SCHED_OTHER".to_string(),
        }
    );
    if !warnings.is_empty() {
        label.push_str(&format!(" (refused: {})", warnings.join("; ")));
    }
    Ok(Baseline { label, histogram })
}

/// The hidden `hop-probe` subcommand: one end of [`iceoryx2_hop_with_exe`].
/// Prints `WARN ...` for each real-time refusal, `READY` once its ports
/// exist, waits for `START <epoch_ns>`, runs for `duration_s` from the
/// epoch; the `sub` end then prints its histogram as one JSON line
/// ([`HistogramJson`]), the `pub` end waits for its stdin to close.
pub fn hop_probe(
    role: HopRole,
    name: &str,
    duration_s: f64,
    rate_hz: f64,
    cpu: Option<usize>,
    priority: Option<i32>,
) -> anyhow::Result<()> {
    die_with_parent();
    maglev_bus::install_shutdown_handler()?;
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        bail!("--rate must be a positive number of Hz, got {rate_hz}");
    }
    if !(duration_s.is_finite() && duration_s > 0.0) {
        bail!("--duration must be a positive number of seconds, got {duration_s}");
    }
    let stack = StackName::new(name)?;
    let warnings = maglev_bus::apply_rt(RtMode::Warn, priority, cpu)?;
    let node = BusNode::new(&stack, &format!("hop-{}", role.as_str()))?;
    let duration_ns = (duration_s * 1e9) as u64;
    let mut out = std::io::stdout().lock();
    for w in &warnings {
        writeln!(out, "{WARN_PREFIX}{w}")?;
    }
    drop(out);
    match role {
        HopRole::Pub => {
            let tx = node.publisher(HOP_TOPIC)?;
            let epoch = ready_and_wait_for_start()?;
            let period_ns = ((1e9 / rate_hz) as u64).max(1);
            let n = duration_ns / period_ns;
            let mut rate = FixedRate::new(epoch, period_ns, 0)?;
            loop {
                let tick = rate.wait_next();
                if tick.shutdown || tick.k >= n {
                    break;
                }
                let t_sent_ns = monotonic_ns();
                tx.send(&HopSample {
                    t_sent_ns,
                    seq: tick.k,
                    stop: 0,
                })?;
            }
            tx.send(&HopSample {
                t_sent_ns: monotonic_ns(),
                seq: n,
                stop: 1,
            })?;
            // Keep the samples alive until the parent has the result.
            let mut rest = String::new();
            while std::io::stdin().lock().read_line(&mut rest)? > 0 {
                rest.clear();
            }
        }
        HopRole::Sub => {
            let rx = node.subscriber(HOP_TOPIC, HOP_BUFFER)?;
            let epoch = ready_and_wait_for_start()?;
            let give_up = epoch
                .saturating_add(duration_ns)
                .saturating_add(u64::try_from(END_GRACE.as_nanos()).unwrap_or(u64::MAX) / 2);
            let mut h = LatencyHistogram::new();
            let mut next_seq = 0u64;
            let mut stop = false;
            while !stop && monotonic_ns() < give_up {
                if rx.wait(Duration::from_millis(100))? == Wake::Interrupted {
                    break;
                }
                rx.drain(|s| {
                    let now = monotonic_ns();
                    if s.seq > next_seq {
                        h.misses += s.seq - next_seq;
                    }
                    next_seq = next_seq.max(s.seq + 1);
                    if s.stop != 0 {
                        stop = true;
                    } else {
                        h.record(now.saturating_sub(s.t_sent_ns));
                    }
                })?;
            }
            maglev_stack::output::println(&serde_json::to_string(&HistogramJson::from(&h))?)?;
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// CPU load.

/// How long stress-ng runs at most if nobody stops it (it is stopped when
/// the `CpuLoad` is dropped, and gets SIGTERM if its starter thread dies).
const LOAD_TIMEOUT_S: u64 = 3600;

/// `stress-ng --cpu N --taskset CORES` in its own process group; dropping
/// it stops stress-ng and all its workers.
pub struct CpuLoad {
    child: Child,
    pgid: i32,
    label: String,
}

impl CpuLoad {
    /// Starts one stress-ng CPU worker per core of `cores`, pinned to them.
    /// Start it from a thread that lives as long as the load: stress-ng is
    /// told to stop when that thread ends.
    pub fn start(cores: &[usize]) -> anyhow::Result<CpuLoad> {
        use std::os::unix::process::CommandExt;
        if cores.is_empty() {
            bail!("no cores given for the CPU load: name at least one CPU");
        }
        let exe = find_on_path("stress-ng").ok_or_else(|| {
            anyhow!("stress-ng is not on PATH: install stress-ng (apt-get install stress-ng) or run without --load")
        })?;
        let args = [
            "--cpu".to_string(),
            cores.len().to_string(),
            "--taskset".to_string(),
            cores_csv(cores),
            "--timeout".to_string(),
            format!("{LOAD_TIMEOUT_S}s"),
            "--quiet".to_string(),
        ];
        let label = format!("stress-ng {}", args.join(" "));
        let mut cmd = Command::new(&exe);
        cmd.args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .process_group(0);
        // SAFETY: the closure only makes one async-signal-safe syscall.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong);
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("cannot start `{label}`"))?;
        let pgid = i32::try_from(child.id())
            .map_err(|_| anyhow!("stress-ng got pid {}, beyond pid_t", child.id()))?;
        let mut load = CpuLoad { child, pgid, label };
        // A bad core or option makes stress-ng exit at once.
        std::thread::sleep(Duration::from_millis(100));
        if let Ok(Some(st)) = load.child.try_wait() {
            bail!(
                "`{}` exited at once ({st}): see its message above; the cores must exist",
                load.label
            );
        }
        Ok(load)
    }

    /// The process group of stress-ng and its workers.
    pub fn pgid(&self) -> i32 {
        self.pgid
    }

    /// The stress-ng command line.
    pub fn label(&self) -> &str {
        &self.label
    }
}

/// Live (not zombie) processes whose process group is `pgid`.
pub fn processes_in_group(pgid: i32) -> Vec<i32> {
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    rd.filter_map(Result::ok)
        .filter_map(|e| e.file_name().to_str()?.parse::<i32>().ok())
        .filter(|pid| {
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
                return false;
            };
            // pid (comm) state ppid pgrp ...: comm may hold spaces, so
            // split after its closing parenthesis.
            let Some((_, rest)) = stat.rsplit_once(')') else {
                return false;
            };
            let mut f = rest.split_whitespace();
            let state = f.next();
            let pgrp = f.nth(1).and_then(|p| p.parse::<i32>().ok());
            state != Some("Z") && pgrp == Some(pgid)
        })
        .collect()
}

impl Drop for CpuLoad {
    fn drop(&mut self) {
        let gone = |load: &mut CpuLoad, within: Duration| {
            let deadline = Instant::now() + within;
            loop {
                let _ = load.child.try_wait();
                if processes_in_group(load.pgid).is_empty() {
                    return true;
                }
                if Instant::now() >= deadline {
                    return false;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        };
        // SAFETY: kill with a negative pid signals our own process group.
        unsafe { libc::kill(-self.pgid, libc::SIGTERM) };
        if !gone(self, Duration::from_secs(1)) {
            // SAFETY: as above.
            unsafe { libc::kill(-self.pgid, libc::SIGKILL) };
            let _ = self.child.kill();
            let _ = self.child.wait();
            if !gone(self, Duration::from_secs(1)) {
                tracing::warn!(
                    "stress-ng workers of process group {} are still running: kill them with `kill -9 -{}`",
                    self.pgid, self.pgid
                );
            }
        }
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two threads, buckets 17..=19 and one overflow in thread 1, as
    /// `cyclictest -q -h 20 -t 2` prints them (tabs and all).
    const SNIPPET: &str = "# /dev/cpu_dma_latency set to 0us
# Histogram
000000 000000	000000
000017 000002	000000
000018 000005	000001
000019 000000	000003
# Total: 000000007 000000004
# Min Latencies: 00017 00018
# Avg Latencies: 00018 00290
# Max Latencies: 00018 01234
# Histogram Overflows: 00000 00001
# Histogram Overflow at cycle number:
# Thread 0:
# Thread 1: 00003
";

    #[test]
    fn cyclictest_histogram_is_merged() {
        let h = parse_cyclictest_histogram(SNIPPET).unwrap();
        assert_eq!(h.count, 12);
        assert_eq!(h.buckets[17], 2);
        assert_eq!(h.buckets[18], 6);
        assert_eq!(h.buckets[19], 3);
        assert_eq!(h.buckets.iter().map(|&c| u64::from(c)).sum::<u64>(), 11);
        assert_eq!(h.overflows, 1);
        assert_eq!(h.min_ns, 17_000);
        assert_eq!(h.max_ns, 1_234_000);
        assert_eq!(h.sum_ns, (18 * 7 + 290 * 5) * 1000);
        assert_eq!(h.misses, 0);
        assert_eq!(h.summary().p50_us, 19.0);
    }

    #[test]
    fn broken_cyclictest_output_is_refused() {
        assert!(parse_cyclictest_histogram("T: 0 (1) P:80 I:200 C: 5 Min: 9").is_err());
        let no_max: String = SNIPPET
            .lines()
            .filter(|l| !l.starts_with("# Max"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert!(parse_cyclictest_histogram(&no_max).is_err());
        let bad_total = SNIPPET.replace("000000007", "000000008");
        assert!(parse_cyclictest_histogram(&bad_total).is_err());
        let ragged = SNIPPET.replace("000018 000005	000001", "000018 000005");
        assert!(parse_cyclictest_histogram(&ragged).is_err());
    }

    #[test]
    fn histogram_json_round_trip() {
        let mut h = LatencyHistogram::new();
        for ns in [1_500, 1_700, 250_000, 20_000_000] {
            h.record(ns);
        }
        h.record_miss();
        let j = HistogramJson::from(&h);
        assert_eq!(j.buckets, vec![(1, 2), (250, 1)]);
        let text = serde_json::to_string(&j).unwrap();
        let back =
            LatencyHistogram::try_from(&serde_json::from_str::<HistogramJson>(&text).unwrap())
                .unwrap();
        assert_eq!(HistogramJson::from(&back), j);
        assert_eq!(back.buckets, h.buckets);
        assert_eq!(back.tail, h.tail);
        assert_eq!(j.tail.len(), 1);
        let bad = HistogramJson {
            buckets: vec![(HIST_BUCKETS as u32, 1)],
            ..j
        };
        assert!(LatencyHistogram::try_from(&bad).is_err());
    }

    #[test]
    fn own_timer_loop_counts_its_wake_ups() {
        let cores = [0];
        let b = own_timer_loop(Duration::from_millis(500), &cores, 10, 1000).unwrap();
        let expected = 500;
        let n = b.histogram.count + b.histogram.misses;
        assert!(
            (expected / 2..=expected * 3 / 2).contains(&n),
            "{n} wake-ups (+ misses), expected about {expected}: {}",
            b.label
        );
        assert!(b.label.starts_with("own timer loop"), "{}", b.label);
    }

    #[test]
    fn timer_arguments_are_checked() {
        assert!(own_timer_loop(Duration::from_secs(1), &[], 10, 1000).is_err());
        assert!(own_timer_loop(Duration::from_secs(1), &[0], 10, 0).is_err());
        assert!(cyclictest(Duration::ZERO, &[0], 10, 1000).is_err());
    }

    #[test]
    fn cpu_load_starts_and_stops_its_workers() {
        if find_on_path("stress-ng").is_none() {
            eprintln!("stress-ng not installed: skipped");
            return;
        }
        let load = CpuLoad::start(&[0]).unwrap();
        let pgid = load.pgid();
        let procs = processes_in_group(pgid);
        assert!(!procs.is_empty(), "no process in group {pgid}");
        let comm = std::fs::read_to_string(format!("/proc/{pgid}/comm")).unwrap();
        assert!(comm.starts_with("stress-ng"), "group leader is {comm:?}");
        drop(load);
        assert_eq!(processes_in_group(pgid), Vec::<i32>::new());
    }
}

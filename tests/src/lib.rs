//! Helpers for the integration tests: find the built binaries, give every
//! test its own stack, run the supervisor, read its recording, and check
//! that nothing of a stack is left behind.

use maglev::record::Recording;
use maglev_bus::StackName;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Directory holding the workspace's binaries (target/<profile>/).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target dir")
        .to_path_buf();
    for name in ["supervisor", "plant-proc", "sensor-proc", "control-proc"] {
        assert!(
            dir.join(name).is_file(),
            "{} is missing: run `cargo build --release --workspace` before the tests (see README)",
            dir.join(name).display()
        );
    }
    dir
}

/// The cores of one test file's process: a test whose real-time run is
/// judged on its timing or its hold takes them [`alone`], every other test
/// of that file runs [`beside`] the others. (Each test file is a process
/// of its own, and cargo runs them one after another.)
static CORES: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// Waits until no other test of this file runs, and keeps them out.
pub fn alone() -> std::sync::RwLockWriteGuard<'static, ()> {
    CORES.write().unwrap_or_else(|e| e.into_inner())
}

/// Waits while a test of this file runs [`alone`].
pub fn beside() -> std::sync::RwLockReadGuard<'static, ()> {
    CORES.read().unwrap_or_else(|e| e.into_inner())
}

/// A stack name no other test (or concurrent test run) uses.
pub fn unique_name(tag: &str) -> String {
    format!("{tag}-{}", std::process::id())
}

/// A scratch directory for one test, removed with what it holds when the
/// test ends well; a test that fails (panics) leaves it to be looked at.
pub fn scratch(tag: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("maglev-test-{}", unique_name(tag)));
    std::fs::create_dir_all(&d).expect("scratch dir");
    Scratch(d)
}

/// See [`scratch`].
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

pub fn supervisor(args: &[&str]) -> Output {
    Command::new(bin_dir().join("supervisor"))
        .args(args)
        .output()
        .expect("start supervisor")
}

/// `supervisor ARGS…` as user `nobody`; `None` where that cannot be done
/// (not root, no setpriv).
pub fn as_nobody(args: &[&str]) -> Option<Output> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return None;
    }
    Command::new("setpriv")
        .args(["--reuid=nobody", "--regid=nogroup", "--clear-groups"])
        .arg(bin_dir().join("supervisor"))
        .args(args)
        .output()
        .ok()
}

/// Starts `supervisor run --name NAME --rt off ARGS…` in the background
/// (stdout discarded, stderr piped) and waits until its three children run.
pub fn spawn_run(name: &str, args: &[&str]) -> std::process::Child {
    let child = Command::new(bin_dir().join("supervisor"))
        .args(["run", "--name", name, "--rt", "off"])
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start supervisor");
    assert!(
        wait_for(|| children_of(name).len() == 3, Duration::from_secs(10)),
        "the children of stack {name} did not start"
    );
    child
}

/// `supervisor ARGS` with its stdout a pipe whose reading end is closed at
/// once, as `supervisor ctl status | head -1` leaves it.
pub fn into_closed_pipe(args: &[&str]) -> Output {
    let mut child = Command::new(bin_dir().join("supervisor"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start supervisor");
    drop(child.stdout.take());
    child.wait_with_output().expect("supervisor exits")
}

/// Asserts that `supervisor ARGS` into a closed pipe exits 0 without a
/// panic.
pub fn assert_closed_pipe_is_no_error(args: &[&str]) {
    let out = into_closed_pipe(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && !err.contains("panicked"),
        "{args:?} into a closed pipe: {:?} {err}",
        out.status
    );
}

/// Runs the supervisor with `args` and asserts it succeeded, showing its
/// stderr if not.
pub fn supervisor_ok(args: &[&str]) -> Output {
    let out = supervisor(args);
    assert!(
        out.status.success(),
        "supervisor {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs the supervisor with `args` and asserts it failed, saying `says`.
pub fn assert_refused(args: &[&str], says: &str) {
    let out = supervisor(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains(says),
        "{args:?}: {err}"
    );
}

/// Runs `supervisor run --name NAME ARGS…` and asserts it succeeded and left nothing.
pub fn run_ok(name: &str, args: &[&str]) -> Output {
    let mut all = vec!["run", "--name", name, "--rt", "off"];
    all.extend_from_slice(args);
    let out = supervisor_ok(&all);
    assert_nothing_left(name);
    out
}

/// Asserts the stack left nothing in /dev/shm or under its root path.
pub fn assert_nothing_left(name: &str) {
    let stack = StackName::new(name).expect("valid stack name");
    let left = maglev_bus::leftovers(&stack);
    assert!(left.is_empty(), "stack {name} left {left:?}");
}

/// The events file beside CSV recording `csv` (`run.events.csv`), as
/// `(t_s, process, what)`.
pub fn read_events(csv: &std::path::Path) -> Vec<(f64, String, String)> {
    events_of(&std::fs::read_to_string(csv.with_extension("events.csv")).expect("events file"))
}

fn events_of(text: &str) -> Vec<(f64, String, String)> {
    text.lines()
        .skip(1)
        .map(|l| {
            let mut f = l.splitn(3, ',');
            let t: f64 = f.next().expect("t").parse().expect("t_s");
            (
                t,
                f.next().expect("process").to_string(),
                f.next().expect("event").trim_matches('"').to_string(),
            )
        })
        .collect()
}

pub fn read_recording(path: &std::path::Path) -> Recording {
    let text = std::fs::read_to_string(path).expect("read recording");
    Recording::parse(&text).expect("parse recording")
}

pub fn column<'a>(rec: &'a Recording, name: &str) -> &'a [f64] {
    rec.column(name)
        .unwrap_or_else(|| panic!("recording has no column {name}"))
}

/// The values of `name` over the rows whose `t_s` lies in [a, b);
/// panics when there are none.
pub fn window(rec: &Recording, name: &str, a: f64, b: f64) -> Vec<f64> {
    let w: Vec<f64> = column(rec, "t_s")
        .iter()
        .zip(column(rec, name))
        .filter(|(t, _)| **t >= a && **t < b)
        .map(|(_, v)| *v)
        .collect();
    assert!(!w.is_empty(), "no rows of {name} in [{a}, {b})");
    w
}

/// Pids of the processes whose command line (its words) `pick` takes.
pub fn pids_where(pick: impl Fn(&[String]) -> bool) -> Vec<u32> {
    let mut pids = vec![];
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmd
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).to_string())
            .collect();
        if pick(&args) {
            pids.push(pid);
        }
    }
    pids
}

/// Whether a command line has `--name NAME`.
pub fn names_stack(args: &[String], name: &str) -> bool {
    args.windows(2).any(|w| w[0] == "--name" && w[1] == name)
}

/// Pids of the children running for stack `name` (by their command line).
pub fn children_of(name: &str) -> Vec<u32> {
    pids_where(|args| args.first().is_some_and(|a| a.ends_with("-proc")) && names_stack(args, name))
}

/// Two recordings of runs stopped at different times agree on the rows
/// both have: how many those are, and whether they are byte-identical.
pub fn common_rows(a: &[u8], b: &[u8]) -> (usize, bool) {
    let rows = |x: &[u8]| x.iter().filter(|c| **c == b'\n').count();
    let common = rows(a).min(rows(b));
    let prefix = |x: &'_ [u8]| -> usize {
        x.iter()
            .enumerate()
            .filter(|(_, c)| **c == b'\n')
            .nth(common.saturating_sub(1))
            .map_or(0, |(i, _)| i + 1)
    };
    (common, a[..prefix(a)] == b[..prefix(b)])
}

/// Polls `cond` every 20 ms until it holds or `timeout` passes.
pub fn wait_for(cond: impl FnMut() -> bool, timeout: Duration) -> bool {
    poll_every(Duration::from_millis(20), cond, timeout)
}

/// Polls `cond` every `every` until it holds or `timeout` passes.
pub fn poll_every(every: Duration, mut cond: impl FnMut() -> bool, timeout: Duration) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if cond() {
            return true;
        }
        std::thread::sleep(every);
    }
    false
}

/// How often the tests ask a running stack for its status: each question
/// is a process of its own, on the cores a real-time stack's loops run on.
pub const STATUS_POLL: Duration = Duration::from_millis(100);

/// Pid of `process` (e.g. "control-proc") of stack `name`.
pub fn pid_of(name: &str, process: &str) -> u32 {
    children_of(name)
        .into_iter()
        .find(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| String::from_utf8_lossy(&c).contains(process))
                .unwrap_or(false)
        })
        .unwrap_or_else(|| panic!("no {process}"))
}

/// Waits for `child` to exit; panics after `timeout`.
pub fn wait_exit(child: &mut std::process::Child, timeout: Duration) -> std::process::ExitStatus {
    let mut status = None;
    assert!(
        wait_for(
            || {
                status = child.try_wait().ok().flatten();
                status.is_some()
            },
            timeout
        ),
        "the supervisor did not exit within {timeout:?}"
    );
    status.expect("exit status")
}

/// Fails (never skips) when tmux is missing: CI installs it.
pub fn require_tmux() {
    let ok = Command::new("tmux")
        .arg("-V")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(ok, "install tmux (apt-get install tmux)");
}

/// A private tmux server (its own socket) holding one session; killed on drop.
pub struct Tmux {
    socket: String,
    pub session: String,
}

impl Tmux {
    pub fn new(tag: &str) -> Tmux {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let id = format!("mlv-{tag}-{}-{nanos}", std::process::id());
        Tmux {
            socket: id.clone(),
            session: id,
        }
    }

    pub fn cmd(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output()
            .expect("run tmux")
    }

    /// Starts the session, 120 × 40, running `shell` (`sh -c`).
    pub fn start(&self, shell: &str) {
        let out = self.cmd(&[
            "new-session",
            "-d",
            "-x",
            "120",
            "-y",
            "40",
            "-s",
            &self.session,
            shell,
        ]);
        assert!(
            out.status.success(),
            "tmux new-session: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }

    pub fn capture(&self) -> String {
        let out = self.cmd(&["capture-pane", "-p", "-t", &self.session]);
        String::from_utf8_lossy(&out.stdout).to_string()
    }

    /// [`Tmux::capture`] with the lines the pane's width wrapped joined.
    pub fn capture_joined(&self) -> String {
        let out = self.cmd(&["capture-pane", "-p", "-J", "-t", &self.session]);
        String::from_utf8_lossy(&out.stdout).to_string()
    }

    pub fn alive(&self) -> bool {
        self.cmd(&["has-session", "-t", &self.session])
            .status
            .success()
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
    }
}

/// Generous: the machine may be loaded.
pub const PATIENCE: Duration = Duration::from_secs(60);

/// A process whose stderr lines are read as they come (and kept, for
/// failure messages).
pub struct Proc {
    pub child: Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
    what: String,
}

impl Proc {
    /// Starts `supervisor ARGS…` (stdout discarded), `what` naming it in failures.
    pub fn start(args: &[&str], what: &str) -> Proc {
        let child = Command::new(bin_dir().join("supervisor"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start supervisor");
        Proc::adopt(child, what)
    }

    /// A child started elsewhere: its stderr lines are read if piped.
    pub fn adopt(mut child: Child, what: &str) -> Proc {
        let (tx, lines) = mpsc::channel();
        if let Some(err) = child.stderr.take() {
            std::thread::spawn(move || {
                for line in BufReader::new(err).lines().map_while(Result::ok) {
                    let _ = tx.send(line);
                }
            });
        }
        Proc {
            child,
            lines,
            seen: vec![],
            what: what.to_string(),
        }
    }

    /// The first line containing `needle`.
    pub fn line_with(&mut self, needle: &str) -> String {
        let end = Instant::now() + PATIENCE;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.contains(needle) {
                        return line;
                    }
                }
                Err(_) => break,
            }
        }
        panic!(
            "{}: no line with {needle:?} in {PATIENCE:?}; stderr:\n{}",
            self.what,
            self.seen.join("\n")
        );
    }

    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let mut status = None;
        let done = wait_for(
            || {
                status = self.child.try_wait().ok().flatten();
                status.is_some()
            },
            timeout,
        );
        if done {
            self.read_to_end();
        } else {
            self.seen.extend(self.lines.try_iter());
        }
        assert!(
            done,
            "{} did not exit within {timeout:?}; stderr:\n{}",
            self.what,
            self.seen.join("\n")
        );
        status.expect("status")
    }

    /// Its stderr so far; all of it once it has exited.
    pub fn stderr(&mut self) -> String {
        if self.child.try_wait().ok().flatten().is_some() {
            self.read_to_end();
        } else {
            self.seen.extend(self.lines.try_iter());
        }
        self.seen.join("\n")
    }

    /// Takes the lines of an exited process up to the end of its pipe: the
    /// reader thread may not have passed on its last lines when the exit
    /// is seen (on a busy host, a message a test looks for). Bounded, for
    /// a pipe a descendant still holds.
    fn read_to_end(&mut self) {
        let end = Instant::now() + Duration::from_secs(10);
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) => self.seen.push(line),
                Err(_) => return,
            }
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            // SAFETY: signalling a process this test started.
            unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
            let _ = self.child.wait();
        }
    }
}

/// Pids of `supervisor bridge --name NAME` processes.
pub fn bridges_of(name: &str) -> Vec<u32> {
    pids_where(|args| args.get(1).is_some_and(|a| a == "bridge") && names_stack(args, name))
}

/// A lock-step run of stack `name` that goes on until `ctl stop`.
pub fn lockstep_run(name: &str, extra: &[&str]) -> Proc {
    let mut args = vec![
        "run", "--name", name, "--clock", "lockstep", "--rt", "off", "--seed", "3",
    ];
    args.extend_from_slice(extra);
    Proc::start(&args, &format!("supervisor run --name {name}"))
}

/// Stops the run and checks that it ended well and left nothing, no bridge
/// process either.
pub fn stop_run(run: &mut Proc, name: &str) {
    supervisor_ok(&["ctl", "--name", name, "stop"]);
    let st = run.wait(PATIENCE);
    assert!(st.success(), "the run failed: {}", run.stderr());
    let said = run.stderr();
    assert!(
        !said.contains("the bridge ended (") && !said.contains("the bridge did not end"),
        "the bridge failed: {said}"
    );
    assert_nothing_left(name);
    assert!(
        bridges_of(name).is_empty(),
        "a bridge of {name} is still running"
    );
}

/// The run time `ctl status` reports ("running for 1.2 s"), if the stack
/// answers.
pub fn run_time(name: &str) -> Option<f64> {
    let out = supervisor(&["ctl", "--name", name, "status"]);
    let text = String::from_utf8_lossy(&out.stdout);
    let rest = text.split("running for ").nth(1)?;
    rest.split_whitespace().next()?.parse().ok()
}

/// The stack's latest recorded value of `column` (`t_s`, `gap_m`, …) as
/// `ctl status --json` reports it, if the stack answers and the value is a
/// number.
pub fn status_value(name: &str, column: &str) -> Option<f64> {
    status_values(name, &[column]).map(|v| v[0])
}

/// Waits, asking every [`STATUS_POLL`], until the stack has recorded rows
/// up to rig time `t_s` (`0.0`: until it answers `ctl status` at all);
/// false after `timeout`.
pub fn wait_rig_time(name: &str, t_s: f64, timeout: Duration) -> bool {
    poll_every(
        STATUS_POLL,
        || status_value(name, "t_s").is_some_and(|t| t >= t_s),
        timeout,
    )
}

/// [`status_value`] of several columns from one `ctl status`.
pub fn status_values(name: &str, columns: &[&str]) -> Option<Vec<f64>> {
    let out = supervisor(&["ctl", "--name", name, "status", "--json"]);
    if !out.status.success() {
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    columns
        .iter()
        .map(|c| v.get("values")?.get(*c)?.as_f64())
        .collect()
}

/// Stops stack `.0` when dropped (`supervisor stop`), so that a test
/// that fails while a detached stack runs does not leave it running.
pub struct StopOnDrop(pub String);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        let _ = supervisor(&["stop", "--name", &self.0]);
    }
}

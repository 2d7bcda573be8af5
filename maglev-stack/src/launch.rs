//! Starting the child processes of a stack and the READY/START handshake
//! (see `maglev_runtime::child`).

use anyhow::{anyhow, bail, Context};
use crossbeam::channel::{self, Receiver, RecvTimeoutError, Sender};
use maglev_runtime::child::{ClockMode, READY_LINE, START_WORD};
use std::io::{BufRead, BufReader, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

pub const CHILDREN: [&str; 3] = ["plant-proc", "sensor-proc", "control-proc"];

/// Lines from the children's stdout that may wait for the supervisor. A
/// child prints only `READY` there, and the supervisor reads them every
/// tick of its loop, so 1024 is far more than ever queues; a reader never
/// waits on a full channel but drops the line instead, so it never stops
/// draining the pipe and never blocks the child's writes, however much it
/// prints.
const LINES_BOUND: usize = 1024;

/// Where the child binaries are: beside the supervisor's own executable.
pub fn default_bin_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find the supervisor's own executable")?;
    exe.parent().map(Path::to_path_buf).ok_or_else(|| {
        anyhow!(
            "the supervisor's executable {} has no directory",
            exe.display()
        )
    })
}

/// Refuses to start unless every child binary exists. Started by `cargo
/// run -p supervisor` (which sets `CARGO`, `CARGO_MANIFEST_DIR` and
/// `CARGO_PKG_NAME`) from a cargo target directory, it first builds the
/// missing ones with the same cargo, profile and target directory, so that
/// the README's run command works on a fresh clone. A supervisor that only
/// inherited those variables (a test's child, say) does not build.
pub fn check_binaries(dir: &Path) -> anyhow::Result<()> {
    let ours = std::env::var("CARGO_PKG_NAME").is_ok_and(|p| p == env!("CARGO_PKG_NAME"));
    let in_target = dir
        .parent()
        .is_some_and(|t| t.join("CACHEDIR.TAG").is_file());
    let cargo = std::env::var_os("CARGO").zip(std::env::var_os("CARGO_MANIFEST_DIR"));
    let cargo = cargo.filter(|_| ours && in_target);
    check_binaries_with(
        dir,
        cargo.as_ref().map(|(c, m)| (Path::new(c), Path::new(m))),
    )
}

/// [`check_binaries`] with `cargo` and the manifest directory given.
fn check_binaries_with(dir: &Path, cargo: Option<(&Path, &Path)>) -> anyhow::Result<()> {
    let missing = |dir: &Path| CHILDREN.iter().map(|n| dir.join(n)).find(|p| !p.is_file());
    if let (Some(_), Some((cargo, manifest_dir))) = (missing(dir), cargo) {
        build_children(cargo, manifest_dir, dir)?;
    }
    if let Some(p) = missing(dir) {
        bail!(
            "child binary {} is missing: build all of them with `cargo build --release --workspace`",
            p.display()
        );
    }
    Ok(())
}

/// `cargo build -p plant-proc -p sensor-proc -p control-proc` into
/// `bin_dir` (`<target>/<profile>`), from the workspace of the package at
/// `manifest_dir`.
fn build_children(cargo: &Path, manifest_dir: &Path, bin_dir: &Path) -> anyhow::Result<()> {
    let (Some(profile), Some(target)) = (
        bin_dir.file_name().and_then(|p| p.to_str()),
        bin_dir.parent(),
    ) else {
        bail!("cannot tell the cargo profile of {}", bin_dir.display());
    };
    let mut cmd = Command::new(cargo);
    cmd.arg("build").current_dir(manifest_dir);
    match profile {
        "debug" => {}
        "release" => {
            cmd.arg("--release");
        }
        other => {
            cmd.args(["--profile", other]);
        }
    }
    cmd.arg("--target-dir").arg(target);
    for name in CHILDREN {
        cmd.args(["-p", name]);
    }
    tracing::info!(
        "building the child binaries ({} build -p plant-proc -p sensor-proc -p control-proc)",
        cargo.display()
    );
    let status = cmd
        .stdin(Stdio::null())
        .status()
        .with_context(|| format!("cannot run {} to build the child binaries", cargo.display()))?;
    if !status.success() {
        bail!("building the child binaries failed ({status}): see cargo's messages above");
    }
    Ok(())
}

/// Writes `text` as file `name` in the stack's private root (0600) and
/// returns its path: the rig and controller files the children load, so
/// that a child restarted later runs what the run started with, whatever
/// happens to the user's files meanwhile.
pub fn snapshot(stack: &maglev_bus::StackName, name: &str, text: &str) -> anyhow::Result<String> {
    use std::os::unix::fs::OpenOptionsExt;
    let path = stack.root_path().join(name);
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&path)
        .with_context(|| format!("cannot write {} in the stack's root", path.display()))?;
    std::io::Write::write_all(&mut file, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path.display().to_string())
}

/// What every child is told on its command line.
#[derive(Debug, Clone)]
pub struct ChildConfig {
    pub rig: String,
    pub name: String,
    pub clock: ClockMode,
    pub seed: Option<u64>,
    pub rt: String,
    pub placement: crate::placement::Placement,
    pub trigger: maglev_bus::Trigger,
    /// Controller file for control-proc, where the rig takes one.
    pub controller: Option<String>,
    /// A controller of one's own, started in control-proc's place.
    pub controller_cmd: Option<ControllerCmd>,
}

/// A controller of one's own (`run --controller-cmd`): a shell command
/// the supervisor starts, watches and restarts in control-proc's slot.
#[derive(Debug, Clone)]
pub struct ControllerCmd {
    pub command: String,
    /// Its environment: the stack, its contract, its services
    /// (`maglev::rigs::contract::ENVIRONMENT`).
    pub env: Vec<(&'static str, String)>,
}

/// The slot of the controller in [`CHILDREN`].
pub const CONTROL_SLOT: usize = 2;

pub struct ChildProc {
    pub name: &'static str,
    pub child: Child,
    stdin: Option<ChildStdin>,
    /// Readable once the child has exited (None: the kernel has no
    /// pidfd_open, and its exit is polled with waitpid).
    pidfd: Option<OwnedFd>,
    pub status: Option<ExitStatus>,
    /// How often this child was started again after it died or stalled.
    pub restarts: u32,
    /// Spawned again and its `READY` not seen yet.
    awaiting_ready: bool,
    /// Which process of its slot this is: its stdout lines carry it, so
    /// that a predecessor's late line is not taken for its own.
    generation: u64,
    /// Its exit was reported by [`Children::next_exited`].
    reported: bool,
    /// It leads a process group of its own (a shell command and what it
    /// starts), which every signal goes to.
    group: bool,
}

impl ChildProc {
    /// A child just spawned, to be watched and reaped as one.
    fn adopt(
        name: &'static str,
        child: Child,
        stdin: Option<ChildStdin>,
        generation: u64,
        group: bool,
    ) -> ChildProc {
        let pidfd = pidfd_open(child.id());
        ChildProc {
            name,
            child,
            stdin,
            pidfd,
            status: None,
            restarts: 0,
            awaiting_ready: false,
            generation,
            reported: false,
            group,
        }
    }

    /// Sends `sig` to it (to its whole group, if it leads one) unless it
    /// has been reaped, when its pid may be another process's.
    pub fn signal(&self, sig: libc::c_int) {
        if self.status.is_some() {
            return;
        }
        let pid = self.child.id() as libc::pid_t;
        let target = if self.group { -pid } else { pid };
        // SAFETY: kill with a pid (or group) we started and a valid signal.
        unsafe {
            libc::kill(target, sig);
        }
    }

    /// Reaps it if it has exited (its pidfd readable, or waitpid without
    /// one): its status is then in [`ChildProc::status`].
    pub fn reap(&mut self) {
        if self.status.is_none() && self.pidfd.as_ref().is_none_or(pidfd_exited) {
            if let Ok(Some(st)) = self.child.try_wait() {
                self.status = Some(st);
            }
        }
    }
}

/// A descriptor of process `pid` that polls readable when it exits.
fn pidfd_open(pid: u32) -> Option<OwnedFd> {
    // SAFETY: pidfd_open takes a pid and flags and returns a new
    // descriptor or -1; the descriptor is owned from here on.
    let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid as libc::pid_t, 0) };
    (fd >= 0).then(|| unsafe { OwnedFd::from_raw_fd(fd as RawFd) })
}

/// Whether control-proc's line is about a switch (`maglev_runtime::switch`).
fn is_switch_line(line: &str) -> bool {
    use maglev_runtime::switch::{SWITCHED_WORD, SWITCH_REFUSED_WORD};
    line.split_whitespace()
        .next()
        .is_some_and(|w| w == SWITCHED_WORD || w == SWITCH_REFUSED_WORD)
}

/// Makes `cmd`'s process die (SIGKILL, which also ends a stopped one)
/// when this supervisor does, from before its `exec`: one whose parent is
/// already gone by then exits at once instead of living on unwatched.
fn die_with_this_process(cmd: &mut Command) {
    use std::os::unix::process::CommandExt as _;
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: between fork and exec only async-signal-safe calls (prctl,
    // getppid, _exit), on the new process alone.
    unsafe {
        cmd.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
}

/// A controller of one's own: `sh -c COMMAND` with the stack in its
/// environment, leading a process group of its own (so that a kill reaches
/// whatever the shell started), dying with the supervisor, and on the
/// controller's core and priority where the run places control-proc.
fn external_command(c: &ControllerCmd, cfg: &ChildConfig, idx: usize) -> Command {
    use std::os::unix::process::CommandExt as _;
    let mut cmd = Command::new("/bin/sh");
    cmd.arg("-c").arg(&c.command);
    cmd.envs(c.env.iter().map(|(k, v)| (k, v)));
    let cpu = cfg.placement.cpus[idx];
    let priority = cfg.placement.priority;
    die_with_this_process(&mut cmd);
    // SAFETY: between fork and exec only async-signal-safe calls, on this
    // process alone; a failed placement is not fatal (the process inherits
    // the supervisor's), as a child binary's `--rt warn` is not.
    unsafe {
        cmd.pre_exec(move || {
            libc::setpgid(0, 0);
            if let Some(cpu) = cpu.filter(|c| *c < libc::CPU_SETSIZE as usize) {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
            }
            if let Some(p) = priority {
                let param = libc::sched_param { sched_priority: p };
                libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
            }
            Ok(())
        });
    }
    cmd
}

/// Whether the process behind `fd` has exited, without waiting.
fn pidfd_exited(fd: &OwnedFd) -> bool {
    let mut p = libc::pollfd {
        fd: fd.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd, no timeout.
    let n = unsafe { libc::poll(&mut p, 1, 0) };
    n > 0 && p.revents != 0
}

/// The running children; whatever is still alive when this is dropped is killed.
pub struct Children {
    pub procs: Vec<ChildProc>,
    dir: PathBuf,
    cfg: ChildConfig,
    lines_tx: Sender<Line>,
    lines: Receiver<Line>,
    /// Processes killed when they were replaced, reaped later.
    dying: Vec<Child>,
    spawned: u64,
    /// Lines of the controller about its switches, not read yet.
    switch_lines: Vec<String>,
}

/// A line of a child's stdout: its slot, its generation, the line.
type Line = (usize, u64, String);

impl Children {
    /// Starts all three and waits until each has printed READY. What
    /// they write to the stderr they share with the supervisor meanwhile
    /// (real-time setup warnings) is written around a progress bar.
    pub fn start(dir: &Path, cfg: &ChildConfig, timeout: Duration) -> anyhow::Result<Children> {
        crate::progress::suspend(|| Self::start_all(dir, cfg, timeout))
    }

    fn start_all(dir: &Path, cfg: &ChildConfig, timeout: Duration) -> anyhow::Result<Children> {
        let (lines_tx, lines) = channel::bounded::<Line>(LINES_BOUND);
        let mut children = Children {
            procs: Vec::new(),
            dir: dir.to_path_buf(),
            cfg: cfg.clone(),
            lines_tx,
            lines,
            dying: Vec::new(),
            spawned: 0,
            switch_lines: Vec::new(),
        };
        for idx in 0..CHILDREN.len() {
            let p = children.spawn(idx)?;
            children.procs.push(p);
        }
        if let Err(e) = children.wait_ready(&[0, 1, 2], timeout) {
            // The others may still be making their ports: killed half-way,
            // a port's storage stays uninitialised and iceoryx2's cleanup
            // of the dead node (the supervisor's, when its node goes)
            // waits for it for ever. With stdin closed they finish, see
            // no start and end by themselves.
            children.stop_all(Duration::from_secs(5), [false; 3]);
            return Err(e);
        }
        Ok(children)
    }

    /// Starts child `idx` (its command line from the config).
    fn spawn(&mut self, idx: usize) -> anyhow::Result<ChildProc> {
        self.spawned += 1;
        let generation = self.spawned;
        let name = CHILDREN[idx];
        let cfg = &self.cfg;
        let external = cfg.controller_cmd.as_ref().filter(|_| idx == CONTROL_SLOT);
        let mut cmd = match external {
            Some(c) => external_command(c, cfg, idx),
            None => self.child_command(idx),
        };
        cmd.stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        let mut child = cmd.spawn().with_context(|| match external {
            Some(c) => format!("cannot start the controller command {:?}", c.command),
            None => format!("cannot start {name}"),
        })?;
        let group = external.is_some();
        let stdout = child.stdout.take();
        let stdin = child.stdin.take();
        if let Some(out) = stdout {
            let tx = self.lines_tx.clone();
            let reader = std::thread::Builder::new().spawn(move || {
                // Drain to the end even when nobody listens any more, so a
                // child never writes into a closed pipe; never wait on a
                // full channel (see LINES_BOUND), so it never blocks either.
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    let _ = tx.try_send((idx, generation, line));
                }
            });
            if let Err(e) = reader {
                // A child nobody reads is not left running.
                let p = ChildProc::adopt(name, child, None, generation, group);
                p.signal(libc::SIGKILL);
                let mut child = p.child;
                let _ = child.wait();
                return Err(anyhow::Error::new(e).context(format!(
                    "cannot start the thread that reads {name}'s output"
                )));
            }
        }
        Ok(ChildProc::adopt(name, child, stdin, generation, group))
    }

    /// The command line of child binary `idx`, from the config.
    fn child_command(&self, idx: usize) -> Command {
        let name = CHILDREN[idx];
        let cfg = &self.cfg;
        let mut cmd = Command::new(self.dir.join(name));
        cmd.args([
            "--rig",
            &cfg.rig,
            "--name",
            &cfg.name,
            "--clock",
            cfg.clock.as_str(),
            "--rt",
            &cfg.rt,
        ]);
        if let Some(seed) = cfg.seed {
            cmd.args(["--seed", &seed.to_string()]);
        }
        if let Some(prio) = cfg.placement.priority {
            cmd.args(["--priority", &prio.to_string()]);
        }
        if let Some(cpu) = cfg.placement.cpus[idx] {
            cmd.args(["--cpu", &cpu.to_string()]);
        }
        if idx == CONTROL_SLOT {
            cmd.args(["--trigger", cfg.trigger.as_str()]);
            if let Some(c) = &cfg.controller {
                cmd.args(["--controller", c]);
            }
        }
        die_with_this_process(&mut cmd);
        cmd
    }

    /// Waits until the children `idxs` have printed READY.
    fn wait_ready(&mut self, idxs: &[usize], timeout: Duration) -> anyhow::Result<()> {
        let deadline = Instant::now() + timeout;
        let mut ready = [true; 3];
        for i in idxs {
            ready[*i] = false;
        }
        while !ready.iter().all(|r| *r) {
            let left = deadline.saturating_duration_since(Instant::now());
            for i in idxs {
                let p = &mut self.procs[*i];
                p.reap();
                if let Some(st) = p.status {
                    bail!(
                        "{} exited while starting ({st}): see its message above",
                        p.name
                    );
                }
            }
            match self.lines.recv_timeout(left.min(Duration::from_millis(50))) {
                Ok((idx, _, line)) if line.trim() == READY_LINE => ready[idx] = true,
                Ok(_) => {}
                Err(RecvTimeoutError::Timeout) if left.is_zero() => {
                    let late: Vec<&str> = CHILDREN
                        .iter()
                        .zip(ready)
                        .filter(|(_, r)| !r)
                        .map(|(n, _)| *n)
                        .collect();
                    bail!("{} did not get ready within {:?}", late.join(", "), timeout);
                }
                Err(_) => {}
            }
        }
        Ok(())
    }

    /// Replaces child `idx` (dead, or killed here if it is not) with a new
    /// one, without waiting for it: [`Children::poll_started`] starts it
    /// once it is ready, so that the caller goes on watching the others.
    /// A live predecessor is killed and reaped later, without waiting for
    /// its teardown.
    pub fn respawn(&mut self, idx: usize) -> anyhow::Result<()> {
        let restarts = self.procs[idx].restarts + 1;
        let mut fresh = self.spawn(idx)?;
        fresh.restarts = restarts;
        fresh.awaiting_ready = true;
        let old = std::mem::replace(&mut self.procs[idx], fresh);
        if old.status.is_none() {
            old.signal(libc::SIGKILL);
            self.dying.push(old.child);
        }
        Ok(())
    }

    /// Sends `START <epoch_ns>` to every respawned child that has printed
    /// `READY` since; says which were started.
    /// One that cannot be sent its start (it died meanwhile) is killed:
    /// its exit is then reported as that child's fault.
    pub fn poll_started(&mut self, epoch_ns: u64) -> [bool; 3] {
        let mut started = [false; 3];
        while let Ok((idx, generation, line)) = self.lines.try_recv() {
            if idx == CONTROL_SLOT && is_switch_line(&line) {
                self.switch_lines.push(line);
                continue;
            }
            let p = &mut self.procs[idx];
            if p.awaiting_ready
                && p.generation == generation
                && p.status.is_none()
                && line.trim() == READY_LINE
            {
                p.awaiting_ready = false;
                if self.send_start(idx, epoch_ns).is_ok() {
                    started[idx] = true;
                } else {
                    self.kill(idx);
                }
            }
        }
        started
    }

    /// The controller's lines about its switches since the last call
    /// (read by [`Children::poll_started`], which every clock's loop calls).
    pub fn take_switch_lines(&mut self) -> Vec<String> {
        std::mem::take(&mut self.switch_lines)
    }

    /// The controller file a control-proc started from now on loads.
    pub fn set_controller(&mut self, snapshot: Option<String>) {
        self.cfg.controller = snapshot;
    }

    fn send_start(&mut self, idx: usize, epoch_ns: u64) -> anyhow::Result<()> {
        let p = &mut self.procs[idx];
        let stdin = p
            .stdin
            .as_mut()
            .ok_or_else(|| anyhow!("{} has no stdin", p.name))?;
        writeln!(stdin, "{START_WORD} {epoch_ns}")
            .with_context(|| format!("cannot start {}", p.name))?;
        stdin.flush()?;
        Ok(())
    }

    /// Sends `START <epoch>` to every child.
    pub fn start_run(&mut self, epoch_ns: u64) -> anyhow::Result<()> {
        for idx in 0..self.procs.len() {
            self.send_start(idx, epoch_ns)?;
        }
        Ok(())
    }

    /// A child that exited and was not reported yet, with its status.
    pub fn next_exited(&mut self) -> Option<(usize, String)> {
        self.dying
            .retain_mut(|c| !matches!(c.try_wait(), Ok(Some(_)) | Err(_)));
        for (idx, p) in self.procs.iter_mut().enumerate() {
            p.reap();
            if let (Some(st), false) = (p.status, p.reported) {
                p.reported = true;
                return Some((idx, st.to_string()));
            }
        }
        None
    }

    /// SIGKILL to child `idx` (a stalled one); its exit shows in
    /// [`Children::next_exited`].
    pub fn kill(&mut self, idx: usize) {
        self.procs[idx].signal(libc::SIGKILL);
    }

    /// The first child that has exited, with its status.
    pub fn first_exited(&mut self) -> Option<(&'static str, ExitStatus)> {
        for p in &mut self.procs {
            p.reap();
            if let Some(st) = p.status {
                return Some((p.name, st));
            }
        }
        None
    }

    /// Waits up to `grace` for all to exit by themselves, then SIGTERM,
    /// then SIGKILL. Returns the children that did not exit cleanly, but
    /// for those `restarting` at the end (dead, or not started yet: how
    /// they end is no fault). Their last words on stderr are written
    /// around a progress bar.
    pub fn stop(&mut self, grace: Duration, restarting: [bool; 3]) -> Vec<String> {
        crate::progress::suspend(|| self.stop_all(grace, restarting))
    }

    fn stop_all(&mut self, grace: Duration, restarting: [bool; 3]) -> Vec<String> {
        let mut problems = Vec::new();
        let deadline = Instant::now() + grace;
        for p in &mut self.procs {
            // Closing stdin also tells a child still in its handshake to go.
            p.stdin.take();
        }
        for signal in [None, Some(libc::SIGTERM), Some(libc::SIGKILL)] {
            for p in &mut self.procs {
                if p.status.is_some() {
                    continue;
                }
                if let Some(sig) = signal {
                    p.signal(sig);
                }
            }
            let until = if signal.is_none() {
                deadline
            } else {
                Instant::now() + Duration::from_millis(500)
            };
            while Instant::now() < until && self.procs.iter().any(|p| p.status.is_none()) {
                for p in &mut self.procs {
                    p.reap();
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            if self.procs.iter().all(|p| p.status.is_some()) {
                break;
            }
        }
        for (p, _) in self.procs.iter().zip(restarting).filter(|(_, r)| !r) {
            match p.status {
                Some(st) if st.success() => {}
                Some(st) => problems.push(format!("{} ended with {st}", p.name)),
                None => problems.push(format!("{} could not be stopped", p.name)),
            }
        }
        problems
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.dying {
            let _ = c.wait();
        }
        for p in &mut self.procs {
            if p.status.is_none() {
                p.signal(libc::SIGKILL);
                let _ = p.child.wait();
            }
        }
    }
}

/// `supervisor bridge` beside a run (`run --foxglove`, `--zenoh-listen`): a process of its
/// own, at a lower CPU priority (nice 10), so that serving clients never
/// takes time from the supervisor's loop; it reads the stack's telemetry
/// as any monitor does. It ends when it is dropped (SIGTERM, then SIGKILL),
/// and with the supervisor (PR_SET_PDEATHSIG) if that dies first.
pub struct BridgeChild {
    proc: ChildProc,
    last_check: Instant,
}

/// How long a bridge has to end after SIGTERM before it is killed.
const BRIDGE_GRACE: Duration = Duration::from_secs(3);

impl BridgeChild {
    /// Starts `supervisor bridge --name STACK` with the flags `serve`
    /// (this very executable); its output goes where the supervisor's goes.
    pub fn spawn(stack: &maglev_bus::StackName, serve: &[String]) -> anyhow::Result<BridgeChild> {
        let exe = std::env::current_exe().context("cannot find the supervisor's own executable")?;
        let mut cmd = Command::new(exe);
        cmd.args(["bridge", "--name", &stack.to_string()])
            .args(serve)
            .stdin(Stdio::null())
            .stdout(Stdio::inherit())
            .stderr(Stdio::inherit());
        // Its own end is a SIGTERM with a grace (`Drop`); this one is for a
        // supervisor killed outright, whose stack is reclaimed by the next
        // run: a bridge stopped then (SIGSTOP) would otherwise live on as
        // a node of the name and block that run.
        die_with_this_process(&mut cmd);
        // SAFETY: setpriority is async-signal-safe and changes only the
        // new process.
        unsafe {
            cmd.pre_exec(|| {
                libc::setpriority(libc::PRIO_PROCESS as _, 0, 10);
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .context("cannot start the bridge (supervisor bridge)")?;
        Ok(BridgeChild {
            proc: ChildProc::adopt("bridge", child, None, 0, false),
            last_check: Instant::now(),
        })
    }

    /// At most once a second: whether the bridge has ended since; the line
    /// that says so, once.
    pub fn check(&mut self) -> Option<String> {
        if self.proc.reported || self.last_check.elapsed() < Duration::from_secs(1) {
            return None;
        }
        self.last_check = Instant::now();
        self.proc.reap();
        let st = self.proc.status?;
        self.proc.reported = true;
        Some(format!(
            "the bridge ended ({st}): see its message above; the run goes on without it"
        ))
    }

    /// Ends the bridge (SIGTERM, then SIGKILL after [`BRIDGE_GRACE`]) and
    /// reaps it; says what went wrong, if anything did.
    pub fn stop(&mut self) -> Option<String> {
        let p = &mut self.proc;
        p.reap();
        if p.status.is_none() {
            // SAFETY: kill with the pid of our own unreaped child.
            unsafe { libc::kill(p.child.id() as libc::pid_t, libc::SIGTERM) };
            let end = Instant::now() + BRIDGE_GRACE;
            while p.status.is_none() && Instant::now() < end {
                std::thread::sleep(Duration::from_millis(10));
                p.reap();
            }
        }
        if p.status.is_none() {
            let _ = p.child.kill();
            p.status = p.child.wait().ok();
            return Some(format!(
                "the bridge did not end within {BRIDGE_GRACE:?} of SIGTERM and was killed"
            ));
        }
        match (p.status, p.reported) {
            // SIGTERM before its handler was in place: ended as asked.
            (Some(st), false) if !st.success() && st.signal() != Some(libc::SIGTERM) => {
                p.reported = true;
                Some(format!("the bridge ended ({st}): see its message above"))
            }
            _ => None,
        }
    }
}

impl Drop for BridgeChild {
    fn drop(&mut self) {
        if let Some(why) = self.stop() {
            tracing::warn!("{why}");
        }
    }
}

/// Removes what an earlier run of `stack` left behind (dead nodes, files of
/// a crashed supervisor) before a new one starts, and says so if there was
/// anything: the dead nodes, and every file and directory that was on disk
/// before and is gone now, whoever of iceoryx2 and `clean` removed it.
/// Then writes the stack's iceoryx2 config file, for `iox2` (see
/// [`maglev_bus::stack::write_iceoryx2_config`]).
///
/// First takes the name's lock ([`maglev_bus::stack::claim`]), which the
/// caller holds until the stack's files are removed: a second supervisor
/// of the name is refused with this one's pid before it reclaims
/// anything.
pub fn reclaim_reporting(
    stack: &maglev_bus::StackName,
) -> anyhow::Result<maglev_bus::stack::NameLock> {
    let (lock, reclaimed) = maglev_bus::stack::claim(stack)?;
    if !reclaimed.removed.is_empty() || reclaimed.dead_nodes > 0 {
        tracing::info!(
            "removed what an earlier stack '{stack}' left behind ({} dead nodes, {})",
            reclaimed.dead_nodes,
            reclaimed.removed
        );
    }
    let config = maglev_bus::stack::write_iceoryx2_config(stack)?;
    tracing::debug!(
        "wrote the stack's iceoryx2 config {} (`cd {} && iox2 node list`)",
        config.display(),
        stack.root_path().display()
    );
    Ok(lock)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in for cargo that "builds" by creating the files in
    /// `--target-dir`/release and records its arguments.
    ///
    /// The script is written by a `sh` child, not by this process: a file
    /// this process held open for writing would be inherited by whatever
    /// another test thread forks meanwhile, and executing it would then
    /// fail with ETXTBSY until that fork has exec'd.
    fn fake_cargo(dir: &Path, exit: i32) -> PathBuf {
        use std::io::Write;
        let script = dir.join("cargo");
        let text = format!(
            "#!/bin/sh\necho \"$@\" > {args}\nwhile [ $# -gt 0 ]; do [ \"$1\" = --target-dir ] && t=$2; shift; done\n\
             for n in plant-proc sensor-proc control-proc; do touch $t/release/$n; done\nexit {exit}\n",
            args = dir.join("args").display()
        );
        let mut writer = std::process::Command::new("sh")
            .args(["-c", "cat > \"$1\" && chmod 755 \"$1\"", "sh"])
            .arg(&script)
            .stdin(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        writer
            .stdin
            .take()
            .unwrap()
            .write_all(text.as_bytes())
            .unwrap();
        assert!(writer.wait().unwrap().success());
        script
    }

    #[test]
    fn missing_children_are_built_with_the_same_profile_and_target() {
        let dir = std::env::temp_dir().join(format!("maglev-launch-{}", std::process::id()));
        let bin = dir.join("target/release");
        std::fs::create_dir_all(&bin).unwrap();
        // Without cargo: refused, naming the binary and the command.
        let e = check_binaries_with(&bin, None).unwrap_err().to_string();
        assert!(
            e.contains("plant-proc is missing") && e.contains("cargo build"),
            "{e}"
        );
        let cargo = fake_cargo(&dir, 0);
        check_binaries_with(&bin, Some((&cargo, &dir))).unwrap();
        let args = std::fs::read_to_string(dir.join("args")).unwrap();
        assert!(args.starts_with("build --release --target-dir"), "{args}");
        assert!(
            args.contains(&dir.join("target").display().to_string()),
            "{args}"
        );
        assert!(
            args.contains("-p plant-proc -p sensor-proc -p control-proc"),
            "{args}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failed_build_is_reported() {
        let dir = std::env::temp_dir().join(format!("maglev-launch-fail-{}", std::process::id()));
        let bin = dir.join("target/release");
        std::fs::create_dir_all(&bin).unwrap();
        let cargo = fake_cargo(&dir, 3);
        let e = check_binaries_with(&bin, Some((&cargo, &dir)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("building the child binaries failed"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

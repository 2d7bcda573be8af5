//! Starting the child processes of a stack and the READY/START handshake
//! (see `maglev_bus::child`).

use anyhow::{anyhow, bail, Context};
use maglev_bus::child::{ClockMode, READY_LINE, START_WORD};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub const CHILDREN: [&str; 3] = ["plant-proc", "sensor-proc", "control-proc"];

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

/// Refuses to start unless every child binary exists.
pub fn check_binaries(dir: &Path) -> anyhow::Result<()> {
    for name in CHILDREN {
        let p = dir.join(name);
        if !p.is_file() {
            bail!(
                "child binary {} is missing: build all of them with `cargo build --release --workspace`",
                p.display()
            );
        }
    }
    Ok(())
}

/// What every child is told on its command line.
#[derive(Debug, Clone)]
pub struct ChildConfig {
    pub rig: String,
    pub name: String,
    pub clock: ClockMode,
    pub seed: Option<u64>,
    pub rt: String,
    pub placement: crate::run::Placement,
    pub trigger: maglev_bus::Trigger,
}

pub struct ChildProc {
    pub name: &'static str,
    pub child: Child,
    stdin: Option<ChildStdin>,
    pub status: Option<ExitStatus>,
}

/// The running children; whatever is still alive when this is dropped is killed.
pub struct Children {
    pub procs: Vec<ChildProc>,
}

impl Children {
    /// Starts all three and waits until each has printed READY.
    pub fn start(dir: &Path, cfg: &ChildConfig, timeout: Duration) -> anyhow::Result<Children> {
        let (tx, rx) = mpsc::channel::<(usize, String)>();
        let mut children = Children { procs: Vec::new() };
        for (idx, name) in CHILDREN.iter().enumerate() {
            let mut cmd = Command::new(dir.join(name));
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
            if *name == "control-proc" {
                cmd.args(["--trigger", cfg.trigger.as_str()]);
            }
            cmd.stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit());
            let mut child = cmd
                .spawn()
                .with_context(|| format!("cannot start {name}"))?;
            let stdout = child.stdout.take();
            let stdin = child.stdin.take();
            children.procs.push(ChildProc {
                name,
                child,
                stdin,
                status: None,
            });
            if let Some(out) = stdout {
                let tx = tx.clone();
                std::thread::spawn(move || {
                    // Drain to the end even when nobody listens any more, so a
                    // child never writes into a closed pipe.
                    for line in BufReader::new(out).lines().map_while(Result::ok) {
                        let _ = tx.send((idx, line));
                    }
                });
            }
        }
        let deadline = Instant::now() + timeout;
        let mut ready = [false; 3];
        while !ready.iter().all(|r| *r) {
            let left = deadline.saturating_duration_since(Instant::now());
            if let Some(dead) = children.first_exited() {
                bail!(
                    "{} exited while starting ({}): see its message above",
                    dead.0,
                    dead.1
                );
            }
            match rx.recv_timeout(left.min(Duration::from_millis(50))) {
                Ok((idx, line)) if line.trim() == READY_LINE => ready[idx] = true,
                Ok(_) => {}
                Err(mpsc::RecvTimeoutError::Timeout) if left.is_zero() => {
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
        Ok(children)
    }

    /// Sends `START <epoch>` to every child.
    pub fn start_run(&mut self, epoch_ns: u64) -> anyhow::Result<()> {
        for p in &mut self.procs {
            let stdin = p
                .stdin
                .as_mut()
                .ok_or_else(|| anyhow!("{} has no stdin", p.name))?;
            writeln!(stdin, "{START_WORD} {epoch_ns}")
                .with_context(|| format!("cannot start {}", p.name))?;
            stdin.flush()?;
        }
        Ok(())
    }

    /// The first child that has exited, with its status.
    pub fn first_exited(&mut self) -> Option<(&'static str, ExitStatus)> {
        for p in &mut self.procs {
            if p.status.is_none() {
                if let Ok(Some(st)) = p.child.try_wait() {
                    p.status = Some(st);
                }
            }
            if let Some(st) = p.status {
                return Some((p.name, st));
            }
        }
        None
    }

    /// Waits up to `grace` for all to exit by themselves, then SIGTERM,
    /// then SIGKILL. Returns the children that did not exit cleanly.
    pub fn stop(&mut self, grace: Duration) -> Vec<String> {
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
                    // SAFETY: kill with a pid we own and a valid signal.
                    unsafe {
                        libc::kill(p.child.id() as libc::pid_t, sig);
                    }
                }
            }
            let until = if signal.is_none() {
                deadline
            } else {
                Instant::now() + Duration::from_millis(500)
            };
            while Instant::now() < until && self.procs.iter().any(|p| p.status.is_none()) {
                for p in &mut self.procs {
                    if p.status.is_none() {
                        if let Ok(Some(st)) = p.child.try_wait() {
                            p.status = Some(st);
                        }
                    }
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            if self.procs.iter().all(|p| p.status.is_some()) {
                break;
            }
        }
        for p in &mut self.procs {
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
        for p in &mut self.procs {
            if p.status.is_none() {
                let _ = p.child.kill();
                let _ = p.child.wait();
            }
        }
    }
}

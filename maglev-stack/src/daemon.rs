//! `supervisor run --daemon`: the same run, detached. Every input is
//! checked in the foreground first, so bad input still fails where the
//! user sees it; the detached supervisor writes a pid file and a log.

use anyhow::Context;
use maglev_bus::StackName;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Command, Stdio};

pub fn default_pid_file(stack: &StackName) -> PathBuf {
    PathBuf::from(format!("/tmp/maglev-{stack}.pid"))
}

pub fn log_file(stack: &StackName) -> PathBuf {
    PathBuf::from(format!("/tmp/maglev-{stack}.log"))
}

/// A supervisor [`detach`] started.
#[derive(Debug, Clone, PartialEq)]
pub struct Detached {
    pub stack: String,
    pub pid: u32,
    pub log: PathBuf,
    pub pid_file: PathBuf,
}

impl Detached {
    /// What `run --daemon` prints.
    pub fn text(&self) -> String {
        format!(
            "supervisor: stack '{stack}' runs detached as pid {}; log {}; pid file {}; stop it with `supervisor stop --name {stack}`",
            self.pid,
            self.log.display(),
            self.pid_file.display(),
            stack = self.stack,
        )
    }

    /// What `run --daemon --json` prints.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "stack": self.stack,
            "pid": self.pid,
            "log": self.log.display().to_string(),
            "pid_file": self.pid_file.display().to_string(),
        })
    }
}

/// Starts this command line again without `--daemon`, in its own session,
/// with its output in the log, and returns once it runs.
pub fn detach(stack: &StackName, pid_file: Option<PathBuf>) -> anyhow::Result<Detached> {
    let exe = std::env::current_exe().context("cannot find the supervisor's own executable")?;
    let pid_file = pid_file.unwrap_or_else(|| default_pid_file(stack));
    let mut args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--daemon")
        .collect();
    if !args
        .iter()
        .any(|a| a == "--pid-file" || a.starts_with("--pid-file="))
    {
        args.push("--pid-file".into());
        args.push(pid_file.display().to_string());
    }
    let log_path = log_file(stack);
    let log = std::fs::File::create(&log_path)
        .with_context(|| format!("cannot create the log {}", log_path.display()))?;
    let mut cmd = Command::new(exe);
    cmd.args(&args)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    // SAFETY: setsid is async-signal-safe and touches nothing of ours.
    unsafe {
        cmd.pre_exec(|| {
            libc::setsid();
            Ok(())
        });
    }
    let child = cmd
        .spawn()
        .context("cannot start the detached supervisor")?;
    Ok(Detached {
        stack: stack.to_string(),
        pid: child.id(),
        log: log_path,
        pid_file,
    })
}

/// The pid file of a running supervisor; removed when dropped.
pub struct PidFile(PathBuf);

impl PidFile {
    pub fn create(path: PathBuf) -> anyhow::Result<PidFile> {
        std::fs::write(&path, format!("{}\n", std::process::id()))
            .with_context(|| format!("cannot write the pid file {}", path.display()))?;
        Ok(PidFile(path))
    }
}

impl Drop for PidFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

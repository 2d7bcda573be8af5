//! `supervisor run --daemon`: the same run, detached. Every input is
//! checked in the foreground first, so bad input still fails where the
//! user sees it; the detached supervisor writes a pid file and a log.

use crate::exit::Exit;
use anyhow::Context;
use maglev_bus::StackName;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The detached supervisor's pid file, `/tmp/maglev/STACK.pid`: beside
/// the stack's root (which goes when the stack ends), this user's only
/// ([`maglev_bus::stack::open_private`]).
pub fn default_pid_file(stack: &StackName) -> PathBuf {
    Path::new(maglev_bus::stack::ROOT_BASE).join(format!("{stack}.pid"))
}

/// The detached supervisor's log, `/tmp/maglev/STACK.log`, 0600: it
/// outlives the run, so that `supervisor logs` shows how it ended.
pub fn log_file(stack: &StackName) -> PathBuf {
    Path::new(maglev_bus::stack::ROOT_BASE).join(format!("{stack}.log"))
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

/// How long [`detach`] waits for the detached stack to run.
const UP_TIMEOUT: Duration = Duration::from_secs(60);

/// Starts this command line again without `--daemon`, in its own session,
/// with its output in the log, and returns once its stack runs (its info
/// file says so), or fails with the detached supervisor's own error and
/// exit code when it ends first: a name in use or a recording that cannot
/// be written fail here, where the user sees them, not only in the log.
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
    // A name in use is refused here, with its supervisor's pid, before
    // this start truncates the log of the running one. The lock is held
    // from here and handed to the detached supervisor, which writes the
    // pid file under it: two starts of one name at the same instant
    // cannot both get past this line.
    let lock = maglev_bus::stack::NameLock::take(stack)?;
    let log_path = log_file(stack);
    let log = maglev_bus::stack::open_private(&log_path, true)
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
    let mut handed = lock.hand_to(&mut cmd);
    let mut child = match cmd.spawn() {
        Ok(child) => child,
        Err(e) => {
            drop(handed.take_back());
            return Err(e).context("cannot start the detached supervisor");
        }
    };
    // Until then a refused start names this process, which is starting it.
    let _ = handed.held_by(child.id());
    drop(handed);
    wait_up(&mut child, stack, &log_path)?;
    Ok(Detached {
        stack: stack.to_string(),
        pid: child.id(),
        log: log_path,
        pid_file,
    })
}

/// Waits until the detached supervisor `child` runs `stack`, or has ended
/// (successfully: a short run that is over already). One that ended with
/// an error gives that error, the last `error:` line of its log, with its
/// exit code. After [`UP_TIMEOUT`] it is taken as running, with a warning.
fn wait_up(child: &mut Child, stack: &StackName, log: &Path) -> anyhow::Result<()> {
    let end = Instant::now() + UP_TIMEOUT;
    loop {
        if let Some(status) = child
            .try_wait()
            .context("cannot watch the detached supervisor")?
        {
            if status.success() {
                return Ok(());
            }
            let text = std::fs::read_to_string(log).unwrap_or_default();
            let why = text
                .lines()
                .rev()
                .find_map(|l| l.strip_prefix("supervisor: error: "))
                .unwrap_or("see its log")
                .to_string();
            let exit = Exit::ALL
                .into_iter()
                .find(|e| Some(e.code()) == status.code())
                .unwrap_or(Exit::Failed);
            return Err(exit.error(format!(
                "the detached supervisor ended before its stack ran ({status}): {why} (log {})",
                log.display()
            )));
        }
        if crate::info::running(stack).is_some_and(|i| i.pid == child.id() && i.is_running()) {
            return Ok(());
        }
        if Instant::now() >= end {
            tracing::warn!(
                "the detached supervisor (pid {}) has not said its stack runs within {UP_TIMEOUT:?}; see its log {}",
                child.id(),
                log.display()
            );
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The pid file of a running supervisor, 0600, written once it holds
/// its stack's name; removed when dropped.
pub struct PidFile(PathBuf);

impl PidFile {
    pub fn create(path: PathBuf) -> anyhow::Result<PidFile> {
        use std::io::Write;
        maglev_bus::stack::open_private(&path, true)
            .and_then(|mut f| writeln!(f, "{}", std::process::id()))
            .with_context(|| format!("cannot write the pid file {}", path.display()))?;
        Ok(PidFile(path))
    }
}

impl Drop for PidFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

//! `supervisor logs --name STACK [--follow]`: the log a detached stack
//! writes (`run --daemon`: `/tmp/maglev/STACK.log`, [`crate::daemon`]),
//! printed whole; with `--follow`, then what it adds, until the stack ends,
//! Ctrl-C or SIGTERM, or stdout closes.

use crate::exit::Exit;
use anyhow::Context;
use maglev_bus::StackName;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::os::unix::fs::MetadataExt;
use std::path::Path;
use std::time::{Duration, SystemTime};

/// How often `--follow` looks for more.
const POLL: Duration = Duration::from_millis(100);

/// A log written this recently belongs to a stack that is starting (its
/// info file not written yet): `--follow` waits for it.
const STARTING: Duration = Duration::from_secs(5);

/// Prints `name`'s log, and with `follow` what it adds until the stack
/// ends. No log: [`Exit::NoStack`].
pub fn print(name: &str, follow: bool) -> anyhow::Result<()> {
    let stack = StackName::new(name)?;
    let path = crate::daemon::log_file(&stack);
    let mut file = match maglev_bus::stack::read_private(&path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(Exit::NoStack.error(format!(
                "no log of stack '{name}': {} does not exist (a stack writes one when started with `supervisor run --daemon --name {name}`)",
                path.display()
            )))
        }
        Err(e) => return Err(e).with_context(|| format!("cannot open {}", path.display())),
    };
    let mut at = 0u64;
    if !copy_new(&mut file, &mut at)? || !follow {
        return Ok(());
    }
    maglev_bus::install_shutdown_handler()?;
    // The supervisor last seen running the stack: it removes its info file
    // before it prints its summary, so the follow ends when that process
    // has, not when the file goes.
    let mut seen: Option<crate::info::StackInfo> = None;
    loop {
        if let Some(info) = crate::info::running(&stack) {
            seen = Some(info);
        }
        let running = seen
            .as_ref()
            .is_some_and(|info| crate::info::check_alive(info).is_ok());
        let starting = seen.is_none() && written_within(&path, STARTING);
        if !(running || starting) {
            // Its last lines, written as it ended.
            copy_new(&mut file, &mut at)?;
            return Ok(());
        }
        if maglev_bus::signals::poll_shutdown() {
            return Ok(());
        }
        std::thread::sleep(POLL);
        // A new run of the name made a new log: follow that one.
        if replaced(&file, &path) {
            if let Ok(f) = maglev_bus::stack::read_private(&path) {
                (file, at) = (f, 0);
            }
        }
        if !copy_new(&mut file, &mut at)? {
            return Ok(());
        }
    }
}

/// Copies what `file` has past `at` to stdout and moves `at` on; a file
/// cut shorter (truncated by a new run) is read again from its start.
/// `Ok(false)`: stdout's reader has gone.
fn copy_new(file: &mut File, at: &mut u64) -> anyhow::Result<bool> {
    copy_new_to(file, at, &mut crate::output::write)
}

/// [`copy_new`] into `out`, which returns `Ok(false)` when it takes no more.
fn copy_new_to(
    file: &mut File,
    at: &mut u64,
    out: &mut dyn FnMut(&[u8]) -> anyhow::Result<bool>,
) -> anyhow::Result<bool> {
    let len = file.metadata().context("reading the log")?.len();
    if len < *at {
        *at = 0;
    }
    file.seek(SeekFrom::Start(*at))?;
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let n = file.read(&mut buf).context("reading the log")?;
        if n == 0 {
            return Ok(true);
        }
        *at += n as u64;
        if !out(&buf[..n])? {
            return Ok(false);
        }
    }
}

/// Whether `path` was modified within `d` of now.
fn written_within(path: &Path, d: Duration) -> bool {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .is_ok_and(|t| SystemTime::now().duration_since(t).unwrap_or_default() < d)
}

/// Whether `path` is now another file than `file` (removed and made anew).
fn replaced(file: &File, path: &Path) -> bool {
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => (a.dev(), a.ino()) != (b.dev(), b.ino()),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn new_bytes_are_copied_once_and_a_truncated_log_from_its_start() {
        let p = std::env::temp_dir().join(format!("maglev-logs-{}.log", std::process::id()));
        std::fs::write(&p, b"one\n").unwrap();
        let mut f = File::open(&p).unwrap();
        let mut at = 0;
        let mut got = Vec::new();
        let copy = |f: &mut File, at: &mut u64, got: &mut Vec<u8>| {
            copy_new_to(f, at, &mut |b: &[u8]| {
                got.extend_from_slice(b);
                Ok(true)
            })
            .unwrap()
        };
        assert!(copy(&mut f, &mut at, &mut got));
        assert_eq!((at, &got[..]), (4, &b"one\n"[..]));
        assert!(copy(&mut f, &mut at, &mut got));
        assert_eq!(got.len(), 4, "nothing new, nothing copied");
        std::fs::OpenOptions::new()
            .append(true)
            .open(&p)
            .unwrap()
            .write_all(b"two\n")
            .unwrap();
        assert!(copy(&mut f, &mut at, &mut got));
        assert_eq!((at, &got[..]), (8, &b"one\ntwo\n"[..]));
        std::fs::write(&p, b"x\n").unwrap();
        assert!(copy(&mut f, &mut at, &mut got));
        assert_eq!((at, &got[8..]), (2, &b"x\n"[..]));
        // A reader that went away stops the copy.
        std::fs::write(&p, b"more\n").unwrap();
        at = 0;
        assert!(!copy_new_to(&mut f, &mut at, &mut |_| Ok(false)).unwrap());
        assert!(written_within(&p, Duration::from_secs(60)));
        assert!(!replaced(&f, &p));
        std::fs::remove_file(&p).unwrap();
        std::fs::write(&p, b"new\n").unwrap();
        assert!(replaced(&f, &p));
        std::fs::remove_file(&p).unwrap();
    }

    #[test]
    fn a_stack_without_a_log_is_no_stack() {
        let name = format!("nolog{}", std::process::id());
        let e = print(&name, false).unwrap_err();
        assert_eq!(crate::exit::code_of(&e), 4);
        assert!(
            e.to_string().contains(&format!("/tmp/maglev/{name}.log")),
            "{e}"
        );
    }
}

//! Standard output that a closed pipe cannot crash (`supervisor ctl status
//! | head -1`): what no reader is left to read is dropped, and the command
//! finishes its work and exits with its usual code.

use anyhow::Context;
use std::io::Write;

/// Writes `text` to stdout and flushes; a closed stdout is not an error.
pub fn print(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("writing to stdout"),
    }
}

/// [`print`] with a newline.
pub fn println(text: &str) -> anyhow::Result<()> {
    print(&format!("{text}\n"))
}

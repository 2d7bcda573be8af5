//! Standard output that a closed pipe cannot crash (`supervisor ctl status
//! | head -1`): what no reader is left to read is dropped, and the command
//! finishes its work and exits with its usual code.

use anyhow::Context;
use std::io::Write;

/// Writes `bytes` to stdout and flushes: `Ok(false)` when the reader has
/// gone (a closed pipe), which is not an error; a command that would go
/// on writing (`logs --follow`) stops there.
pub fn write(bytes: &[u8]) -> anyhow::Result<bool> {
    let mut out = std::io::stdout().lock();
    match out.write_all(bytes).and_then(|()| out.flush()) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(e).context("writing to stdout"),
    }
}

/// Writes `text` to stdout and flushes; a closed stdout is not an error.
pub fn print(text: &str) -> anyhow::Result<()> {
    write(text.as_bytes()).map(drop)
}

/// [`print`] with a newline.
pub fn println(text: &str) -> anyhow::Result<()> {
    print(&format!("{text}\n"))
}

/// `v` as one JSON document on stdout (pretty, with a final newline): what
/// every `--json` of a report prints.
pub fn json(v: &serde_json::Value) -> anyhow::Result<()> {
    print(&(serde_json::to_string_pretty(v)? + "\n"))
}

/// An `f32` as the JSON number it prints as (12.3, not 12.300000190734863);
/// `null` when not finite.
pub fn f32_value(x: f32) -> serde_json::Value {
    if !x.is_finite() {
        return serde_json::Value::Null;
    }
    x.to_string()
        .parse::<f64>()
        .ok()
        .and_then(serde_json::Number::from_f64)
        .map_or(serde_json::Value::Null, serde_json::Value::Number)
}

/// A number as JSON; `null` when it is not finite (a value that never
/// arrived).
pub fn json_number(v: f64) -> serde_json::Value {
    serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, Into::into)
}

//! `supervisor record`: record a remote stack's telemetry (at its bridge's
//! rate), events and latency summaries, until --duration, --count rows,
//! Ctrl-C, or the stack ends.

use super::Connect;
use maglev_stack::{DEFAULT_STACK, STACK_ENV};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct RecordCmd {
    #[command(flatten)]
    pub connect: Connect,
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    /// FILE.csv or FILE.mcap.
    #[arg(long)]
    pub out: PathBuf,
    /// Seconds to record (default: until Ctrl-C or the stack ends).
    #[arg(long, allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Stop after this many rows (with --duration, whichever comes first).
    #[arg(long)]
    pub count: Option<u64>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
}

impl RecordCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let RecordCmd {
            connect,
            name,
            out,
            duration,
            count,
            json,
        } = self;
        let d = duration
            .map(|d| maglev::spec::check_seconds("--duration", d))
            .transpose()?;
        if count == Some(0) {
            anyhow::bail!("--count 0: record at least one row, or leave --count out");
        }
        if connect.connect.is_empty() {
            anyhow::bail!("supervisor record: give --connect tcp/HOST:PORT (a stack here records itself: `supervisor run --record FILE`)");
        }
        let session = crate::remote::client::connect(&connect.connect)?;
        let r = crate::remote::client::record(&session, &name, &out, d, count)?;
        let stack = r
            .keys
            .as_ref()
            .map_or(name.clone(), |k| format!("{}/{}", k.host, k.stack));
        if json {
            maglev_stack::output::json(&serde_json::json!({
                "stack": stack,
                "out": out.display().to_string(),
                "rows": r.rows,
                "events": r.events,
                "ended": r.why,
            }))
        } else {
            maglev_stack::output::println(&format!(
                "recorded {} rows and {} events of stack {stack} to {} ({})",
                r.rows,
                r.events,
                out.display(),
                r.why
            ))
        }
    }
}

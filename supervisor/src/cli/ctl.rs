//! `supervisor ctl`: send a command to a running stack: status | setpoint
//! 5.5mm | force 2N | stop | restart control-proc.

use super::Connect;
use maglev_stack::{DEFAULT_STACK, STACK_ENV};

#[derive(Debug, clap::Args)]
pub struct CtlCmd {
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    #[command(flatten)]
    pub connect: Connect,
    /// The answer as one JSON object (`status --json` is the same).
    #[arg(long)]
    pub json: bool,
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub words: Vec<String>,
}

impl CtlCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let CtlCmd {
            name,
            connect,
            json,
            words,
        } = self;
        let status = matches!(words.as_slice(), [w] if w == "status");
        let mut words = words;
        if json && status {
            words.push("--json".into());
        }
        let (ok, text) = if connect.connect.is_empty() {
            maglev_stack::ctl::send(&name, &words)?
        } else {
            let session = crate::remote::client::connect(&connect.connect)?;
            crate::remote::client::ctl(&session, &connect.connect, &name, &words)?
        };
        let status_json =
            words.first().is_some_and(|w| w == "status") && words.iter().any(|w| w == "--json");
        match (ok, json, status_json) {
            // The supervisor's own object, pretty.
            (true, _, true) => match serde_json::from_str::<serde_json::Value>(&text) {
                Ok(v) => maglev_stack::output::json(&v)?,
                Err(_) => maglev_stack::output::println(&text)?,
            },
            (_, true, _) => maglev_stack::output::json(&serde_json::json!({
                "stack": name,
                "request": words.join(" "),
                "ok": ok,
                "answer": text,
            }))?,
            (true, false, _) => maglev_stack::output::println(&text)?,
            (false, false, _) => {}
        }
        if ok {
            Ok(())
        } else {
            anyhow::bail!("{text}")
        }
    }
}

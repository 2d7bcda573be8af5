//! `supervisor monitor`: attach to a running stack: a terminal UI, or JSON
//! lines with --json.

use super::Connect;
use maglev_stack::{DEFAULT_STACK, STACK_ENV};

#[derive(Debug, clap::Args)]
pub struct MonitorCmd {
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    #[command(flatten)]
    pub connect: Connect,
    /// One JSON object per telemetry sample on stdout, for scripts.
    #[arg(long)]
    pub json: bool,
    /// Stop after this many seconds (--json).
    #[arg(long, allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Stop after this many samples (--json; with --duration, whichever
    /// comes first).
    #[arg(long, requires = "json")]
    pub count: Option<u64>,
    /// Keys change the setpoint (up/down) and the force (left/right, 0).
    #[arg(long)]
    pub control: bool,
}

impl MonitorCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let MonitorCmd {
            name,
            connect,
            json,
            duration,
            count,
            control,
        } = self;
        let remote = if connect.connect.is_empty() {
            None
        } else {
            Some(crate::remote::client::connect(&connect.connect)?)
        };
        if json {
            if count == Some(0) {
                anyhow::bail!("--count 0: print at least one sample, or leave --count out");
            }
            let stop = crate::monitor::JsonStop {
                duration: duration
                    .map(|d| maglev::spec::check_seconds("--duration", d))
                    .transpose()?,
                count,
            };
            let Some(session) = &remote else {
                return crate::monitor::run_json(&name, stop);
            };
            return crate::remote::client::monitor_json(session, &name, stop);
        }
        if !control {
            return match &remote {
                None => crate::monitor::run_tui(&name, None),
                Some(session) => crate::remote::client::monitor_tui(session, &name, None),
            };
        }
        // The keys send absolute values, stepped from what the
        // stack's newest telemetry shows.
        let stack = name.clone();
        let remote_tui = remote.clone();
        let endpoints = connect.connect.clone();
        let mut send = move |key: crate::monitor::ControlKey,
                             setting: crate::monitor::Setting|
              -> anyhow::Result<String> {
            let words = setting.words(key)?;
            let (_, text) = match &remote {
                None => maglev_stack::ctl::send(&stack, &words)?,
                Some(session) => crate::remote::client::ctl(session, &endpoints, &stack, &words)?,
            };
            Ok(text)
        };
        match &remote_tui {
            None => crate::monitor::run_tui(&name, Some(&mut send)),
            Some(session) => crate::remote::client::monitor_tui(session, &name, Some(&mut send)),
        }
    }
}

//! `supervisor stop`: stop a running stack (`ctl stop`) and wait until its
//! supervisor is gone.

use maglev_stack::{DEFAULT_STACK, STACK_ENV};

#[derive(Debug, clap::Args)]
pub struct StopCmd {
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    /// Seconds to wait for it to end.
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    pub timeout: f64,
}

impl StopCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let StopCmd { name, timeout } = self;
        let t = maglev::spec::check_seconds("--timeout", timeout)?;
        let s = maglev_stack::ctl::stop(&name, t)?;
        maglev_stack::output::println(&format!(
            "stopped stack '{name}'{} in {:.1} s",
            s.pid
                .map(|p| format!(" (supervisor pid {p})"))
                .unwrap_or_default(),
            s.waited.as_secs_f64()
        ))
    }
}

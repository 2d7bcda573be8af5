//! `supervisor logs`: print the log of a stack started with `run --daemon`
//! (/tmp/maglev/STACK.log).

use maglev_stack::{DEFAULT_STACK, STACK_ENV};

#[derive(Debug, clap::Args)]
pub struct LogsCmd {
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    /// Keep printing what it adds until the stack ends (or Ctrl-C).
    #[arg(long, short = 'f')]
    pub follow: bool,
}

impl LogsCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let LogsCmd { name, follow } = self;
        maglev_stack::logs::print(&name, follow)
    }
}

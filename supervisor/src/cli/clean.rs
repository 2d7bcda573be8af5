//! `supervisor clean`: remove what a stack left in /dev/shm and its root
//! path.

use anyhow::Context;
use maglev_bus::StackName;
use maglev_stack::{DEFAULT_STACK, STACK_ENV};

#[derive(Debug, clap::Args)]
pub struct CleanCmd {
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
}

impl CleanCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let CleanCmd { name } = self;
        let stack = StackName::new(&name)?;
        // A running supervisor's name is refused with its pid.
        let (_lock, r) = maglev_bus::stack::claim(&stack).context("cleaning")?;
        maglev_stack::output::println(&format!(
            "removed {} and {} dead node(s) of stack '{}'",
            r.removed, r.dead_nodes, stack
        ))
    }
}

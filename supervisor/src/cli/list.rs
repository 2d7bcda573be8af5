//! `supervisor list`: the stacks running here: name, rig, clock, command,
//! supervisor pid and uptime.

use super::Connect;

#[derive(Debug, clap::Args)]
pub struct ListCmd {
    #[command(flatten)]
    pub connect: Connect,
    /// One JSON object: `stacks`, and `stale` info files left by a
    /// supervisor that no longer runs.
    #[arg(long)]
    pub json: bool,
}

impl ListCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let ListCmd { connect, json } = self;
        let now = maglev_stack::info::unix_now_s();
        if !connect.connect.is_empty() {
            let session = crate::remote::client::connect(&connect.connect)?;
            let stacks = crate::remote::client::list(&session)?;
            return if json {
                maglev_stack::output::json(&crate::remote::client::list_json(&stacks, now))
            } else {
                maglev_stack::output::print(&crate::remote::client::list_text(&stacks, now))
            };
        }
        let l = maglev_stack::info::scan();
        if json {
            maglev_stack::output::json(&maglev_stack::info::list_json(&l, now))
        } else {
            maglev_stack::output::print(&maglev_stack::info::list_text(&l, now))
        }
    }
}

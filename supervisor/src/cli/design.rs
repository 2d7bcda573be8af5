//! `supervisor design`: print the design of a rig from its rig file, as
//! its folder's design tools make it: Table 2 (seed 000) for the
//! suspension, the model's wn0 for the push-pull axis, K_LSDP (appendix B
//! of seed 002) and the Hadamard designs for the bearing, the tutorial's
//! pole placement for the ball.

use maglev::rigs::registry::AnyRig;

#[derive(Debug, clap::Args)]
pub struct DesignCmd {
    #[arg(long, default_value = maglev::rigs::registry::DEFAULT_RIG)]
    pub rig: String,
    /// One JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub args: crate::design_args::DesignArgs,
}

impl DesignCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let DesignCmd { rig, json, args } = self;
        let report = crate::design_args::run(&rig, &AnyRig::load(&rig)?, &args)?;
        if json {
            maglev_stack::output::println(&serde_json::to_string_pretty(&report.json)?)?;
        } else {
            maglev_stack::output::print(&report.text)?;
        }
        Ok(())
    }
}

//! `supervisor contract`: the contract a controller of one's own keeps with
//! a rig's stack: services, payload layouts, type names and rules,
//! generated from the Rust types.

use maglev::rigs::registry::{AnyRig, RigVisitor};
use maglev::rigs::Rig;

#[derive(Debug, clap::Args)]
pub struct ContractCmd {
    /// Built-in rig name or path to a rig file.
    #[arg(long, default_value = maglev::rigs::registry::DEFAULT_RIG)]
    pub rig: String,
    /// As a Python module of ctypes structures (checks its layouts on import).
    #[arg(long, conflicts_with_all = ["c", "json"])]
    pub python: bool,
    /// As a C header (checks its layouts when compiled).
    #[arg(long, conflicts_with = "json")]
    pub c: bool,
    /// As one JSON object.
    #[arg(long)]
    pub json: bool,
}

impl ContractCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let ContractCmd {
            rig,
            python,
            c,
            json,
        } = self;
        let contract = AnyRig::load(&rig)?.visit(ContractCommand);
        let text = if python {
            contract.python()
        } else if c {
            contract.c_header()
        } else if json {
            format!("{}\n", serde_json::to_string_pretty(&contract)?)
        } else {
            contract.text()
        };
        maglev_stack::output::print(&text)
    }
}

/// `supervisor contract`: the contract of whichever rig the rig file describes.
struct ContractCommand;

impl RigVisitor for ContractCommand {
    type Output = maglev::rigs::contract::Contract;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        maglev::rigs::contract::of(&rig)
    }
}

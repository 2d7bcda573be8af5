//! `supervisor rig`: the rigs: which are built in, and what a controller of
//! one reads and writes.

use maglev::rigs::registry::{AnyRig, RigVisitor};
use maglev::rigs::Rig;

#[derive(Debug, clap::Args)]
pub struct RigCmd {
    #[command(subcommand)]
    pub command: RigSubcommand,
}

impl RigCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let RigCmd { command } = self;
        rig_command(command)
    }
}

#[derive(Debug, clap::Subcommand)]
pub enum RigSubcommand {
    /// The built-in rigs, by name and kind.
    List {
        /// One JSON object per line: name, kind.
        #[arg(long)]
        json: bool,
    },
    /// A rig's controller interface: the measurements a controller reads
    /// and the commands it writes (unit, range, value at the operating
    /// point), its rate, and the reference it gets.
    Show {
        /// Built-in rig name or path to a rig file.
        rig: String,
        /// One JSON object instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Check a controller file against a rig as `run --controller` does,
    /// and print its closed loops with the rig's linearised plant.
    Check {
        /// Built-in rig name or path to a rig file.
        rig: String,
        /// The controller file.
        controller: String,
        /// One JSON object instead of the text.
        #[arg(long)]
        json: bool,
    },
}

/// `supervisor rig list|show`.
fn rig_command(command: RigSubcommand) -> anyhow::Result<()> {
    match command {
        RigSubcommand::List { json } => {
            let lines: Vec<String> = maglev::rigs::registry::BUILT_IN
                .iter()
                .map(|(name, text)| {
                    let kind = AnyRig::parse(text, name).map(|r| r.kind().as_str());
                    let kind = kind.unwrap_or("unreadable");
                    if json {
                        serde_json::json!({ "name": name, "kind": kind }).to_string()
                    } else {
                        format!("{name:<12} {kind}")
                    }
                })
                .collect();
            maglev_stack::output::println(&lines.join("\n"))
        }
        RigSubcommand::Show { rig, json } => {
            let interface = AnyRig::load(&rig)?.visit(InterfaceCommand);
            if json {
                maglev_stack::output::println(&serde_json::to_string_pretty(&interface)?)
            } else {
                maglev_stack::output::print(&interface.text())
            }
        }
        RigSubcommand::Check {
            rig,
            controller,
            json,
        } => {
            let (report, text) = AnyRig::load(&rig)?.visit(CheckCommand(&controller))?;
            if json {
                maglev_stack::output::println(&serde_json::to_string_pretty(&report)?)
            } else {
                maglev_stack::output::print(&text)
            }
        }
    }
}

/// `supervisor rig show`: the controller interface of whichever rig the
/// rig file describes.
struct InterfaceCommand;

impl RigVisitor for InterfaceCommand {
    type Output = maglev::rigs::interface::ControllerInterface;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        rig.controller_interface()
    }
}

/// `supervisor rig check`: the rig's own loader first (what a control
/// process runs), then the report of the closed loops.
struct CheckCommand<'a>(&'a str);

impl RigVisitor for CheckCommand<'_> {
    type Output = anyhow::Result<(serde_json::Value, String)>;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        let choice = maglev::rigs::ControllerChoice {
            file: Some(self.0.to_string()),
        };
        rig.controller(&choice)?;
        Ok(maglev::rigs::controller_file::check_report(
            self.0,
            &rig.controller_interface(),
        )?)
    }
}

//! `supervisor soak`: run a stack in real time and SIGKILL a random child
//! every few seconds (seeded): report how long each recovery took, whether
//! the supervisor killed a healthy child, face hits and files left. Fails
//! unless every kill recovered, nobody was blamed wrongly, no face was
//! touched and nothing was left (exit 3).

use super::write_json;
use maglev::rigs::registry::{AnyRig, RigVisitor};
use maglev::rigs::Rig;
use maglev_bus::RtMode;
use maglev_stack::exit::Exit;
use maglev_stack::{launch, DEFAULT_STACK, STACK_ENV};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct SoakCmd {
    /// Built-in rig name or path to a rig file.
    #[arg(long, default_value = maglev::rigs::registry::DEFAULT_RIG)]
    pub rig: String,
    /// Stack name.
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    /// How many kills.
    #[arg(long, default_value_t = 100, allow_hyphen_values = true)]
    pub kills: u32,
    /// Seed of the kills' times and victims.
    #[arg(long, default_value_t = 1, allow_hyphen_values = true)]
    pub seed: u64,
    /// Seconds between kills, LO..HI (drawn uniformly).
    #[arg(long, default_value = "4..6", allow_hyphen_values = true)]
    pub interval: String,
    /// Real-time setup of the children: off, warn or strict.
    #[arg(long, default_value = "warn")]
    pub rt: RtMode,
    /// Also write the run's recording: FILE.csv (events beside) or FILE.mcap.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Print the report as one JSON object instead of the text.
    #[arg(long)]
    pub json: bool,
    /// Write the report as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json_out: Option<PathBuf>,
    /// The controller file control-proc runs (as `run --controller`).
    #[arg(long, visible_alias = "gains")]
    pub controller: Option<String>,
    /// A controller of one's own in control-proc's place (as `run
    /// --controller-cmd`).
    #[arg(long, value_name = "COMMAND")]
    pub controller_cmd: Option<String>,
}

impl SoakCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let SoakCmd {
            rig,
            name,
            kills,
            seed,
            interval,
            rt,
            record,
            json,
            json_out,
            controller,
            controller_cmd,
        } = self;
        maglev_bus::install_shutdown_handler()?;
        let args = crate::soak::SoakArgs {
            rig: rig.clone(),
            name,
            kills,
            seed,
            interval_s: crate::soak::parse_interval(&interval)?,
            rt,
            bin_dir: launch::default_bin_dir()?,
            record,
            controller,
            controller_cmd,
        };
        let report = AnyRig::load(&rig)?.visit(SoakCommand(args))?;
        if let Some(p) = &json_out {
            write_json(p, &report.json())?;
        }
        if json {
            maglev_stack::output::json(&report.json())?;
        } else {
            maglev_stack::output::print(&report.text())?;
        }
        if !report.passed() {
            return Err(Exit::Failed.error(format!(
                "the soak failed: see the report {}",
                if json { "(\"passed\": false)" } else { "above" }
            )));
        }
        Ok(())
    }
}

/// `supervisor soak` on whichever rig the rig file describes.
struct SoakCommand(crate::soak::SoakArgs);

impl RigVisitor for SoakCommand {
    type Output = anyhow::Result<crate::soak::SoakReport>;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        crate::soak::soak(rig, &self.0)
    }
}

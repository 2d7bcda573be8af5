//! `supervisor tune`: auto-tune a rig from a cold start, as its folder's
//! `RigTuning` says (the push-pull axis: sensor calibration, relay
//! identification, levitation, bias adjustment, PD tuning, seed 001).

use maglev::rigs::registry::{default_tuned_rig, AnyRig, TuneFlags, TuningVisitor};
use maglev::rigs::tuning::RigTuning;
use maglev_bus::StackName;
use maglev_stack::exit::Exit;
use maglev_stack::{launch, DEFAULT_STACK, STACK_ENV};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct TuneCmd {
    #[arg(long, default_value_t = default_tuned_rig().to_string())]
    pub rig: String,
    /// Stack name (for --clock realtime).
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    #[arg(long, value_enum, default_value = "lockstep")]
    pub clock: crate::tune::Clock,
    /// Print the summary, every stage's outcome and the iterations as
    /// one JSON object instead of the summary (the stages' lines go to
    /// stderr).
    #[arg(long)]
    pub json: bool,
    /// Write that JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json_out: Option<PathBuf>,
    /// Draw the sequence (the push-pull axis: the relay oscillation, the
    /// bias adjustment and the responses before and after tuning).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write the tuned law as a controller file, for `supervisor run
    /// --controller FILE` (or `--gains FILE` on the push-pull axis).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Record every stage in one file: FILE.csv or FILE.mcap.
    #[arg(long)]
    pub record: Option<PathBuf>,
    #[command(flatten)]
    pub flags: TuneFlags,
}

impl TuneCmd {
    pub fn run(self) -> anyhow::Result<()> {
        StackName::new(&self.name)?;
        let opts = crate::tune::TuneOptions {
            rig_arg: self.rig.clone(),
            name: self.name.clone(),
            clock: self.clock,
            json_out: self.json_out.clone(),
            json_stdout: self.json,
            plot: self.plot.clone(),
            bin_dir: launch::default_bin_dir()?,
            record: self.record.clone(),
        };
        let tuned = Tuned {
            opts: &opts,
            out: self.out.as_deref(),
        };
        AnyRig::load(&self.rig)?.tune(&self.rig, &self.flags, tuned)?
    }
}

/// The tuning of a rig of its own type, and its law written to `out`.
struct Tuned<'a> {
    opts: &'a crate::tune::TuneOptions,
    out: Option<&'a std::path::Path>,
}

impl TuningVisitor for Tuned<'_> {
    type Output = anyhow::Result<()>;

    fn visit<R: RigTuning>(self, rig: R, options: &R::TuneOptions) -> anyhow::Result<()> {
        let outcome = crate::tune::run(&rig, options, self.opts)?;
        if let Some(path) = self.out {
            match &outcome.controller_file {
                Some(text) => crate::design_args::write_controller_file(&rig, path, text)?,
                None => tracing::warn!(
                    "the tuning did not succeed: no gains written to {}",
                    path.display()
                ),
            }
        }
        if !outcome.succeeded {
            let why = outcome.failure.as_deref().unwrap_or("a stage failed");
            return Err(Exit::Failed.error(format!(
                "the tuning did not succeed: {why} (see the stages' lines)"
            )));
        }
        Ok(())
    }
}

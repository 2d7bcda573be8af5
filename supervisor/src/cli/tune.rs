//! `supervisor tune`: auto-tune the push-pull rig from a cold start (seed
//! 001): sensor calibration, relay identification, levitation, bias
//! adjustment, PD tuning.

use maglev::rigs::registry::AnyRig;
use maglev_bus::StackName;
use maglev_stack::exit::Exit;
use maglev_stack::{launch, DEFAULT_STACK};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct TuneCmd {
    #[arg(long, default_value = "pushpull")]
    pub rig: String,
    /// Stack name (for --clock realtime).
    #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    #[arg(long, value_enum, default_value = "lockstep")]
    pub clock: crate::tune::Clock,
    /// Damping ratio of the reference model.
    #[arg(long, default_value_t = 0.5, allow_hyphen_values = true)]
    pub zeta: f64,
    /// Natural frequency of the reference model, in units of the identified wn0.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub wn_star: f64,
    /// Print the summary, every stage's outcome and the iterations as
    /// one JSON object instead of the summary (the stages' lines go to
    /// stderr).
    #[arg(long)]
    pub json: bool,
    /// Write that JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json_out: Option<PathBuf>,
    /// Draw the relay oscillation, the bias adjustment and the responses before and after tuning.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write the tuned gains for `supervisor run --rig pushpull --gains FILE`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Record every stage in one file: FILE.csv or FILE.mcap.
    #[arg(long)]
    pub record: Option<PathBuf>,
}

impl TuneCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let TuneCmd {
            rig,
            name,
            clock,
            zeta,
            wn_star,
            json,
            json_out,
            plot,
            out,
            record,
        } = self;
        StackName::new(&name)?;
        let rig_arg = rig.clone();
        let rig = match AnyRig::load(&rig)? {
            AnyRig::PushPull(r) => r,
            other => anyhow::bail!(
                "rig '{rig}' is a {} rig; tuning is for the push-pull axis (--rig pushpull)",
                other.kind().as_str()
            ),
        };
        let opts = crate::tune::TuneOptions {
            rig_arg: rig_arg.clone(),
            name,
            clock,
            targets: maglev::rigs::pushpull::tune::Targets { zeta, wn_star },
            json_out,
            json_stdout: json,
            plot,
            bin_dir: launch::default_bin_dir()?,
            record,
        };
        let report = crate::tune::run(&rig, &opts)?;
        if let Some(path) = out {
            match maglev::rigs::pushpull::Gains::from_report(&rig, &report) {
                Some(g) => {
                    let header = "The push-pull axis's PD law as `supervisor tune --out FILE` found it\n\
                                  (seed 001, Fig. 1): run it with `supervisor run --rig pushpull --controller FILE`.";
                    let method =
                        "auto-tuning of seed 001: sensor calibration, relay feedback, bias \
                                  integrator, initial-value responses (eq. 19)";
                    let text = g.to_controller_file(&rig, method).to_toml(header);
                    crate::design_args::write_controller_file(&*rig, &path, &text)?
                }
                None => tracing::warn!(
                    "the tuning did not succeed: no gains written to {}",
                    path.display()
                ),
            }
        }
        if !report.succeeded {
            return Err(Exit::Failed.error(
                "the tuning did not succeed: a stage failed (see its line); both coils are off",
            ));
        }
        Ok(())
    }
}

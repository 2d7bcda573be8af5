//! `supervisor design`: print the design of a rig from its rig file: Table
//! 2 (seed 000) for the suspension, the model's wn0 for the push-pull axis,
//! K_LSDP (appendix B of seed 002) for the bearing, the tutorial's pole
//! placement for the ball.

use maglev::rigs::registry::{AnyRig, RigVisitor};
use maglev::rigs::{DesignReport, Rig};

#[derive(Debug, clap::Args)]
pub struct DesignCmd {
    #[arg(long, default_value = "suspension")]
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
        let loaded = AnyRig::load(&rig)?;
        let report = match loaded {
            // The bearing's design tools: methods, evaluation, plots.
            AnyRig::Bearing(r) => crate::design_args::run_bearing(&r, &args)?,
            other => other.visit(DesignCommand(&args))?,
        };
        if json {
            maglev_stack::output::println(&serde_json::to_string_pretty(&report.json)?)?;
        } else {
            maglev_stack::output::print(&report.text)?;
        }
        Ok(())
    }
}

/// `supervisor design` of a rig with no design tools of its own: the
/// report its folder gives, and its controller file written to `out`.
struct DesignCommand<'a>(&'a crate::design_args::DesignArgs);

impl RigVisitor for DesignCommand<'_> {
    type Output = anyhow::Result<DesignReport>;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        let file = rig.controller_file()?;
        self.0.refuse_for(R::KIND.as_str(), file.is_some())?;
        let mut report = rig.design_report()?;
        if let (Some(path), Some(text)) = (&self.0.out, file) {
            crate::design_args::write_controller_file(&rig, path, &text)?;
            report.json["out"] = serde_json::json!(path.display().to_string());
            report.text.push_str(&format!(
                "controller file written to {} (run it with `supervisor run --controller {}`)\n",
                path.display(),
                path.display()
            ));
        }
        Ok(report)
    }
}

//! `supervisor doctor`: what this machine offers the real-time loops, and
//! what to change where a run would miss its deadlines here.

use maglev_stack::exit::Exit;
use maglev_stack::machine;

#[derive(Debug, clap::Args)]
pub struct DoctorCmd {
    /// One JSON object: `checks` (name, status, detail, fix) and `ok`.
    #[arg(long)]
    pub json: bool,
}

impl DoctorCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let findings = machine::survey();
        if self.json {
            maglev_stack::output::json(&machine::json(&findings))?;
        } else {
            maglev_stack::output::print(&machine::text(&findings))?;
        }
        let failed: Vec<&str> = findings
            .iter()
            .filter(|f| f.status == machine::Status::Fail)
            .map(|f| f.name)
            .collect();
        if !failed.is_empty() {
            return Err(Exit::Refused.error(format!(
                "this machine cannot give the loops real time: {} (see each check's fix)",
                failed.join(", ")
            )));
        }
        Ok(())
    }
}

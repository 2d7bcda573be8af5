//! `supervisor export`: convert an MCAP recording back to the CSV and
//! events file that `--record FILE.csv` writes for the same run.

use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ExportCmd {
    /// The recording (`--record FILE.mcap`).
    pub mcap: PathBuf,
    /// The CSV to write.
    #[arg(long)]
    pub csv: PathBuf,
    /// The events file to write (default: beside the CSV, as
    /// `--record` puts it: OUT.events.csv).
    #[arg(long)]
    pub events: Option<PathBuf>,
}

impl ExportCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let ExportCmd { mcap, csv, events } = self;
        let events = events.unwrap_or_else(|| maglev_stack::record::events_path(&csv));
        let done = maglev_stack::export::export(&mcap, &csv, &events)?;
        if done.truncated {
            tracing::warn!(
                "{} ends in the middle of a record (its run did not end cleanly): exported \
                 the rows and events of its complete chunks; what came after them is lost",
                mcap.display()
            );
        }
        tracing::info!(
            "{} rows of a {} recording to {}, {} events to {}",
            done.rows,
            done.kind.as_str(),
            csv.display(),
            done.events,
            events.display()
        );
        Ok(())
    }
}

//! `supervisor sweep`: run a rig file over a grid or a seeded random set of
//! values at any of its TOML paths, each case with the sim clock, in
//! parallel, and write one summary row per case (overshoot, settling, peak
//! error, touch-downs, stable or not).

use super::{write_json, write_out};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct SweepCmd {
    /// Built-in rig name or path to a rig file.
    #[arg(long, default_value = maglev::rigs::registry::DEFAULT_RIG)]
    pub rig: String,
    /// PATH=VALUES, repeatable: magnet.mass_kg=1.5,2,2.5 (a list), or
    /// magnet.mass_kg=1.5..2.5x5 (5 points of a range; a range without
    /// xN has 5 in a grid, and is drawn uniformly with --random).
    #[arg(long = "set", required = true)]
    pub set: Vec<String>,
    /// Instead of the grid, this many cases drawn at random (--seed).
    #[arg(long)]
    pub random: Option<usize>,
    /// Seed of --random's draws.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seconds of simulated time per case.
    #[arg(long, default_value_t = 2.0, allow_hyphen_values = true)]
    pub duration: f64,
    /// Gap reference SPEC, as for `run`.
    #[arg(long)]
    pub reference: Option<String>,
    /// Force SPEC, as for `run`.
    #[arg(long)]
    pub force: Option<String>,
    /// The controller file every case runs (as `run --controller`).
    #[arg(long, visible_alias = "gains")]
    pub controller: Option<String>,
    /// Sensor noise seed of every case (default: the rig file's).
    #[arg(long)]
    pub noise_seed: Option<u64>,
    /// Worker threads (default: every core this process may use).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Write the summary as CSV here, or to stdout with `-` (default:
    /// to stdout, unless --json).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Print the summary as one JSON object instead of the CSV.
    #[arg(long)]
    pub json: bool,
    /// Write the summary as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json_out: Option<PathBuf>,
}

impl SweepCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let SweepCmd {
            rig,
            set,
            random,
            seed,
            duration,
            reference,
            force,
            controller,
            noise_seed,
            jobs,
            csv,
            json,
            json_out,
        } = self;
        maglev_bus::install_shutdown_handler()?;
        use crate::sweep;
        let axes = set
            .iter()
            .map(|s| sweep::Axis::parse(s))
            .collect::<anyhow::Result<Vec<_>>>()?;
        if jobs == Some(0) {
            anyhow::bail!("--jobs 0: give at least one worker thread");
        }
        if json && csv.as_deref().is_some_and(|p| p.as_os_str() == "-") {
            anyhow::bail!("--csv - and --json would both print to stdout: give --csv a FILE, or --json-out FILE");
        }
        let args = sweep::SweepArgs {
            rig,
            axes,
            design: match random {
                Some(cases) => sweep::Design::Random { cases, seed },
                None => sweep::Design::Grid,
            },
            duration_s: duration,
            reference,
            force,
            controller,
            seed: noise_seed,
            jobs,
            progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        };
        let summary = sweep::run(&args)?;
        match &csv {
            Some(p) => write_out(p, &summary.csv())?,
            None if !json => maglev_stack::output::print(&summary.csv())?,
            None => {}
        }
        if let Some(p) = &json_out {
            write_json(p, &summary.json())?;
        }
        if json {
            maglev_stack::output::json(&summary.json())?;
        }
        tracing::info!("{}", summary.brief());
        Ok(())
    }
}

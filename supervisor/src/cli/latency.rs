//! `supervisor latency`: measure every loop and hop in real time against
//! the 5 kHz and 500 Hz budgets, then cyclictest and a raw iceoryx2 hop on
//! the same cores.

use super::write_json;
use crate::latency;
use anyhow::Context;
use maglev_bus::{RtMode, Trigger};
use maglev_stack::{launch, DEFAULT_STACK, STACK_ENV};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct LatencyCmd {
    #[arg(long, default_value = maglev::rigs::registry::DEFAULT_RIG)]
    pub rig: String,
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    /// Seconds for the stack, and again for each baseline.
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    pub duration: f64,
    /// Load the measured cores with stress-ng while measuring.
    #[arg(long, value_enum, default_value_t = latency::Load::None)]
    pub load: latency::Load,
    /// The cores to run on: the plant on the first, sensor and controller
    /// on the second (default: the rig file's, else all).
    #[arg(long, allow_hyphen_values = true)]
    pub cores: Option<String>,
    /// How control-proc is woken.
    #[arg(long, value_enum, default_value_t = Trigger::Event)]
    pub trigger: Trigger,
    /// Real-time setup: off, warn (say what failed, go on) or strict (refuse).
    #[arg(long, default_value = "warn")]
    pub rt: RtMode,
    /// SCHED_FIFO priority of the loops and of the baselines (default:
    /// the rig file's, else 80).
    #[arg(long, allow_hyphen_values = true)]
    pub priority: Option<i32>,
    /// Print the report as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the report as one JSON object to FILE.
    #[arg(long, value_name = "FILE")]
    pub json_out: Option<PathBuf>,
    /// Write the distributions in cyclictest's histogram format.
    #[arg(long)]
    pub histogram: Option<PathBuf>,
    /// Draw the distributions (log scale, budgets marked) as a PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// The controller file control-proc runs (as `run --controller`).
    #[arg(long, visible_alias = "gains")]
    pub controller: Option<String>,
    /// A controller of one's own in control-proc's place (as `run
    /// --controller-cmd`).
    #[arg(long, value_name = "COMMAND")]
    pub controller_cmd: Option<String>,
    /// Record the stack's run: FILE.csv or FILE.mcap (with /latency).
    #[arg(long)]
    pub record: Option<PathBuf>,
}

impl LatencyCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let LatencyCmd {
            rig,
            name,
            duration,
            load,
            cores,
            trigger,
            rt,
            priority,
            json,
            json_out,
            histogram,
            plot,
            controller,
            controller_cmd,
            record,
        } = self;
        maglev_bus::install_shutdown_handler()?;
        let args = latency::LatencyArgs {
            rig,
            name,
            duration_s: duration,
            load,
            cores: cores
                .as_deref()
                .map(maglev_stack::placement::parse_cores)
                .transpose()?,
            trigger,
            rt,
            priority,
            bin_dir: launch::default_bin_dir()?,
            controller,
            controller_cmd,
            record,
        };
        let m = latency::measure(&args)?;
        if json {
            maglev_stack::output::json(&m.json())?;
        } else {
            maglev_stack::output::print(&m.table())?;
        }
        if let Some(p) = json_out {
            write_json(&p, &m.json())?;
        }
        if let Some(p) = histogram {
            std::fs::write(&p, latency::histogram_text(&m.series()))
                .with_context(|| format!("cannot write {}", p.display()))?;
        }
        if let Some(p) = plot {
            let budgets: Vec<(&str, f64)> = [
                ("sensor period", m.sensor_period_us),
                ("chopper period", m.chopper_period_us),
            ]
            .into_iter()
            .filter(|(_, us)| us.is_finite())
            .collect();
            crate::plot::latency_plot(
                &p,
                "maglev latency: loops, hops and baselines",
                &m.series(),
                &budgets,
            )?;
        }
        Ok(())
    }
}

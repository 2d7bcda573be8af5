//! `maglev-bench`: what one sensor tick of the stack costs (controller,
//! plant, sensors, one iceoryx2 hop), each as a median with its spread and
//! as a ratio to a baseline measured in the same run. See the crate docs.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;
use maglev_bench::{run, Config};

#[derive(Debug, Parser)]
#[command(
    name = "maglev-bench",
    about = "Per-tick costs of the maglev stack against baselines measured in the same run"
)]
struct Args {
    /// Fewer and shorter batches and fewer round trips (CI smoke runs).
    #[arg(long)]
    quick: bool,
    /// Also write the results as one JSON object to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Rig file or built-in rig name.
    #[arg(long, default_value = "suspension")]
    rig: String,
    /// Batches per compute step (default 31, 7 with --quick).
    #[arg(long)]
    batches: Option<usize>,
    /// Timed round trips per hop benchmark (default 20000, 2000 with --quick).
    #[arg(long)]
    round_trips: Option<usize>,
    /// Only the Hadamard-weighted synthesis and reduction of the bearing,
    /// for alpha 0, 10 and 100, against K_LSDP and against SciPy's (run in
    /// the same run when numpy, scipy and control import).
    #[arg(long)]
    synthesis: bool,
    /// Repetitions per alpha with --synthesis and --design.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Only the bearing's designs against SciPy's, measured in the same
    /// run: K_LSDP, and one Hadamard-weighted design per --alpha.
    #[arg(long)]
    design: bool,
    /// Alphas of the Hadamard designs with --design (default 100).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    alpha: Vec<f64>,
    /// K_LSDP designs timed with --design.
    #[arg(long, default_value_t = 31)]
    lsdp_repeats: usize,
    /// The bench's own iceoryx2 stack (default bench-<pid>); reclaimed
    /// before and removed after the run.
    #[arg(long)]
    name: Option<String>,
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("maglev-bench: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn real_main() -> Result<()> {
    let args = Args::parse();
    if args.design {
        let alphas = if args.alpha.is_empty() {
            vec![100.0]
        } else {
            args.alpha.clone()
        };
        if let Some(a) = alphas.iter().find(|a| !(a.is_finite() && **a >= 0.0)) {
            anyhow::bail!("--alpha {a}: the cross-coupling weight must be finite, 0 or more");
        }
        let (table, v) =
            maglev_bench::design::run(&alphas, args.repeats.max(1), args.lsdp_repeats.max(1))?;
        print!("{table}");
        if let Some(path) = args.json {
            std::fs::write(&path, serde_json::to_string_pretty(&v)? + "\n")
                .with_context(|| format!("writing {}", path.display()))?;
        }
        return Ok(());
    }
    if args.synthesis {
        let (table, v) = maglev_bench::synthesis::run(&[0.0, 10.0, 100.0], args.repeats.max(1))?;
        print!("{table}");
        if let Some(path) = args.json {
            std::fs::write(&path, serde_json::to_string_pretty(&v)? + "\n")
                .with_context(|| format!("writing {}", path.display()))?;
        }
        return Ok(());
    }
    // Ctrl-C / SIGTERM end the run through an error, so the stack is cleaned.
    maglev_bus::install_shutdown_handler()?;
    let stack = args.name.unwrap_or_else(Config::default_stack);
    let mut cfg = if args.quick {
        Config::quick(stack)
    } else {
        Config::full(stack)
    };
    cfg.rig = args.rig;
    if let Some(b) = args.batches {
        cfg.batches = b.max(1);
    }
    if let Some(r) = args.round_trips {
        cfg.round_trips = r.max(1);
    }
    let report = run(&cfg)?;
    print!("{}", report.table());
    if let Some(path) = args.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        std::fs::write(&path, text + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if !report.leftovers.is_empty() {
        anyhow::bail!(
            "the bench stack {} left {:?}",
            report.stack,
            report.leftovers
        );
    }
    Ok(())
}

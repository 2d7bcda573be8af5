//! `maglev-bench --synthesis`: the whole Hadamard-weighted synthesis and
//! reduction of one bearing design, per alpha, and `K_LSDP`, each as a
//! median with its spread, with its SciPy counterpart measured in the same
//! run and the ratio SciPy / Rust (see [`crate::design`]), and as a ratio to
//! the Rust `K_LSDP` design of the same run.

use anyhow::Result;
use serde_json::{json, Value};

use crate::design::{hadamard_figure, lsdp_figures, oracle_available, table};

/// Runs K_LSDP `31` times and each alpha `repeats` times (SciPy likewise,
/// when it imports); returns the table and the JSON.
pub fn run(alphas: &[f64], repeats: usize) -> Result<(String, Value)> {
    let avail = oracle_available();
    let oracle = avail.is_ok();
    let mut figures = lsdp_figures(31, oracle)?;
    let base = figures[0].rust.median_s;
    let mut entries = Vec::new();
    for &alpha in alphas {
        let (f, d, _) = hadamard_figure(alpha, repeats, oracle)?;
        let mut e = f.to_json();
        e["ratio_to_lsdp_design"] = json!(f.rust.median_s / base);
        e["margin_reduced"] = json!(d.margin_reduced);
        entries.push(e);
        figures.push(f);
    }
    let skipped = avail.err();
    let mut text = table(
        "Hadamard synthesis and reduction, Rust against SciPy (same run)",
        &figures,
        skipped.as_deref(),
    );
    for e in &entries {
        text += &format!(
            "  {}: {:.0} × the Rust K_LSDP design\n",
            e["name"].as_str().unwrap_or("?"),
            e["ratio_to_lsdp_design"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let lsdp: Vec<Value> = figures[..2].iter().map(|f| f.to_json()).collect();
    Ok((
        text,
        json!({ "lsdp_design": lsdp, "synthesis": entries, "scipy_skipped": skipped }),
    ))
}

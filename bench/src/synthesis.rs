//! `maglev-bench --synthesis`: the whole Hadamard-weighted synthesis and
//! reduction of one bearing design (issue 7's 30 s budget), per alpha, as
//! a median with its spread, and as a ratio to the K_LSDP design measured
//! in the same run.

use anyhow::Result;
use maglev::bearing::{hadamard_design, k_lsdp, BearingRig};
use serde_json::{json, Value};
use std::time::Instant;

/// Seconds of each repetition, sorted.
fn times(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<Vec<f64>> {
    let mut t = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let start = Instant::now();
        f()?;
        t.push(start.elapsed().as_secs_f64());
    }
    t.sort_by(f64::total_cmp);
    Ok(t)
}

fn median(t: &[f64]) -> f64 {
    let n = t.len();
    if n % 2 == 1 {
        t[n / 2]
    } else {
        (t[n / 2 - 1] + t[n / 2]) / 2.0
    }
}

/// Runs K_LSDP `31` times and each alpha `repeats` times; returns the
/// table and the JSON.
pub fn run(alphas: &[f64], repeats: usize) -> Result<(String, Value)> {
    let rig = BearingRig::built_in()?;
    let base = times(31, || Ok(k_lsdp(&rig).map(|_| ())?))?;
    let base_med = median(&base);
    let mut table = format!(
        "{:<22} {:>10} {:>10} {:>10} {:>12}\n{:<22} {:>10.4} {:>10.4} {:>10.4} {:>12}\n",
        "design (s)",
        "median",
        "min",
        "max",
        "ratio",
        "lsdp_design (base)",
        base_med,
        base[0],
        base[base.len() - 1],
        "1"
    );
    let mut entries = vec![json!({
        "name": "lsdp_design", "median_s": base_med, "min_s": base[0],
        "max_s": base[base.len() - 1], "repeats": base.len(),
    })];
    for &alpha in alphas {
        let mut margin = f64::NAN;
        let t = times(repeats, || {
            let d = hadamard_design(alpha, 24)?;
            margin = d.margin_reduced;
            Ok(())
        })?;
        let med = median(&t);
        let name = format!("hadamard_alpha_{alpha}");
        table += &format!(
            "{:<22} {:>10.2} {:>10.2} {:>10.2} {:>12.0}\n",
            name,
            med,
            t[0],
            t[t.len() - 1],
            med / base_med
        );
        entries.push(json!({
            "name": name, "median_s": med, "min_s": t[0], "max_s": t[t.len() - 1],
            "repeats": t.len(), "baseline": "lsdp_design", "ratio_to_baseline": med / base_med,
            "margin_reduced": margin,
        }));
    }
    Ok((table, json!({ "synthesis": entries })))
}

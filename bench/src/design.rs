//! `maglev-bench --design`: the bearing's designs in Rust against the same
//! designs in SciPy (LAPACK) and python-control, both measured in the same
//! run: `K_LSDP` (appendix B) and one Hadamard-weighted design per α. Each
//! figure is a median with its spread (minimum and maximum of the repeats),
//! and the ratio SciPy / Rust (how many times faster the Rust design is).
//!
//! The SciPy side is `oracles/timing/design_timing.py`, run with `python3`
//! when numpy, scipy and control import; otherwise the report says it was
//! skipped and why. The Hadamard oracle solves the Riccati equations at the
//! γ values the Rust γ-iteration solved, then the same central controller,
//! truncations and margin grid: the same formulation, step for step.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use maglev::rigs::bearing::{hadamard_design, k_lsdp, BearingRig, HadamardDesign};
use serde_json::{json, Value};

/// Median, minimum and maximum of a set of durations, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub median_s: f64,
    pub min_s: f64,
    pub max_s: f64,
    pub repeats: usize,
}

impl Spread {
    /// Errors on an empty or non-finite set.
    pub fn of(mut t: Vec<f64>) -> Result<Spread> {
        if t.is_empty() || t.iter().any(|v| !v.is_finite()) {
            bail!("no usable timings");
        }
        t.sort_by(f64::total_cmp);
        let n = t.len();
        let median_s = if n % 2 == 1 {
            t[n / 2]
        } else {
            0.5 * (t[n / 2 - 1] + t[n / 2])
        };
        Ok(Spread {
            median_s,
            min_s: t[0],
            max_s: t[n - 1],
            repeats: n,
        })
    }

    fn from_json(v: &Value) -> Option<Spread> {
        Some(Spread {
            median_s: v["median_s"].as_f64()?,
            min_s: v["min_s"].as_f64()?,
            max_s: v["max_s"].as_f64()?,
            repeats: v["repeats"].as_u64()? as usize,
        })
    }

    pub fn to_json(self) -> Value {
        json!({
            "median_s": self.median_s, "min_s": self.min_s,
            "max_s": self.max_s, "repeats": self.repeats,
        })
    }
}

/// Times `f` `repeats` times.
pub fn time_repeats(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<Spread> {
    let mut t = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        f()?;
        t.push(start.elapsed().as_secs_f64());
    }
    Spread::of(t)
}

/// The SciPy oracle script, found from this crate's folder.
fn oracle_script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../oracles/timing/design_timing.py")
}

/// `Ok(())` when the oracle can run, else why not.
pub fn oracle_available() -> std::result::Result<(), String> {
    let script = oracle_script();
    if !script.is_file() {
        return Err(format!("{} not found", script.display()));
    }
    match Command::new("python3")
        .args(["-c", "import numpy, scipy, control"])
        .output()
    {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(format!(
            "numpy, scipy or control does not import ({})",
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("no message")
        )),
        Err(e) => Err(format!("python3 cannot be run: {e}")),
    }
}

/// Runs the oracle with `args` and parses its JSON.
pub fn run_oracle(args: &[String]) -> Result<Value> {
    let out = Command::new("python3")
        .arg(oracle_script())
        .args(args)
        .output()
        .context("running python3 oracles/timing/design_timing.py")?;
    if !out.status.success() {
        bail!(
            "the SciPy oracle failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    serde_json::from_slice(&out.stdout).context("the SciPy oracle's output is not JSON")
}

/// One figure: Rust, and SciPy's counterpart if measured.
#[derive(Debug, Clone)]
pub struct Figure {
    pub name: String,
    pub rust: Spread,
    pub scipy: Option<Spread>,
    /// What the SciPy figure covers.
    pub scipy_covers: &'static str,
}

impl Figure {
    /// SciPy median / Rust median.
    pub fn speedup(&self) -> Option<f64> {
        self.scipy.map(|s| s.median_s / self.rust.median_s)
    }

    pub fn to_json(&self) -> Value {
        json!({
            "name": self.name,
            "rust": self.rust.to_json(),
            "scipy": self.scipy.map(Spread::to_json),
            "scipy_covers": self.scipy_covers,
            "baseline": "scipy",
            "ratio_scipy_to_rust": self.speedup(),
        })
    }
}

fn fmt_s(v: f64) -> String {
    if v < 0.1 {
        format!("{:.2} ms", v * 1e3)
    } else {
        format!("{v:.3} s")
    }
}

fn spread_text(s: &Spread) -> String {
    format!(
        "{} [{} – {}] ×{}",
        fmt_s(s.median_s),
        fmt_s(s.min_s),
        fmt_s(s.max_s),
        s.repeats
    )
}

/// The figures as a table.
pub fn table(title: &str, figures: &[Figure], skipped: Option<&str>) -> String {
    let mut s = format!(
        "{title}\n{:<26} {:<38} {:<38} {:>8}\n",
        "design", "Rust median [min – max]", "SciPy median [min – max]", "SciPy/Rust"
    );
    for f in figures {
        s += &format!(
            "{:<26} {:<38} {:<38} {:>8}\n",
            f.name,
            spread_text(&f.rust),
            f.scipy
                .as_ref()
                .map_or_else(|| "skipped".to_string(), spread_text),
            f.speedup()
                .map_or_else(|| "-".to_string(), |r| format!("{r:.1}")),
        );
    }
    for f in figures.iter().filter(|f| f.scipy.is_some()) {
        s += &format!("  {}: SciPy {}\n", f.name, f.scipy_covers);
    }
    if let Some(why) = skipped {
        s += &format!("SciPy oracle skipped: {why}\n");
    }
    s
}

/// `K_LSDP` in Rust (`repeats` designs) and in SciPy: the figures.
pub fn lsdp_figures(repeats: usize, oracle: bool) -> Result<Vec<Figure>> {
    let rig = BearingRig::built_in()?;
    // One design untimed: page faults and caches belong to no design.
    k_lsdp(&rig).map_err(|e| anyhow!("K_LSDP design: {e}"))?;
    let rust = time_repeats(repeats, || {
        k_lsdp(&rig).map_err(|e| anyhow!("K_LSDP design: {e}"))?;
        Ok(())
    })?;
    let (formulas, with_margins) = if oracle {
        let v = run_oracle(&["lsdp".into(), repeats.to_string()])?;
        (
            Spread::from_json(&v["lsdp"]["formulas"]),
            Spread::from_json(&v["lsdp"]["with_margins"]),
        )
    } else {
        (None, None)
    };
    Ok(vec![
        Figure {
            name: "k_lsdp".into(),
            rust,
            scipy: with_margins,
            scipy_covers: "K_LSDP with both channel margins (control.linfnorm, SLICOT AB13DD), \
                           as the Rust design",
        },
        Figure {
            name: "k_lsdp_vs_formulas".into(),
            rust,
            scipy: formulas,
            scipy_covers: "the two Riccati pairs and the controller formulas only (no margins)",
        },
    ])
}

/// One Hadamard design per repeat in Rust, then the SciPy oracle on the same
/// equations; returns the figure and the last Rust design.
pub fn hadamard_figure(
    alpha: f64,
    repeats: usize,
    oracle: bool,
) -> Result<(Figure, HadamardDesign, Option<Value>)> {
    let mut last = None;
    let rust = time_repeats(repeats, || {
        last = Some(
            hadamard_design(alpha, 24).map_err(|e| anyhow!("Hadamard design α = {alpha}: {e}"))?,
        );
        Ok(())
    })?;
    let d = last.ok_or_else(|| anyhow!("no Hadamard design ran"))?;
    let py = if oracle {
        let gammas: Vec<String> = d
            .gammas_solved
            .iter()
            .map(|g| format!("{g:.17e}"))
            .collect();
        Some(run_oracle(&[
            "hadamard".into(),
            alpha.to_string(),
            repeats.to_string(),
            gammas.join(","),
            format!("{:.17e}", d.gamma),
            d.q_numerical_order.to_string(),
            d.reduced_order.to_string(),
        ])?)
    } else {
        None
    };
    let scipy = py
        .as_ref()
        .and_then(|v| Spread::from_json(&v["hadamard"]["total"]));
    Ok((
        Figure {
            name: format!("hadamard_alpha_{alpha}"),
            rust,
            scipy,
            scipy_covers: "the same formulation: setup, the Riccati equations at the Rust \
                           iteration's γ values, central q, both truncations, the margin grid",
        },
        d,
        py,
    ))
}

/// The steps of a Rust design, s (one run).
fn steps_json(d: &HadamardDesign) -> Value {
    let t = &d.timings;
    json!({
        "setup": t.setup, "regularity": t.regularity, "gamma_iteration": t.gamma_iteration,
        "central": t.central, "margin_full": t.margin_full, "reduction": t.reduction,
        "analysis": t.analysis, "total": t.total,
    })
}

/// `--design`: `K_LSDP` (`lsdp_repeats` designs) and one Hadamard design
/// per α (`repeats` each), with SciPy's in the same run.
pub fn run(alphas: &[f64], repeats: usize, lsdp_repeats: usize) -> Result<(String, Value)> {
    let avail = oracle_available();
    let oracle = avail.is_ok();
    let mut figures = lsdp_figures(lsdp_repeats, oracle)?;
    let mut details = Vec::new();
    for &alpha in alphas {
        let (f, d, py) = hadamard_figure(alpha, repeats, oracle)?;
        details.push(json!({
            "name": f.name,
            "gamma_opt": d.gamma_opt,
            "riccati_equations": d.gamma_evaluations,
            "margin_full": d.margin_full,
            "margin_reduced": d.margin_reduced,
            "rust_steps_s": steps_json(&d),
            "scipy": py.map(|v| v["hadamard"].clone()),
        }));
        figures.push(f);
    }
    let skipped = avail.err();
    let mut text = table(
        "bearing designs, Rust against SciPy (same run)",
        &figures,
        skipped.as_deref(),
    );
    for d in &details {
        let r = &d["rust_steps_s"];
        text += &format!(
            "  {}: {} Riccati equations; Rust steps: γ-iteration {}, regularity {}, central {}, \
             reduction {}, margin {}\n",
            d["name"].as_str().unwrap_or("?"),
            d["riccati_equations"],
            fmt_s(r["gamma_iteration"].as_f64().unwrap_or(f64::NAN)),
            fmt_s(r["regularity"].as_f64().unwrap_or(f64::NAN)),
            fmt_s(r["central"].as_f64().unwrap_or(f64::NAN)),
            fmt_s(r["reduction"].as_f64().unwrap_or(f64::NAN)),
            fmt_s(r["margin_full"].as_f64().unwrap_or(f64::NAN)),
        );
        // Indexing a Value, not a Map: a key the oracle left out is null.
        if d["scipy"].is_object() {
            let m = |k: &str| d["scipy"][k]["median_s"].as_f64().unwrap_or(f64::NAN);
            text += &format!(
                "  {}: SciPy steps (median): γ-iteration {}, central {}, reduction {}, margin {}\n",
                d["name"].as_str().unwrap_or("?"),
                fmt_s(m("gamma_iteration")),
                fmt_s(m("central")),
                fmt_s(m("reduction")),
                fmt_s(m("margin_full")),
            );
        }
    }
    let v = json!({
        "design": figures.iter().map(Figure::to_json).collect::<Vec<_>>(),
        "hadamard_details": details,
        "scipy_skipped": skipped,
    });
    Ok((text, v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_of_known_samples() {
        let s = Spread::of(vec![3.0, 1.0, 2.0, 10.0]).unwrap();
        assert_eq!(
            (s.median_s, s.min_s, s.max_s, s.repeats),
            (2.5, 1.0, 10.0, 4)
        );
        assert!(Spread::of(vec![]).is_err());
        assert!(Spread::of(vec![1.0, f64::NAN]).is_err());
    }

    #[test]
    fn figure_ratio_is_scipy_over_rust() {
        let r = Spread::of(vec![0.5]).unwrap();
        let f = Figure {
            name: "x".into(),
            rust: r,
            scipy: Some(Spread::of(vec![2.0]).unwrap()),
            scipy_covers: "",
        };
        assert_eq!(f.speedup(), Some(4.0));
        let t = table("t", &[f], Some("no python"));
        assert!(t.contains("4.0") && t.contains("SciPy oracle skipped: no python"));
    }
}

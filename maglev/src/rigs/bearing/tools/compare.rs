//! `supervisor design --rig bearing --compare`: `K_LSDP` and the
//! Hadamard-weighted designs for α = 0, 10, 100 side by side (thesis
//! Tables 4.2 and chapter 5), each evaluated as
//! [`super::lsdp::evaluate`] evaluates any bearing controller.

use super::hadamard::{self, DESIGN_SPIN_RPM};
use super::lsdp::{self, PlotInputs};
use crate::rigs::bearing::BearingRig;
use crate::rigs::{Design, DesignProgress, DesignReport};
use anyhow::Result;
use serde_json::{json, Value};

/// The thesis's cross-coupling weights.
pub const ALPHAS: [f64; 3] = [0.0, 10.0, 100.0];

/// Designs `K_LSDP` and the three Hadamard designs (`K_h` reduced to
/// `order`), evaluates them all on the plant at 10000 rpm (the Hadamard
/// design spin, where every margin in the table is then taken), and their
/// figure if `figure`; the report's JSON has `designs`, one report each,
/// and its text is the table.
pub fn run(
    rig: &BearingRig,
    order: usize,
    figure: bool,
    progress: &mut dyn DesignProgress,
) -> Result<Design> {
    hadamard::check(0.0, order)?;
    let spin = DESIGN_SPIN_RPM;
    let count = ALPHAS.len() + 1;
    progress.step(&format!("design 1 of {count}: K_LSDP"));
    let mut designs = vec![lsdp::design(rig, spin, progress)?];
    for (i, alpha) in ALPHAS.into_iter().enumerate() {
        progress.step(&format!(
            "design {} of {count}: the Hadamard-weighted controller, alpha = {alpha} (a few seconds)",
            i + 2
        ));
        designs.push(hadamard::design(rig, alpha, order, spin, progress)?);
    }
    let json = json!({
        "rig": rig.rig.name,
        "spin_rpm": spin,
        "designs": designs.iter().map(|d| d.json.clone()).collect::<Vec<_>>(),
    });
    let figure = match figure {
        true => {
            progress.message("the curves of the plot");
            let inputs: Vec<&PlotInputs> = designs.iter().map(|d| &d.plot).collect();
            Some(lsdp::figure_of(rig, spin, &inputs)?)
        }
        false => None,
    };
    let labels: Vec<String> = designs.iter().map(|d| d.plot.label.clone()).collect();
    let text = table(&json, &labels);
    Ok(Design {
        report: DesignReport { json, text },
        controller_file: None,
        figure,
    })
}

/// The margin a report gives for its controller as run: (B.9) for
/// `K_LSDP`, (2.28) of the reduced `K_h` for a Hadamard design.
fn margin(d: &Value) -> f64 {
    d["margin_reduced"]
        .as_f64()
        .or_else(|| d["margin"].as_f64())
        .unwrap_or(f64::NAN)
}

/// One row per design, one column per quantity.
pub fn table(v: &Value, labels: &[String]) -> String {
    let f = |x: &Value| x.as_f64().unwrap_or(f64::NAN);
    let designs = v["designs"].as_array().cloned().unwrap_or_default();
    let mut s = format!(
        "rig {}: the bearing controllers compared, plant at {} rpm\n\
         {:<13} {:>5} {:>7} | {:>6} {:>6} {:>6} {:>6} | {:>8} {:>8} | {:>8} {:>8} | {:>8}\n\
         {:<13} {:>5} {:>7} | {:>27} | {:>17} | {:>17} | {:>8}\n",
        v["rig"].as_str().unwrap_or("?"),
        f(&v["spin_rpm"]),
        "design",
        "order",
        "margin",
        "RGA 1",
        "10",
        "100 Hz",
        "peak",
        "vert",
        "horiz",
        "vert",
        "horiz",
        "|S| peak",
        "",
        "",
        "",
        "",
        "10000 rpm (µm)",
        "20000 rpm (µm)",
        "zone",
    );
    for (d, label) in designs.iter().zip(labels) {
        let r = &d["rga_number"];
        let mut dist = String::new();
        for rpm in lsdp::DISTURBANCE_SPINS_RPM {
            let entry = d["disturbance"]
                .as_array()
                .and_then(|a| a.iter().find(|e| f(&e["spin_rpm"]) == rpm));
            match entry {
                Some(e) if e["unstable"].as_bool() != Some(true) => dist.push_str(&format!(
                    " | {:>8.2} {:>8.3}",
                    f(&e["vertical_peak_m"]) * 1e6,
                    f(&e["horizontal_peak_m"]) * 1e6
                )),
                _ => dist.push_str(&format!(" | {:>17}", "UNSTABLE")),
            }
        }
        let worst = d["sensitivity_peaks"].as_array().and_then(|p| {
            p.iter()
                .max_by(|a, b| f(&a["peak"]).total_cmp(&f(&b["peak"])))
                .map(|p| format!("{:.2} {}", f(&p["peak"]), p["zone"].as_str().unwrap_or("?")))
        });
        s.push_str(&format!(
            "{:<13} {:>5} {:>7.4} | {:>6.3} {:>6.3} {:>6.3} {:>6.3}{} | {:>8}\n",
            label,
            d["controller_order"]
                .as_u64()
                .map_or_else(|| "?".to_string(), |n| n.to_string()),
            margin(d),
            f(&r["at_1hz"]),
            f(&r["at_10hz"]),
            f(&r["at_100hz"]),
            f(&r["peak"]),
            dist,
            worst.unwrap_or_else(|| "UNSTABLE".to_string()),
        ));
    }
    s.push_str(
        "margin: (B.9) for K_LSDP, (2.28) of the reduced K_h for the Hadamard designs, both on \
         the 10000 rpm plant.\nRGA number of (I - P K)^-1 P; disturbance: peak gap deviation, \
         the larger of the two ends, for a 100 N step at the left end (linear loop).\n",
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_has_a_row_per_design_and_names_an_unstable_spin() {
        let v = json!({
            "rig": "r",
            "spin_rpm": 10000.0,
            "designs": [
                {
                    "controller_order": 36, "margin": 0.14,
                    "rga_number": {"at_1hz": 0.1, "at_10hz": 0.2, "at_100hz": 0.3, "peak": 0.4},
                    "disturbance": [
                        {"spin_rpm": 10000.0, "vertical_peak_m": 4e-4, "horizontal_peak_m": 2e-5},
                        {"spin_rpm": 20000.0, "unstable": true}
                    ],
                    "sensitivity_peaks": [{"peak": 2.0, "zone": "A"}, {"peak": 3.5, "zone": "B"}]
                },
                {
                    "controller_order": 36, "margin_reduced": 0.13, "margin": 0.5,
                    "rga_number": null, "disturbance": [], "sensitivity_peaks": null
                }
            ]
        });
        let t = table(&v, &["K_LSDP".into(), "alpha = 100".into()]);
        let rows: Vec<&str> = t.lines().collect();
        assert!(
            rows[3].starts_with("K_LSDP") && rows[4].starts_with("alpha = 100"),
            "{t}"
        );
        assert!(
            rows[3].contains("400.00") && rows[3].contains("20.000"),
            "{t}"
        );
        assert!(
            rows[3].contains("UNSTABLE") && rows[3].contains("3.50 B"),
            "{t}"
        );
        // A Hadamard row's margin is its reduced K_h's (2.28).
        assert!(rows[4].contains("0.1300"), "{t}");
        assert_eq!(margin(&v["designs"][0]), 0.14);
    }
}

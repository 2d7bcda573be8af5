//! The figure of `supervisor design --rig bearing --plot FILE.png`, in four
//! cells: the controllers' singular values (thesis Figs. 4.3–4.5), the RGA
//! number of the disturbance-to-gap map (Figs. 5.9–5.12), and the response
//! to a 100 N step at the left bearing end at two spins.
//!
//! The horizontal gap moves ten times or more less than the vertical one
//! after that step, so each response panel is split: vertical above,
//! horizontal below, each scaled to its own data, so that the horizontal
//! responses of different designs can be told apart.

use crate::figure::{colour, Cell, Corner, Figure, Line, Panel};
use anyhow::{bail, Result};

/// The PNG's size in pixels.
pub const WIDTH: u32 = 1500;
pub const HEIGHT: u32 = 1000;

/// Singular values over frequency: (frequency Hz, singular values descending).
pub type SigmaCurve = Vec<(f64, Vec<f64>)>;

/// The linear response to the 100 N step at the left bearing end at one spin.
pub struct DisturbanceTrace {
    pub spin_rpm: f64,
    pub t_s: Vec<f64>,
    /// Gap deviations g_l1, g_r1 (vertical, left/right end), g_l3, g_r3 (horizontal), metres.
    pub gaps_m: Vec<[f64; 4]>,
}

/// One controller design to draw.
pub struct DesignPlot {
    /// e.g. "K_LSDP", "alpha = 10".
    pub label: String,
    /// Singular values of the controller as designed (full order), e.g. K_h of order ~600.
    pub sigma_full: SigmaCurve,
    /// Singular values of the reduced controller, if the design was reduced.
    pub sigma_reduced: Option<SigmaCurve>,
    /// RGA number of the disturbance-to-gap map over frequency: (Hz, value).
    pub rga: Vec<(f64, f64)>,
    /// Responses at each spin evaluated (10000 and 20000 rpm).
    pub disturbance: Vec<DisturbanceTrace>,
}

/// Indices into [`DisturbanceTrace::gaps_m`] of the gaps drawn.
const G_L1: usize = 0;
const G_L3: usize = 2;

/// The figure of `designs` (one or several, e.g. K_LSDP and three alpha
/// designs), refusing a number that cannot be drawn.
pub fn figure(designs: &[DesignPlot]) -> Result<Figure> {
    if designs.is_empty() {
        bail!("no controller designs to draw: give at least one");
    }
    for d in designs {
        check(d)?;
    }
    let sigma = Panel::new(
        "singular values of K_inf, K_h (shaped plant)",
        "frequency (Hz)",
        "σ",
    )
    .log_x()
    .log_y()
    .legend(Corner::LowerLeft)
    .lines(sigma_lines(designs));
    let rga: Vec<Line> = designs
        .iter()
        .enumerate()
        .map(|(i, d)| Line::new(&d.label, d.rga.clone(), colour(i)))
        .collect();
    let rga = Panel::new(
        "RGA number of (I - P K)⁻¹ P",
        "frequency (Hz)",
        "RGA number",
    )
    .log_x()
    .legend(Corner::UpperRight)
    .lines(rga);
    let mut cells = vec![Cell::Panel(sigma), Cell::Panel(rga)];
    let spins = spins(designs);
    for i in 0..2 {
        cells.push(match spins.get(i) {
            Some(&rpm) => Cell::Stacked(disturbance_panels(designs, rpm)),
            None if spins.is_empty() => {
                Cell::Note("100 N at the left end: no responses to draw".into())
            }
            None => Cell::Note("100 N at the left end: no response at another spin".into()),
        });
    }
    Ok(Figure {
        width: WIDTH,
        height: HEIGHT,
        columns: 2,
        cells,
    })
}

/// Refuses a design with a number that cannot be drawn, naming where it is.
fn check(d: &DesignPlot) -> Result<()> {
    let finite = |v: f64, what: &dyn Fn() -> String| -> Result<()> {
        if !v.is_finite() {
            bail!(
                "design '{}': {} is {v}, not a finite number",
                d.label,
                what()
            );
        }
        Ok(())
    };
    let sigmas = [
        ("full-order", Some(&d.sigma_full)),
        ("reduced", d.sigma_reduced.as_ref()),
    ];
    for (kind, curve) in sigmas {
        for (hz, values) in curve.into_iter().flatten() {
            finite(*hz, &|| {
                format!("a frequency of the {kind} singular values")
            })?;
            for v in values {
                finite(*v, &|| format!("a {kind} singular value at {hz} Hz"))?;
            }
        }
    }
    for (hz, v) in &d.rga {
        finite(*hz, &|| "a frequency of the RGA number".to_string())?;
        finite(*v, &|| format!("the RGA number at {hz} Hz"))?;
    }
    for trace in &d.disturbance {
        let rpm = trace.spin_rpm;
        finite(rpm, &|| "the spin of a disturbance response".to_string())?;
        if trace.t_s.len() != trace.gaps_m.len() {
            bail!(
                "design '{}': the disturbance response at {rpm} rpm has {} times but {} gap rows",
                d.label,
                trace.t_s.len(),
                trace.gaps_m.len()
            );
        }
        for (t, gaps) in trace.t_s.iter().zip(&trace.gaps_m) {
            finite(*t, &|| format!("a time of the response at {rpm} rpm"))?;
            for g in gaps {
                finite(*g, &|| {
                    format!("a gap at {t} s of the response at {rpm} rpm")
                })?;
            }
        }
    }
    Ok(())
}

/// Each design's singular values, the full order solid and the reduced
/// dashed in a lighter shade (drawn on top, so that where the two agree
/// both still show); one legend entry per design and kind.
fn sigma_lines(designs: &[DesignPlot]) -> Vec<Line> {
    let mut lines = Vec::new();
    for reduced in [false, true] {
        for (i, d) in designs.iter().enumerate() {
            let (curve, c, kind) = if reduced {
                let Some(curve) = &d.sigma_reduced else {
                    continue;
                };
                (curve, colour(i).lighter(), "reduced")
            } else {
                (&d.sigma_full, colour(i), "full")
            };
            let count = curve.iter().map(|(_, s)| s.len()).max().unwrap_or(0);
            for k in 0..count {
                // The k-th largest singular value over frequency.
                let points = curve
                    .iter()
                    .filter_map(|(hz, s)| s.get(k).map(|v| (*hz, *v)))
                    .collect();
                let line = if k == 0 {
                    Line::new(format!("{} {kind}", d.label), points, c)
                } else {
                    Line::unlabelled(points, c)
                };
                lines.push(if reduced { line.dashed() } else { line });
            }
        }
    }
    lines
}

/// The spins of the disturbance responses, in the order they first appear.
fn spins(designs: &[DesignPlot]) -> Vec<f64> {
    let mut spins = Vec::new();
    for trace in designs.iter().flat_map(|d| &d.disturbance) {
        if !spins.contains(&trace.spin_rpm) {
            spins.push(trace.spin_rpm);
        }
    }
    // Slowest first, whichever design has a response at which spin.
    spins.sort_by(f64::total_cmp);
    spins
}

/// The responses at `rpm`: g_l1 of each design above, g_l3 below.
fn disturbance_panels(designs: &[DesignPlot], rpm: f64) -> Vec<Panel> {
    let gaps = [(G_L1, "vertical", "g_l1"), (G_L3, "horizontal", "g_l3")];
    gaps.into_iter()
        .map(|(gap, direction, name)| {
            let lines: Vec<Line> = designs
                .iter()
                .enumerate()
                .filter_map(|(i, d)| {
                    let trace = d.disturbance.iter().find(|t| t.spin_rpm == rpm)?;
                    let points = trace
                        .t_s
                        .iter()
                        .zip(&trace.gaps_m)
                        .map(|(t, g)| (t * 1e3, g[gap] * 1e6))
                        .collect();
                    Some(Line::new(
                        format!("{} {direction}", d.label),
                        points,
                        colour(i),
                    ))
                })
                .collect();
            let title = format!("100 N at the left end, {rpm:.0} rpm: {direction} gap {name}");
            Panel::new(title, "t (ms)", format!("{name} (µm)"))
                .legend(Corner::UpperRight)
                .lines(lines)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// Made-up curves of roughly the right shape: `gain` scales the
    /// singular values, `damping` the responses; the horizontal gap moves
    /// about 20 times less than the vertical one.
    fn design(label: &str, gain: f64, damping: f64, reduced: bool) -> DesignPlot {
        let hz: Vec<f64> = (0..200)
            .map(|k| 0.1 * 10f64.powf(k as f64 / 50.0))
            .collect();
        let sigma = |scale: f64| -> SigmaCurve {
            hz.iter()
                .map(|&f| {
                    let lead = gain * (1.0 + f / 30.0) / (1.0 + (f / 300.0).powi(2));
                    (
                        f,
                        vec![lead * scale, lead * 0.3 * scale, gain * 0.05 / (1.0 + f)],
                    )
                })
                .collect()
        };
        let t_s: Vec<f64> = (0..400).map(|k| k as f64 * 1e-4).collect();
        let trace = |spin_rpm: f64| DisturbanceTrace {
            spin_rpm,
            t_s: t_s.clone(),
            gaps_m: t_s
                .iter()
                .map(|&t| {
                    let v = 20e-6 * (-damping * t).exp() * (TAU * 50.0 * t).sin();
                    let h = 1e-6 * spin_rpm / 1e4 * (-damping * t).exp() * (TAU * 30.0 * t).sin();
                    [v, 0.8 * v, h, 0.5 * h]
                })
                .collect(),
        };
        DesignPlot {
            label: label.to_string(),
            sigma_full: sigma(1.0),
            sigma_reduced: reduced.then(|| sigma(1.1)),
            rga: hz
                .iter()
                .map(|&f| (f, 1.0 + gain / 1e4 / (1.0 + f)))
                .collect(),
            disturbance: vec![trace(10_000.0), trace(20_000.0)],
        }
    }

    #[test]
    fn four_cells_sigma_rga_and_a_response_per_spin() {
        let designs = [
            design("K_LSDP", 2e4, 150.0, false),
            design("alpha = 10", 5e4, 300.0, true),
        ];
        let f = figure(&designs).unwrap();
        assert_eq!(
            (f.width, f.height, f.columns, f.rows()),
            (WIDTH, HEIGHT, 2, 2)
        );
        let Cell::Panel(sigma) = &f.cells[0] else {
            panic!("{:?}", f.cells[0]);
        };
        // Three singular values each, full for both and reduced for one,
        // one legend entry per design and kind, the reduced dashed.
        assert_eq!(sigma.lines.len(), 9);
        let labels: Vec<_> = sigma.lines.iter().filter_map(|l| l.label.clone()).collect();
        assert_eq!(
            labels,
            ["K_LSDP full", "alpha = 10 full", "alpha = 10 reduced"]
        );
        assert!(sigma.lines[6..].iter().all(|l| l.dashed));
        assert_eq!(sigma.lines[6].colour, colour(1).lighter());
        assert!(sigma.x_log && sigma.y_log);
        // The slower spin first, the vertical gap above the horizontal, in µm.
        for (cell, rpm) in f.cells[2..].iter().zip(["10000", "20000"]) {
            let Cell::Stacked(halves) = cell else {
                panic!("{cell:?}");
            };
            assert!(halves[0].title.contains(rpm) && halves[0].title.contains("g_l1"));
            assert!(halves[1].title.contains("g_l3"));
            assert_eq!(halves[0].lines.len(), 2);
        }
        let Cell::Stacked(halves) = &f.cells[2] else {
            unreachable!()
        };
        let (t, g) = (
            designs[0].disturbance[0].t_s[5],
            designs[0].disturbance[0].gaps_m[5][G_L1],
        );
        assert_eq!(halves[0].lines[0].points[5], (t * 1e3, g * 1e6));
        // One design without responses: still a figure, saying so.
        let mut lone = design("K_LSDP", 2e4, 150.0, true);
        lone.disturbance.clear();
        let f = figure(&[lone]).unwrap();
        assert!(matches!(&f.cells[2], Cell::Note(n) if n.contains("no responses")));
    }

    #[test]
    fn refuses_what_it_cannot_draw() {
        let e = figure(&[]).unwrap_err().to_string();
        assert!(e.contains("no controller designs"), "{e}");

        let mut d = design("alpha = 100", 2e4, 150.0, true);
        d.disturbance[1].gaps_m[7][G_L3] = f64::NAN;
        let e = figure(&[d]).unwrap_err().to_string();
        assert!(e.contains("alpha = 100") && e.contains("20000 rpm"), "{e}");
        assert!(e.contains("NaN"), "{e}");

        let mut d = design("K_LSDP", 2e4, 150.0, true);
        d.rga[3].1 = f64::INFINITY;
        let e = figure(&[d]).unwrap_err().to_string();
        assert!(e.contains("RGA number"), "{e}");
    }
}

//! Latency plots for the design report: the complementary cumulative
//! distribution ("fraction of samples slower than x") of one or more
//! [`LatencyHistogram`]s on log-log axes, with the loop budgets drawn as
//! vertical dashed lines. A tail that matters (1 in 10⁵ late) is as visible
//! on such a plot as the bulk, which a linear histogram hides.
//!
//! Drawn with `plotters` into a PNG. The text uses DejaVu Sans embedded
//! from the `dejavu` crate through plotters' `ab_glyph` font backend, so the
//! plot needs no system fonts or fontconfig: it renders the same on a fresh
//! CI machine.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{anyhow, Context};
use maglev_bus::stats::{LatencyHistogram, HIST_BUCKETS};
use plotters::prelude::*;

/// The PNG's size in pixels.
pub const WIDTH: u32 = 1200;
pub const HEIGHT: u32 = 700;

/// The font family name the plot's text uses (registered from the embedded
/// DejaVu Sans).
const FONT: &str = "sans-serif";

/// Colours of the series, in order (the Tableau 10 palette: distinct for
/// most colour vision, and legible on white).
const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Registers the embedded fonts with plotters, once per process.
pub(crate) fn register_fonts() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            for (style, bytes) in [
                (FontStyle::Normal, dejavu::sans::regular()),
                (FontStyle::Bold, dejavu::sans::bold()),
            ] {
                plotters::style::register_font(FONT, style, bytes).map_err(|_| {
                    format!(
                        "the embedded DejaVu Sans ({}) is not a valid font",
                        style.as_str()
                    )
                })?;
            }
            Ok(())
        })
        .clone()
        .map_err(|e| anyhow!(e))
}

/// The complementary cumulative distribution of `h` as a polyline of
/// (latency µs, fraction of samples ≥ that latency), clamped on the left to
/// `x_lo` µs. Empty for an empty histogram.
///
/// It starts at (min, 1), has a point at each bucket's upper edge (the
/// fraction of samples at or above that edge is exact there), and ends at
/// (max, 1/count): the slowest sample. Overflowed samples (≥ 10 ms, in no
/// bucket) make the tail from the 10 ms edge to the exact max.
fn ccdf_points(h: &LatencyHistogram, x_lo: f64) -> Vec<(f64, f64)> {
    if h.count == 0 {
        return Vec::new();
    }
    let n = h.count as f64;
    let min_us = (h.min_ns as f64 / 1000.0).max(x_lo);
    let max_us = (h.max_ns as f64 / 1000.0).max(min_us);
    let last = (max_us, 1.0 / n);
    let mut points = vec![(min_us, 1.0)];
    // Samples at or above the current bucket edge.
    let mut remaining = h.count;
    let first = ((h.min_ns / 1000) as usize).min(HIST_BUCKETS);
    for (us, &in_bucket) in h.buckets.iter().enumerate() {
        remaining = remaining.saturating_sub(u64::from(in_bucket));
        if us < first {
            continue;
        }
        if remaining == 0 {
            break;
        }
        let edge = (us + 1) as f64;
        if edge >= max_us {
            break;
        }
        if edge > min_us {
            points.push((edge, remaining as f64 / n));
        }
    }
    points.push(last);
    points
}

/// Formats a tick of a log axis: whole numbers as they are, powers of ten
/// below 1 as 10⁻ⁿ, anything else in exponent notation.
fn tick_label(v: f64) -> String {
    if v >= 1.0 {
        return format!("{v:.0}");
    }
    let exponent = v.log10().round();
    if (v / 10f64.powf(exponent) - 1.0).abs() < 1e-9 {
        const SUPERSCRIPT: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
        let digits: String = format!("{}", -exponent as i64)
            .chars()
            .filter_map(|d| d.to_digit(10).map(|d| SUPERSCRIPT[d as usize]))
            .collect();
        format!("10⁻{digits}")
    } else {
        format!("{v:e}")
    }
}

/// Draws the latency distributions `series` (name, histogram) into a PNG of
/// [`WIDTH`]×[`HEIGHT`] at `path`.
///
/// x: latency in µs, log scale, from 1 µs to 10 ms or the largest max if
/// later. y: the fraction of a series' samples at or above x, log scale, from
/// 1/count (of the largest series) to 1. One line per series, named in the
/// legend with its count; empty series are left out (the chart is drawn all
/// the same). Each budget (name, µs) is a vertical dashed line labelled
/// "name µs", e.g. `("sensor period", 200.0)` reads "sensor period 200 µs".
pub fn latency_plot(
    path: &Path,
    title: &str,
    series: &[(&str, &LatencyHistogram)],
    budgets_us: &[(&str, f64)],
) -> anyhow::Result<()> {
    register_fonts()?;
    draw(path, title, series, budgets_us)
        .with_context(|| format!("drawing the latency plot {}", path.display()))
}

fn draw(
    path: &Path,
    title: &str,
    series: &[(&str, &LatencyHistogram)],
    budgets_us: &[(&str, f64)],
) -> anyhow::Result<()> {
    const X_LO: f64 = 1.0;
    let drawn: Vec<(&str, &LatencyHistogram)> = series
        .iter()
        .filter(|(_, h)| h.count > 0)
        .map(|&(name, h)| (name, h))
        .collect();
    let largest_max_us = drawn
        .iter()
        .map(|(_, h)| h.max_ns as f64 / 1000.0)
        .fold(0.0, f64::max);
    let x_hi = (HIST_BUCKETS as f64).max(largest_max_us);
    let largest_count = drawn.iter().map(|(_, h)| h.count).max().unwrap_or(0);
    // 1/count is the smallest fraction a series can show (its slowest
    // sample); with no samples at all, three decades of empty chart. The
    // ends are nudged out by a hair so that an end on a power of ten keeps
    // its tick despite rounding in the log scale.
    let y_lo = if largest_count > 1 {
        1.0 / largest_count as f64
    } else {
        1e-3
    } * (1.0 - 1e-9);
    let x_hi = x_hi * (1.0 + 1e-9);
    let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 26).into_font().style(FontStyle::Bold))
        .margin(16)
        .margin_right(40)
        .x_label_area_size(56)
        .y_label_area_size(84)
        .build_cartesian_2d((X_LO..x_hi).log_scale(), (y_lo..1.0).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("latency (µs)")
        .y_desc("fraction of samples ≥ latency")
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(200, 200, 200))
        .draw()?;

    let grey = RGBColor(90, 90, 90);
    let mut budgets: Vec<(&str, f64)> = budgets_us
        .iter()
        .copied()
        .filter(|(_, us)| us.is_finite() && *us >= X_LO && *us <= x_hi)
        .collect();
    budgets.sort_by(|a, b| a.1.total_cmp(&b.1));
    for (i, (name, us)) in budgets.iter().enumerate() {
        chart.draw_series(DashedLineSeries::new(
            [(*us, y_lo), (*us, 1.0)],
            8,
            6,
            grey.stroke_width(2),
        ))?;
        // Labels beside their line, stepped down so close budgets don't
        // overprint each other.
        let label = format!("{name} {us} µs");
        let dy = 8 + 22 * (i as i32 % 4);
        chart.draw_series(std::iter::once(
            EmptyElement::at((*us, 1.0))
                + Text::new(label, (6, dy), (FONT, 16).into_font().color(&grey)),
        ))?;
    }

    for (i, (name, h)) in drawn.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(
                ccdf_points(h, X_LO),
                colour.stroke_width(2),
            ))?
            .label(format!("{name} (n = {})", h.count))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], colour.stroke_width(3)));
    }
    if !drawn.is_empty() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .label_font((FONT, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(grey)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh directory under the system's temp dir, removed on drop.
    struct TempDir(std::path::PathBuf);
    impl TempDir {
        fn new() -> Self {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos();
            let dir =
                std::env::temp_dir().join(format!("maglev-plot-{}-{nanos}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            TempDir(dir)
        }
    }
    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A sensor-like loop: 100 000 samples mostly 20–80 µs, a thin tail to
    /// 400 µs; and a chopper-like one with 3 overflows up to 25 ms.
    fn histograms() -> (LatencyHistogram, LatencyHistogram) {
        let mut fast = LatencyHistogram::new();
        for i in 0..100_000u64 {
            let ns = 20_000 + (i * 7919) % 60_000;
            fast.record(if i % 1000 == 0 { ns * 5 } else { ns });
        }
        let mut slow = LatencyHistogram::new();
        for i in 0..10_000u64 {
            slow.record(300_000 + (i * 104_729) % 900_000);
        }
        for ns in [12_000_000, 18_000_000, 25_000_000] {
            slow.record(ns);
        }
        (fast, slow)
    }

    #[test]
    fn ccdf_runs_from_min_at_one_to_max_at_one_over_count() {
        let (fast, slow) = histograms();
        for h in [&fast, &slow] {
            let p = ccdf_points(h, 1.0);
            assert_eq!(p[0], (h.min_ns as f64 / 1000.0, 1.0));
            assert_eq!(
                *p.last().unwrap(),
                (h.max_ns as f64 / 1000.0, 1.0 / h.count as f64)
            );
            assert!(p.windows(2).all(|w| w[0].0 <= w[1].0 && w[0].1 >= w[1].1));
        }
        // The overflows are the tail: 3 of 10 003 samples at or beyond the
        // 10 ms edge, then the line reaches the exact max.
        let p = ccdf_points(&slow, 1.0);
        assert_eq!(p[p.len() - 2], (10_000.0, 3.0 / 10_003.0));
        assert_eq!(p[p.len() - 1], (25_000.0, 1.0 / 10_003.0));
        // Half of the in-bucket samples lie at or above 750 µs.
        let mid = p.iter().find(|(x, _)| *x == 750.0).unwrap();
        assert!((mid.1 - 0.5).abs() < 0.01, "{mid:?}");
        assert!(ccdf_points(&LatencyHistogram::new(), 1.0).is_empty());
    }

    #[test]
    fn tick_labels() {
        assert_eq!(tick_label(1.0), "1");
        assert_eq!(tick_label(10_000.0), "10000");
        assert_eq!(tick_label(0.1), "10⁻¹");
        assert_eq!(tick_label(1e-12), "10⁻¹²");
        assert_eq!(tick_label(0.002), "2e-3");
    }

    #[test]
    fn writes_a_png_of_the_expected_size() {
        let (fast, slow) = histograms();
        let empty = LatencyHistogram::new();
        let dir = TempDir::new();
        let path = dir.0.join("latency.png");
        latency_plot(
            &path,
            "loop latency (test)",
            &[("sensor", &fast), ("chopper", &slow), ("idle", &empty)],
            &[("sensor period", 200.0), ("chopper period", 2000.0)],
        )
        .unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.len() > 24, "PNG of {} bytes", bytes.len());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&bytes[12..16], b"IHDR");
        let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!((width, height), (WIDTH, HEIGHT));
        if let Ok(keep) = std::env::var("MAGLEV_PLOT_KEEP") {
            std::fs::copy(&path, keep).unwrap();
        }
        // Only empty series: still a chart.
        latency_plot(&path, "nothing yet", &[("idle", &empty)], &[]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        if let Ok(keep) = std::env::var("MAGLEV_PLOT_KEEP") {
            std::fs::write(format!("{keep}.empty.png"), bytes).unwrap();
        }
    }
}

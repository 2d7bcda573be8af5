//! Latency plots for the design report: the complementary cumulative
//! distribution ("fraction of samples slower than x") of one or more
//! [`LatencyHistogram`]s on log-log axes, with the loop budgets drawn as
//! vertical dashed lines. A tail that matters (1 in 10⁵ late) is as visible
//! on such a plot as the bulk, which a linear histogram hides. Also
//! [`line_panel`], the line chart (linear or log axes) that the tuning and
//! bearing plots are made of.
//!
//! Drawn with `plotters` into a PNG. The text uses DejaVu Sans embedded
//! from the `dejavu` crate through plotters' `ab_glyph` font backend, so the
//! plot needs no system fonts or fontconfig: it renders the same on a fresh
//! CI machine.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{anyhow, Context};
use maglev::figure::{Cell, Corner, Figure, Panel, Rgb};
use maglev_bus::stats::{LatencyHistogram, HIST_BUCKETS};
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

/// The PNG's size in pixels.
pub const WIDTH: u32 = 1200;
pub const HEIGHT: u32 = 700;

/// The font family name the plot's text uses (registered from the embedded
/// DejaVu Sans).
pub(crate) const FONT: &str = "sans-serif";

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
        let colour = rgb(maglev::figure::colour(i));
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

/// Draws `figure` into a PNG at `path`: its cells on their grid, each
/// panel as a [`line_panel`].
pub fn draw_figure(path: &Path, figure: &Figure) -> anyhow::Result<()> {
    register_fonts()?;
    render_figure(path, figure).with_context(|| format!("writing the plot {}", path.display()))
}

fn render_figure(path: &Path, figure: &Figure) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (figure.width, figure.height)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((figure.rows(), figure.columns.max(1)));
    for (cell, area) in figure.cells.iter().zip(&areas) {
        match cell {
            Cell::Panel(panel) => line_panel(area, panel)?,
            Cell::Stacked(panels) => {
                for (panel, half) in panels.iter().zip(area.split_evenly((panels.len(), 1))) {
                    line_panel(&half, panel)?;
                }
            }
            Cell::Note(title) => {
                area.titled(title, (FONT, 20))?;
            }
        }
    }
    root.present()?;
    Ok(())
}

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

fn position(c: Corner) -> SeriesLabelPosition {
    match c {
        Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
        Corner::UpperRight => SeriesLabelPosition::UpperRight,
        Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
        Corner::LowerRight => SeriesLabelPosition::LowerRight,
    }
}

/// Draws `panel`'s lines into `area` as one chart, scaled to the data (y padded by
/// 8 %). On a log axis the data are drawn as their log10, and points that
/// axis cannot show (≤ 0) are left out; non-finite points are always left
/// out.
fn line_panel(area: &DrawingArea<BitMapBackend, Shift>, panel: &Panel) -> anyhow::Result<()> {
    let lines = &panel.lines;
    let to_axis = |v: f64, log: bool| match log {
        false => Some(v),
        true => (v > 0.0).then(|| v.log10()),
    };
    let drawn: Vec<Vec<(f64, f64)>> = lines
        .iter()
        .map(|l| {
            l.points
                .iter()
                .filter_map(|&(x, y)| Some((to_axis(x, panel.x_log)?, to_axis(y, panel.y_log)?)))
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect()
        })
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in drawn.iter().flatten() {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    if x0 >= x1 {
        (x0, x1) = (0.0, 1.0);
    }
    if y0 >= y1 {
        (y0, y1) = (-1.0, 1.0);
    }
    let pad = (y1 - y0) * 0.08;
    // A log x axis is nudged out by a hair so that an end on a decade keeps
    // its tick despite rounding in log10.
    let x_nudge = if panel.x_log { 1e-9 } else { 0.0 };
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(
            Axis::new(x0 - x_nudge..x1 + x_nudge, panel.x_log),
            Axis::new((y0 - pad)..(y1 + pad), panel.y_log),
        )?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_desc)
        .y_desc(&panel.y_desc)
        .label_style((FONT, 14))
        .draw()?;
    for (line, points) in lines.iter().zip(drawn) {
        let (c, dashed) = (rgb(line.colour), line.dashed);
        let style = c.stroke_width(2);
        let series = if dashed {
            chart.draw_series(DashedLineSeries::new(points, 8, 5, style))?
        } else {
            chart.draw_series(LineSeries::new(points, style))?
        };
        if let Some(label) = &line.label {
            series.label(label).legend(move |(x, y)| {
                let style = c.stroke_width(3);
                let ends = [(x, y), (x + 20, y)];
                if dashed {
                    DashedPathElement::new(ends, 6, 4, style).into_dyn()
                } else {
                    PathElement::new(ends, style).into_dyn()
                }
            });
        }
    }
    if let Some(corner) = panel.legend {
        if lines.iter().any(|l| l.label.is_some()) {
            chart
                .configure_series_labels()
                .position(position(corner))
                .label_font((FONT, 14))
                .background_style(WHITE.mix(0.85))
                .draw()?;
        }
    }
    Ok(())
}

/// An axis of a [`line_panel`]: plotters' linear f64 axis, or the same
/// over log10 of the data with ticks where a log axis has them and
/// labelled with the values they stand for ("0.1", "1", "10").
#[derive(Clone)]
struct Axis {
    linear: RangedCoordf64,
    log: bool,
}

impl Axis {
    fn new(range: std::ops::Range<f64>, log: bool) -> Self {
        Axis {
            linear: range.into(),
            log,
        }
    }
}

impl Ranged for Axis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.linear.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if !self.log {
            return self.linear.key_points(hint);
        }
        let range = self.linear.range();
        let light = hint.weight().allow_light_points();
        log_ticks(range.start, range.end, hint.max_num_points(), light)
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.linear.range()
    }
}

impl ValueFormatter<f64> for Axis {
    fn format(value: &f64) -> String {
        RangedCoordf64::format(value)
    }

    fn format_ext(&self, value: &f64) -> String {
        if self.log {
            log_tick_label(*value)
        } else {
            RangedCoordf64::format(value)
        }
    }
}

/// Ticks of a log axis spanning log10 values `lo..hi`, as log10 values, at
/// most `max` of them. Bold: the decades (every 2nd, 3rd, … if too many);
/// a span with fewer than two decades in it gets 1-2-5 or 1…9 steps.
/// Light (`light`): 1…9 in each decade, unless that is more than `max`.
fn log_ticks(lo: f64, hi: f64, max: usize, light: bool) -> Vec<f64> {
    let decades = lo.floor() as i32..=hi.ceil() as i32;
    let within = |mantissas: &[u32]| -> Vec<f64> {
        decades
            .clone()
            .flat_map(|n| {
                mantissas
                    .iter()
                    .map(move |&m| n as f64 + f64::from(m).log10())
            })
            .filter(|&x| x >= lo && x <= hi)
            .collect()
    };
    const ALL: [u32; 9] = [1, 2, 3, 4, 5, 6, 7, 8, 9];
    if light {
        let ticks = within(&ALL);
        return if ticks.len() <= max {
            ticks
        } else {
            Vec::new()
        };
    }
    let whole = within(&[1]);
    if whole.len() >= 2 {
        let step = whole.len().div_ceil(max.max(1));
        return whole.into_iter().step_by(step).collect();
    }
    let coarse = within(&[1, 2, 5]);
    if coarse.len() >= 2 {
        return coarse;
    }
    within(&ALL)
}

/// The label of a log axis's tick at log10 value `x`: the value, plainly
/// from 0.001 to 10000 ("0.05", "1", "200"), else as m·10ⁿ ("10⁵", "2·10⁻⁶").
fn log_tick_label(x: f64) -> String {
    // The ticks are at log10(m·10ⁿ) for a whole m; round away log10's error.
    let n = (x + 1e-9).floor();
    let m = 10f64.powf(x - n).round();
    let (m, n) = if m >= 10.0 { (1.0, n + 1.0) } else { (m, n) };
    let n = n as i32;
    if (-3..=4).contains(&n) {
        let decimals = (-n).max(0) as usize;
        return format!("{:.decimals$}", m * 10f64.powi(n));
    }
    const SUPERSCRIPT: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let digits: String = n
        .unsigned_abs()
        .to_string()
        .chars()
        .filter_map(|d| d.to_digit(10).map(|d| SUPERSCRIPT[d as usize]))
        .collect();
    let sign = if n < 0 { "⁻" } else { "" };
    let mantissa = if m == 1.0 {
        String::new()
    } else {
        format!("{m:.0}·")
    };
    format!("{mantissa}10{sign}{digits}")
}

/// Width and height of the PNG at `path`, from its IHDR chunk; panics
/// (for tests) if it is not a PNG.
#[cfg(test)]
pub(crate) fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert!(bytes.len() > 24, "PNG of {} bytes", bytes.len());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(&bytes[12..16], b"IHDR");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (width, height)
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
    fn log_tick_labels_are_the_values() {
        let label = |v: f64| log_tick_label(v.log10());
        assert_eq!(label(0.1), "0.1");
        assert_eq!(label(1.0), "1");
        assert_eq!(label(10.0), "10");
        assert_eq!(label(100.0), "100");
        assert_eq!(label(0.05), "0.05");
        assert_eq!(label(0.001), "0.001");
        assert_eq!(label(200.0), "200");
        assert_eq!(label(10_000.0), "10000");
        assert_eq!(label(1e5), "10⁵");
        assert_eq!(label(3e7), "3·10⁷");
        assert_eq!(label(1e-4), "10⁻⁴");
        assert_eq!(label(2e-6), "2·10⁻⁶");
    }

    #[test]
    fn log_ticks_on_decades_else_finer() {
        let values = |t: Vec<f64>| -> Vec<f64> {
            t.iter()
                .map(|x| (10f64.powf(*x) * 1e6).round() / 1e6)
                .collect()
        };
        // 0.1 … 1000 Hz: the five decades.
        let t = log_ticks(-1.0 - 1e-9, 3.0 + 1e-9, 10, false);
        assert_eq!(values(t), [0.1, 1.0, 10.0, 100.0, 1000.0]);
        // Nineteen decades in at most ten labels: every other one.
        let t = log_ticks(0.0, 18.0, 10, false);
        assert_eq!(t, [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0]);
        // Less than a decade: 1-2-5 steps, or every mantissa.
        let t = log_ticks(0.2f64.log10(), 6f64.log10(), 10, false);
        assert_eq!(values(t), [0.2, 0.5, 1.0, 2.0, 5.0]);
        let t = log_ticks(2.5f64.log10(), 4.5f64.log10(), 10, false);
        assert_eq!(values(t), [3.0, 4.0]);
        // Light lines at every mantissa of 1 … 100, none if too many.
        assert_eq!(log_ticks(0.0, 2.0, 100, true).len(), 19);
        assert!(log_ticks(0.0, 20.0, 100, true).is_empty());
    }

    #[test]
    fn draws_a_figure_of_every_kind_of_cell_at_its_size() {
        use maglev::figure::{colour, Line};
        let dir = TempDir::new();
        let path = dir.0.join("figure.png");
        let wave: Vec<(f64, f64)> = (1..200)
            .map(|k| (k as f64, (k as f64 / 9.0).sin()))
            .collect();
        let panel = |title: &str| {
            Panel::new(title, "x", "y")
                .legend(Corner::UpperRight)
                .lines(vec![
                    Line::new("sin", wave.clone(), colour(0)),
                    Line::unlabelled(wave.iter().map(|&(x, y)| (x, y + 2.0)).collect(), colour(1))
                        .dashed(),
                ])
        };
        let figure = Figure {
            width: 900,
            height: 600,
            columns: 2,
            cells: vec![
                Cell::Panel(panel("linear")),
                Cell::Panel(panel("log").log_x()),
                Cell::Stacked(vec![panel("above"), panel("below")]),
                Cell::Note("nothing to draw".into()),
                Cell::Panel(Panel::new("empty", "x", "y")),
            ],
        };
        draw_figure(&path, &figure).unwrap();
        assert_eq!(png_size(&path), (900, 600));
        let e = format!(
            "{:#}",
            draw_figure(&dir.0.join("no/such/dir.png"), &figure).unwrap_err()
        );
        assert!(e.contains("no/such/dir.png"), "{e}");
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
        assert_eq!(crate::plot::png_size(&path), (WIDTH, HEIGHT));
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

//! Frequency grids and the peaks found on them: the logarithmic grid every
//! frequency sweep samples, the grid's local maxima, and the golden-section
//! search that refines one (H∞ norms, margins, Hadamard weights).

use super::error::Result;

/// Logarithmic grid from `lo` to `hi` (any unit: Hz, rad/s), `points`
/// points (at least 2).
pub fn log_grid(lo: f64, hi: f64, points: usize) -> Vec<f64> {
    let (l0, l1) = (lo.ln(), hi.ln());
    let n = points.max(2);
    (0..n)
        .map(|i| (l0 + (l1 - l0) * i as f64 / (n - 1) as f64).exp())
        .collect()
}

/// Indices of the local maxima of `vals` (sampled on a grid; an end counts
/// when it is not below its one neighbour), highest first.
pub(crate) fn local_maxima_by_height(vals: &[f64]) -> Vec<usize> {
    let n = vals.len();
    let mut maxima: Vec<usize> = (0..n)
        .filter(|&i| (i == 0 || vals[i] >= vals[i - 1]) && (i + 1 == n || vals[i] >= vals[i + 1]))
        .collect();
    maxima.sort_by(|&a, &b| {
        vals[b]
            .partial_cmp(&vals[a])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    maxima
}

/// The maximum of a unimodal `f` on `[lo, hi]` by golden-section search in
/// `ln ω`, to a bracket of `tol` in `ln ω` (60 steps at most): `(ω, f(ω))`.
pub(crate) fn golden_max_log(
    lo: f64,
    hi: f64,
    tol: f64,
    f: &dyn Fn(f64) -> Result<f64>,
) -> Result<(f64, f64)> {
    let phi = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (lo.ln(), hi.ln());
    let mut x1 = b - phi * (b - a);
    let mut x2 = a + phi * (b - a);
    let (mut f1, mut f2) = (f(x1.exp())?, f(x2.exp())?);
    for _ in 0..60 {
        if f1 < f2 {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + phi * (b - a);
            f2 = f(x2.exp())?;
        } else {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - phi * (b - a);
            f1 = f(x1.exp())?;
        }
        if b - a < tol {
            break;
        }
    }
    Ok(if f1 > f2 {
        (x1.exp(), f1)
    } else {
        (x2.exp(), f2)
    })
}

//! H∞ norm by the Bruinsma–Steinbuch iteration: imaginary-axis eigenvalues
//! of the Hamiltonian `H(γ)` mark the frequencies where `σ_max(G(jω)) = γ`;
//! the midpoints of those intervals raise the lower bound until `H(γ)` has
//! none left. Quadratic convergence; the norm is certified by a Hamiltonian
//! with no axis eigenvalue, never by a frequency grid. A coarse grid and
//! Brent's search only seed the bound: a Hamiltonian's eigenvalues cost as
//! much as fifty evaluations of the response, and a bound already at the
//! peak leaves one Hamiltonian to solve instead of three or four.

use nalgebra::DMatrix;

use super::error::{LtiError, Result};
use super::grid::{local_maxima_by_height, log_grid};
use super::linalg::{self, C64};
use super::ss::{FreqEvaluator, StateSpace};

/// Relative accuracy of the returned norm.
pub const HINF_TOLERANCE: f64 = 1e-10;

/// Peak gain and where it occurs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HinfNorm {
    /// `sup_ω σ_max(G(jω))`.
    pub norm: f64,
    /// Frequency of the peak, rad/s (`f64::INFINITY` when the peak is the
    /// feed-through `D`).
    pub peak_frequency: f64,
}

/// H∞ norm of a stable system (continuous, or discrete through the
/// norm-preserving bilinear map). Errors for an unstable system, whose H∞
/// norm is infinite.
pub fn hinf_norm(sys: &StateSpace) -> Result<HinfNorm> {
    match sys.sample_time() {
        None => hinf_continuous(sys),
        Some(ts) => {
            if !sys.is_stable()? {
                return Err(LtiError::Unstable {
                    what: "discrete system given to hinf_norm (its H∞ norm is infinite)".into(),
                    max_real: sys.stability_abscissa()?,
                });
            }
            let c = cayley(sys)?;
            let r = hinf_continuous(&c)?;
            // s = j tan(θ/2), θ = ω T.
            let theta = if r.peak_frequency.is_infinite() {
                std::f64::consts::PI
            } else {
                2.0 * r.peak_frequency.atan()
            };
            Ok(HinfNorm {
                norm: r.norm,
                peak_frequency: theta / ts,
            })
        }
    }
}

/// `z = (1 + s)/(1 − s)`: maps the unit circle onto the imaginary axis and
/// keeps the transfer function's values, hence its H∞ norm.
fn cayley(sys: &StateSpace) -> Result<StateSpace> {
    let n = sys.nstates();
    let api = sys.a() + DMatrix::identity(n, n);
    let inv = linalg::solve(&api, &DMatrix::identity(n, n), "A + I (pole at z = -1)")?;
    let ac = &inv * (sys.a() - DMatrix::identity(n, n));
    let s2 = std::f64::consts::SQRT_2;
    let bc = &inv * sys.b() * s2;
    let cc = sys.c() * &inv * s2;
    let dc = sys.d() - sys.c() * &inv * sys.b();
    StateSpace::new(ac, bc, cc, dc)
}

fn sigma_at(ev: &FreqEvaluator, w: f64) -> Result<f64> {
    linalg::sigma_max_c(&ev.freq_resp(w)?)
}

fn hinf_continuous(sys: &StateSpace) -> Result<HinfNorm> {
    // Internal stability of the model as given, before any pruning. Its
    // poles (those of the pruned model and of the pruned states) also give
    // the first frequencies to try.
    let poles = sys.poles()?;
    let abscissa = sys.abscissa_of(&poles);
    if abscissa.is_nan() || abscissa >= 0.0 {
        return Err(LtiError::Unstable {
            what: "system given to hinf_norm (its H∞ norm is infinite)".into(),
            max_real: abscissa,
        });
    }
    // States that cannot reach the output (a SISO element of a MIMO loop)
    // carry no gain but spoil the Hamiltonian's conditioning: drop the
    // structurally disconnected ones (exact), then scale the states.
    let pruned = sys.prune_structural()?;
    let dsc = linalg::balance_system(pruned.a(), pruned.b(), pruned.c());
    let sys = &pruned.similarity(&DMatrix::from_diagonal(&dsc))?;
    let n = sys.nstates();
    let d_norm = linalg::sigma_max_c(&linalg::to_complex(sys.d()))?;
    if n == 0 || sys.ninputs() == 0 || sys.noutputs() == 0 {
        return Ok(HinfNorm {
            norm: d_norm,
            peak_frequency: f64::INFINITY,
        });
    }
    let (a, b, c, d) = (sys.a(), sys.b(), sys.c(), sys.d());
    let (m, p) = (sys.ninputs(), sys.noutputs());

    let fe = FreqEvaluator::new(sys);
    // Initial lower bound: ω = ∞ (the feed-through), raised below.
    let mut best = Peak {
        gain: d_norm,
        frequency: f64::INFINITY,
    };
    // Each Hamiltonian costs as much as fifty evaluations of the response:
    // the bound is first raised as far as evaluations take it, so that the
    // Hamiltonian at the bound usually has no axis eigenvalue left and one or
    // two of them settle the norm. The points: ω = 0, the most lightly
    // damped poles (Bruinsma–Steinbuch's choice, widened to a few poles),
    // and a logarithmic grid a decade beyond the poles on either side; then
    // the two highest local maxima among them are climbed to their peaks.
    let mut by_damping: Vec<&C64> = poles.iter().filter(|z| z.im > 0.0).collect();
    by_damping.sort_by(|x, y| {
        (-x.re / x.norm())
            .partial_cmp(&(-y.re / y.norm()))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut cands = vec![0.0];
    for z in by_damping.iter().take(10) {
        cands.push(z.norm());
        cands.push(z.im);
    }
    let moduli = poles.iter().map(|z| z.norm()).filter(|r| *r > 0.0);
    let (lo, hi) = moduli.fold((f64::INFINITY, 0.0_f64), |(lo, hi), r| {
        (lo.min(r), hi.max(r))
    });
    if lo.is_finite() && hi.is_finite() {
        cands.push(hi);
        let (w_lo, w_hi) = (0.1 * lo, 10.0 * hi);
        let decades = (w_hi / w_lo).log10();
        let points = (decades * GRID_PER_DECADE).ceil().clamp(1.0, 400.0) as usize + 1;
        cands.extend(log_grid(w_lo, w_hi, points));
    }
    cands.sort_by(|x, y| x.partial_cmp(y).unwrap_or(std::cmp::Ordering::Equal));
    cands.dedup();
    let mut gains = Vec::with_capacity(cands.len());
    for &w in &cands {
        let g = sigma_at(&fe, w)?;
        best.raise(w, g);
        gains.push(g);
    }
    if best.gain == 0.0 {
        return Ok(HinfNorm {
            norm: 0.0,
            peak_frequency: 0.0,
        });
    }
    // ω = 0 (the first point) cannot be climbed on a log scale.
    let maxima = local_maxima_by_height(&gains);
    for &i in maxima.iter().filter(|&&i| cands[i] > 0.0).take(2) {
        let right = cands.get(i + 1).copied().unwrap_or(cands[i] * 1.02);
        polish_peak(&fe, &mut best, cands[i], cands[i - 1], right)?;
    }

    for _iter in 0..60 {
        let gamma = (1.0 + 2.0 * HINF_TOLERANCE) * best.gain;
        let ws = imaginary_frequencies(a, b, c, d, gamma, m, p)?;
        if ws.is_empty() {
            break;
        }
        // Midpoints of consecutive crossings (with the bracket each lies
        // in), and for a lone crossing the crossing and half of it.
        let mut probe: Vec<(f64, f64, f64)> = Vec::new();
        if ws.len() == 1 {
            probe.push((ws[0], ws[0] / 1.02, ws[0] * 1.02));
            probe.push((0.5 * ws[0], 0.0, ws[0]));
        }
        for pair in ws.windows(2) {
            probe.push((0.5 * (pair[0] + pair[1]), pair[0], pair[1]));
        }
        let before = best.gain;
        let mut bracket = None;
        for (w, left, right) in probe {
            let g = sigma_at(&fe, w)?;
            if g > best.gain {
                bracket = Some((left, right));
            }
            best.raise(w, g);
        }
        if best.gain <= before * (1.0 + 0.5 * HINF_TOLERANCE) {
            // Only spurious axis eigenvalues left (rounding near the peak).
            break;
        }
        if let Some((left, right)) = bracket {
            let centre = best.frequency;
            polish_peak(&fe, &mut best, centre, left, right)?;
        }
    }
    Ok(HinfNorm {
        norm: best.gain,
        peak_frequency: best.frequency,
    })
}

/// The largest gain found so far and where.
#[derive(Debug, Clone, Copy)]
struct Peak {
    gain: f64,
    frequency: f64,
}

impl Peak {
    fn raise(&mut self, frequency: f64, gain: f64) {
        if gain > self.gain {
            *self = Peak { gain, frequency };
        }
    }
}

/// Bracket, in `ln ω`, to which [`polish_peak`] climbs: a peak of damping
/// ζ has `σ(ω)/σ* ≈ 1 − (Δ ln ω)²/(2ζ²)`, so for ζ ≥ 0.01 the gain is
/// then within 1e-10 of the local peak, inside the Hamiltonian test's
/// tolerance.
const POLISH_BRACKET: f64 = 1e-7;

/// Relative change of the gain at which [`polish_peak`] stops early: a
/// tenth of the Hamiltonian test's tolerance, reached in a few steps on the
/// flat peaks of normalised-coprime loops.
const POLISH_VALUE: f64 = 0.1 * HINF_TOLERANCE;

/// Points a decade of the first frequency grid of [`hinf_norm`] has.
const GRID_PER_DECADE: f64 = 8.0;

/// Brent's search of `σ_max(G(jω))` on `[left, right]` (log scale),
/// raising `best` to the peak found; a `left` of 0 stands for
/// `centre / 1.02`.
fn polish_peak(
    fe: &FreqEvaluator,
    best: &mut Peak,
    centre: f64,
    left: f64,
    right: f64,
) -> Result<()> {
    let left = if left > 0.0 { left } else { centre / 1.02 };
    if !(left.is_finite() && left > 0.0 && right.is_finite() && right > left) {
        return Ok(());
    }
    let (t, g) = brent_max_log(left, right, POLISH_BRACKET, POLISH_VALUE, &|w| {
        sigma_at(fe, w)
    })?;
    best.raise(t, g);
    Ok(())
}

/// The maximum of `f` on `[lo, hi]` by Brent's method in `ln ω`: parabolic
/// steps through the three best points, golden-section steps where a
/// parabola would leave the bracket or not shrink it, until the bracket is
/// within `tol` (in `ln ω`) of the best point, or a parabolic step changes
/// the value by at most `value_tol` relative (100 evaluations at most).
/// Near a smooth peak it needs about a fifth of the golden search's
/// evaluations. Returns `(ω, f(ω))` of the best point evaluated.
pub(crate) fn brent_max_log(
    lo: f64,
    hi: f64,
    tol: f64,
    value_tol: f64,
    f: &dyn Fn(f64) -> Result<f64>,
) -> Result<(f64, f64)> {
    const CGOLD: f64 = 0.381_966_011_250_105_1;
    let g = |x: f64| f(x.exp()).map(|v| -v);
    let (mut a, mut b) = (lo.ln(), hi.ln());
    let mut x = a + CGOLD * (b - a);
    let (mut w, mut v) = (x, x);
    let mut fx = g(x)?;
    let (mut fw, mut fv) = (fx, fx);
    // `e`: the step before last; `d`: the last step.
    let (mut d, mut e) = (0.0_f64, 0.0_f64);
    for _ in 0..100 {
        let xm = 0.5 * (a + b);
        let tol2 = 2.0 * tol;
        if (x - xm).abs() <= tol2 - 0.5 * (b - a) {
            break;
        }
        let mut golden = true;
        if e.abs() > tol {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let e_before = e;
            e = d;
            if p.abs() < (0.5 * q * e_before).abs() && p > q * (a - x) && p < q * (b - x) {
                d = p / q;
                let u = x + d;
                if u - a < tol2 || b - u < tol2 {
                    d = tol.copysign(xm - x);
                }
                golden = false;
            }
        }
        if golden {
            e = if x >= xm { a - x } else { b - x };
            d = CGOLD * e;
        }
        let u = if d.abs() >= tol {
            x + d
        } else {
            x + tol.copysign(d)
        };
        let fu = g(u)?;
        // A parabolic step lands near the peak of a smooth bracket: when it
        // moves the value by less than `value_tol`, so would the next ones.
        let settled = !golden && (fu - fx).abs() <= value_tol * fx.abs();
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            (v, fv) = (w, fw);
            (w, fw) = (x, fx);
            (x, fx) = (u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv) = (w, fw);
                (w, fw) = (u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
        if settled {
            break;
        }
    }
    Ok((x.exp(), -fx))
}

/// Positive frequencies `ω` with `jω` an eigenvalue of `H(γ)`, sorted.
fn imaginary_frequencies(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    gamma: f64,
    m: usize,
    p: usize,
) -> Result<Vec<f64>> {
    let n = a.nrows();
    let g2 = gamma * gamma;
    let r = d.transpose() * d - DMatrix::identity(m, m) * g2;
    let s = d * d.transpose() - DMatrix::identity(p, p) * g2;
    let ri = linalg::solve(&r, &DMatrix::identity(m, m), "DᵀD − γ²I")?;
    let si = linalg::solve(&s, &DMatrix::identity(p, p), "DDᵀ − γ²I")?;
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n))
        .copy_from(&(a - b * &ri * d.transpose() * c));
    h.view_mut((0, n), (n, n))
        .copy_from(&(-(b * &ri * b.transpose()) * gamma));
    h.view_mut((n, 0), (n, n))
        .copy_from(&(c.transpose() * &si * c * gamma));
    h.view_mut((n, n), (n, n))
        .copy_from(&(-a.transpose() + c.transpose() * d * &ri * b.transpose()));
    let (hb, _) = linalg::balance(&h);
    let hnorm = hb.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let ev = linalg::eigenvalues(&hb)?;
    // Generous test. Close pairs of axis eigenvalues of these Hamiltonians
    // come out with relative real parts up to ~1e-4 (the bearing's closed
    // loops), worse before pruning; a false positive only adds probes, and
    // the midpoints of consecutive candidates still fall inside every true
    // interval, so the bound still rises whenever a true interval exists.
    let mut ws: Vec<f64> = ev
        .iter()
        .filter(|z: &&C64| z.im > 0.0 && z.re.abs() <= 1e-2 * z.norm() + 1e-13 * hnorm)
        .map(|z| z.im)
        .collect();
    ws.sort_by(|x, y| x.partial_cmp(y).unwrap_or(std::cmp::Ordering::Equal));
    ws.dedup_by(|x, y| (*x - *y).abs() <= 1e-12 * x.abs().max(y.abs()));
    Ok(ws)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    /// A smooth peak of `1/(1 + k (ln ω − ln ω*)²)` at ω* = 3.
    fn peak(k: f64, calls: &Cell<usize>) -> impl Fn(f64) -> Result<f64> + '_ {
        move |w: f64| {
            calls.set(calls.get() + 1);
            let x = w.ln() - 3f64.ln();
            Ok(1.0 / (1.0 + k * x * x))
        }
    }

    #[test]
    fn brent_finds_a_smooth_peak_in_fewer_steps_than_golden_section() {
        for k in [1.0, 1e4] {
            let calls = Cell::new(0);
            let f = peak(k, &calls);
            let (w, v) = brent_max_log(2.0, 4.5, 1e-9, 0.0, &f).unwrap();
            assert!((w / 3.0 - 1.0).abs() < 1e-7, "k {k}: peak at {w}");
            assert!(1.0 - v < 1e-12, "k {k}: value {v}");
            let brent = calls.get();
            calls.set(0);
            crate::lti::grid::golden_max_log(2.0, 4.5, 1e-9, &f).unwrap();
            assert!(
                brent < calls.get(),
                "k {k}: brent {brent}, golden {}",
                calls.get()
            );
        }
    }

    #[test]
    fn brent_stops_on_a_settled_value_and_keeps_to_the_bracket() {
        let calls = Cell::new(0);
        let (w, v) = brent_max_log(2.0, 4.5, 1e-9, 1e-11, &peak(1.0, &calls)).unwrap();
        assert!(
            1.0 - v < 1e-10 && calls.get() < 15,
            "{v} after {}",
            calls.get()
        );
        assert!((2.0..=4.5).contains(&w));
        // A peak beyond the bracket: the best point is at its upper end.
        let (w, _) = brent_max_log(1.0, 2.0, 1e-9, 0.0, &peak(1.0, &calls)).unwrap();
        assert!((w / 2.0 - 1.0).abs() < 1e-6, "{w}");
    }
}

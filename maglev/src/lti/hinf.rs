//! H∞ norm by the Bruinsma–Steinbuch iteration: imaginary-axis eigenvalues
//! of the Hamiltonian `H(γ)` mark the frequencies where `σ_max(G(jω)) = γ`;
//! the midpoints of those intervals raise the lower bound until `H(γ)` has
//! none left. Quadratic convergence, and never a frequency grid.

use nalgebra::DMatrix;

use super::linalg::{self, C64};
use super::ss::{FreqEvaluator, StateSpace};
use super::{LtiError, Result};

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
    // Internal stability of the model as given, before any pruning.
    let abscissa = sys.stability_abscissa()?;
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
    let poles = sys.poles()?;
    let (a, b, c, d) = (sys.a(), sys.b(), sys.c(), sys.d());
    let (m, p) = (sys.ninputs(), sys.noutputs());

    let fe = FreqEvaluator::new(sys);
    // Initial lower bound: ω = 0, ∞, and near the most lightly damped poles
    // (Bruinsma–Steinbuch's choice, widened to a few poles).
    let mut gamma_lb = d_norm;
    let mut w_peak = f64::INFINITY;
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
    if let Some(z) = poles.iter().max_by(|x, y| {
        x.norm()
            .partial_cmp(&y.norm())
            .unwrap_or(std::cmp::Ordering::Equal)
    }) {
        cands.push(z.norm());
    }
    for w in cands {
        let s = sigma_at(&fe, w)?;
        if s > gamma_lb {
            gamma_lb = s;
            w_peak = w;
        }
    }
    if gamma_lb == 0.0 {
        return Ok(HinfNorm {
            norm: 0.0,
            peak_frequency: 0.0,
        });
    }

    for _iter in 0..60 {
        let gamma = (1.0 + 2.0 * HINF_TOLERANCE) * gamma_lb;
        let ws = imaginary_frequencies(a, b, c, d, gamma, m, p)?;
        if ws.is_empty() {
            break;
        }
        let mut probe: Vec<f64> = Vec::new();
        if ws.len() == 1 {
            probe.push(ws[0]);
            probe.push(0.5 * ws[0]);
        }
        for pair in ws.windows(2) {
            probe.push(0.5 * (pair[0] + pair[1]));
        }
        let mut improved = false;
        for w in probe {
            let s = sigma_at(&fe, w)?;
            if s > gamma_lb * (1.0 + 0.5 * HINF_TOLERANCE) {
                improved = true;
            }
            if s > gamma_lb {
                gamma_lb = s;
                w_peak = w;
            }
        }
        if !improved {
            // Only spurious axis eigenvalues left (rounding near the peak).
            break;
        }
    }
    if w_peak.is_finite() && w_peak > 0.0 {
        let (w, g) = polish_peak(&fe, w_peak, gamma_lb)?;
        if g > gamma_lb {
            gamma_lb = g;
            w_peak = w;
        }
    }
    Ok(HinfNorm {
        norm: gamma_lb,
        peak_frequency: w_peak,
    })
}

/// Golden-section search of `σ_max(G(jω))` on `[w/1.02, 1.02 w]` (log
/// scale): guards the last digits against an axis eigenvalue lost to
/// rounding in the final iterations.
fn polish_peak(fe: &FreqEvaluator, w: f64, g: f64) -> Result<(f64, f64)> {
    let (t, best) = golden_max_log(w / 1.02, w * 1.02, 1e-12, &|w| sigma_at(fe, w))?;
    Ok(if best > g { (t, best) } else { (w, g) })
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

//! Gramians, Hankel singular values and balanced truncation by the
//! square-root method (thesis appendix C), with the error bound (C.5)
//! `‖G − G_r‖∞ ≤ 2 Σ_{i>k} σ_i`.

use nalgebra::DMatrix;

use super::error::{LtiError, Result};
use super::lyap::lyapunov_doubling_from;
use super::ss::StateSpace;

/// Controllability and observability gramians `(P, Q)` of a stable
/// continuous system: `A P + P Aᵀ + B Bᵀ = 0`, `Aᵀ Q + Q A + Cᵀ C = 0`.
pub fn gramians(sys: &StateSpace) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    if sys.is_discrete() {
        return Err(LtiError::Unsupported(
            "gramians of a discrete system (convert or design in continuous time)".into(),
        ));
    }
    if !sys.is_stable()? {
        return Err(LtiError::Unstable {
            what: "system given to the gramians (they exist for stable systems only)".into(),
            max_real: sys.stability_abscissa()?,
        });
    }
    let p = gramian(sys.a(), &(sys.b() * sys.b().transpose()))?;
    let q = gramian(&sys.a().transpose(), &(sys.c().transpose() * sys.c()))?;
    Ok((p, q))
}

/// Order from which the gramians come from the squared Smith iteration
/// (blocked products; a sum of positive semidefinite terms, so no
/// cancellation) instead of Bartels–Stewart on a complex Schur form, which
/// costs 20 times more at the Hadamard design's 160–290 states.
pub const SMITH_GRAMIAN_MIN_ORDER: usize = 64;

/// `A P + P Aᵀ + M = 0` for a stable `A` and `M ⪰ 0`.
fn gramian(a: &DMatrix<f64>, m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    lyapunov_doubling_from(a, m, SMITH_GRAMIAN_MIN_ORDER)
}

/// `L` with `L Lᵀ = M` for a symmetric positive semidefinite `M` (from its
/// eigendecomposition, so that a numerically semidefinite gramian — a
/// non-minimal realisation — still has a factor where Cholesky would fail).
fn psd_factor(m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = m.nrows();
    let (values, mut l) = super::linalg::symmetric_eigen(m)?;
    for (j, v) in values.iter().enumerate() {
        let s = v.max(0.0).sqrt();
        for i in 0..n {
            l[(i, j)] *= s;
        }
    }
    Ok(l)
}

struct SquareRoot {
    lc: DMatrix<f64>,
    lo: DMatrix<f64>,
    u: DMatrix<f64>,
    v_t: DMatrix<f64>,
    hsv: Vec<f64>,
}

fn square_root(sys: &StateSpace) -> Result<SquareRoot> {
    let (p, q) = gramians(sys)?;
    let lc = psd_factor(&p)?;
    let lo = psd_factor(&q)?;
    let m = lo.transpose() * &lc;
    let mut svd = nalgebra::SVD::try_new(m, true, true, f64::EPSILON, 10_000).ok_or(
        LtiError::NoConvergence {
            what: "SVD of the gramian factors".into(),
            iterations: 10_000,
        },
    )?;
    svd.sort_by_singular_values();
    let hsv: Vec<f64> = svd.singular_values.iter().cloned().collect();
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(LtiError::NoConvergence {
            what: "SVD of the gramian factors (no singular vectors)".into(),
            iterations: 0,
        });
    };
    Ok(SquareRoot {
        lc,
        lo,
        u,
        v_t,
        hsv,
    })
}

/// Hankel singular values, largest first.
pub fn hankel_singular_values(sys: &StateSpace) -> Result<Vec<f64>> {
    Ok(Balancer::new(sys)?.hankel_singular_values())
}

/// A reduced model with what it cost.
#[derive(Debug, Clone)]
pub struct BalancedTruncation {
    /// Balanced realisation truncated to `order` states.
    pub reduced: StateSpace,
    /// All Hankel singular values of the full model, largest first.
    pub hankel_singular_values: Vec<f64>,
    /// `2 Σ_{i>order} σ_i`, the bound (C.5) on `‖G − G_r‖∞`.
    pub error_bound: f64,
}

/// Balanced truncation of a stable system to `order` states (square-root
/// method: no explicit balancing transformation of an ill-conditioned
/// realisation is formed).
pub fn balanced_truncation(sys: &StateSpace, order: usize) -> Result<BalancedTruncation> {
    Balancer::new(sys)?.truncate(order)
}

/// The gramian factors of one stable system, computed once for its Hankel
/// singular values and any number of truncations.
pub struct Balancer<'a> {
    sys: &'a StateSpace,
    /// `None` for a system without states.
    sr: Option<SquareRoot>,
}

impl<'a> Balancer<'a> {
    pub fn new(sys: &'a StateSpace) -> Result<Self> {
        let sr = if sys.nstates() == 0 {
            None
        } else {
            Some(square_root(sys)?)
        };
        Ok(Balancer { sys, sr })
    }

    /// Hankel singular values, largest first.
    pub fn hankel_singular_values(&self) -> Vec<f64> {
        self.sr.as_ref().map(|s| s.hsv.clone()).unwrap_or_default()
    }

    /// [`balanced_truncation`] to `order` states.
    pub fn truncate(&self, order: usize) -> Result<BalancedTruncation> {
        truncate(self.sys, self.sr.as_ref(), order)
    }
}

fn truncate(sys: &StateSpace, sr: Option<&SquareRoot>, order: usize) -> Result<BalancedTruncation> {
    let n = sys.nstates();
    if order > n {
        return Err(LtiError::InvalidParameter(format!(
            "reduced order {order} exceeds the {n} states of the model"
        )));
    }
    if n == 0 {
        return Ok(BalancedTruncation {
            reduced: sys.clone(),
            hankel_singular_values: vec![],
            error_bound: 0.0,
        });
    }
    let Some(sr) = sr else {
        return Err(LtiError::InvalidParameter(
            "balanced truncation without gramian factors".into(),
        ));
    };
    let hsv = sr.hsv.clone();
    let error_bound = 2.0 * hsv[order..].iter().sum::<f64>();
    if order == 0 {
        let reduced = StateSpace::gain(sys.d().clone())?;
        return Ok(BalancedTruncation {
            reduced,
            hankel_singular_values: hsv,
            error_bound,
        });
    }
    let sk = hsv[order - 1];
    if sk.is_nan() || sk <= 1e3 * f64::EPSILON * hsv[0] {
        return Err(LtiError::InvalidParameter(format!(
            "order {order} exceeds the numerically minimal order: σ_{order} = {sk:.3e} \
             against σ_1 = {:.3e}",
            hsv[0]
        )));
    }
    let s_inv_half: Vec<f64> = hsv[..order].iter().map(|s| 1.0 / s.sqrt()).collect();
    let u1 = sr.u.columns(0, order).into_owned();
    let v1 = sr.v_t.rows(0, order).transpose();
    let mut tl = u1.transpose() * sr.lo.transpose();
    let mut tr = &sr.lc * v1;
    for (i, s) in s_inv_half.iter().enumerate() {
        tl.row_mut(i).scale_mut(*s);
        tr.column_mut(i).scale_mut(*s);
    }
    let ar = &tl * sys.a() * &tr;
    let br = &tl * sys.b();
    let cr = sys.c() * &tr;
    let reduced = StateSpace::new(ar, br, cr, sys.d().clone())?;
    Ok(BalancedTruncation {
        reduced,
        hankel_singular_values: hsv,
        error_bound,
    })
}

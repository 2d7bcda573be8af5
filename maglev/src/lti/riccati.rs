//! Continuous algebraic Riccati equation `Aᵀ X + X A − X G X + Q = 0`,
//! stabilising solution.
//!
//! Method: the Hamiltonian `[A −G; −Q −Aᵀ]` is balanced (exact diagonal
//! similarity), brought to complex Schur form, its stable eigenvalues are
//! moved to the front, and `X = U₂ U₁⁻¹` from the leading Schur vectors
//! (Laub). Newton steps `(A − G X)ᵀ Δ + Δ (A − G X) = −R(X)` then polish
//! the solution, and the relative residual is checked: the shaped bearing
//! plants (gains of 1e4, poles from 0.06 to 8000 rad/s) make the raw Schur
//! solution lose digits that one or two Newton steps recover.
//!
//! From [`SDA_MIN_ORDER`] states on (the bearing's 12-state shaped plants,
//! the Hadamard design's 288), the structure-preserving doubling algorithm
//! ([`super::doubling`]: LU factorisations and products only, on the
//! symplectically scaled Hamiltonian) gives the first solution instead,
//! polished by the same Newton steps (their Lyapunov equations by the
//! squared Smith iteration from [`LYAPUNOV_DOUBLING_MIN_ORDER`] states) and
//! held to the same residual and closed-loop checks; should it fail them,
//! the Schur method runs as for a small equation.

use nalgebra::DMatrix;

use super::doubling;
use super::error::{check_finite, dim_err, LtiError, Result};
use super::linalg::{self, ComplexSchur};
use super::lyap::lyapunov_doubling_from;

/// Residual above which a solution is refused (relative to the size of the
/// terms of the equation).
pub const CARE_TOLERANCE: f64 = 1e-8;

/// Stabilising solution of a CARE with its quality figures.
#[derive(Debug, Clone)]
pub struct CareSolution {
    /// Symmetric stabilising solution.
    pub x: DMatrix<f64>,
    /// `‖R(X)‖_F / (‖Aᵀ X‖_F + ‖X A‖_F + ‖X G X‖_F + ‖Q‖_F)`.
    pub residual: f64,
    /// Largest real part of the eigenvalues of `A − G X` (negative).
    pub closed_loop_abscissa: f64,
    /// Newton refinement steps taken.
    pub newton_steps: usize,
}

/// `Aᵀ X + X A − X B R⁻¹ Bᵀ X + Q = 0` (SciPy's `solve_continuous_are(a, b,
/// q, r)`), `R` symmetric positive definite.
pub fn care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<CareSolution> {
    let n = a.nrows();
    let m = b.ncols();
    if b.nrows() != n || r.shape() != (m, m) {
        return Err(dim_err(
            "Riccati equation",
            format!(
                "A is {}x{}, B is {}x{}, R is {}x{}",
                a.nrows(),
                a.ncols(),
                b.nrows(),
                b.ncols(),
                r.nrows(),
                r.ncols()
            ),
        ));
    }
    check_finite("B of the Riccati equation", b)?;
    check_finite("R of the Riccati equation", r)?;
    let chol = r.clone().cholesky().ok_or_else(|| {
        LtiError::InvalidParameter("R of the Riccati equation is not positive definite".into())
    })?;
    let g = b * chol.solve(&b.transpose());
    care_general(a, &g, q)
}

/// `Aᵀ X + X A − X G X + Q = 0` with `G`, `Q` symmetric (positive
/// semidefinite for the usual existence theory).
pub fn care_general(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<CareSolution> {
    let n = a.nrows();
    if a.ncols() != n || g.shape() != (n, n) || q.shape() != (n, n) {
        return Err(dim_err(
            "Riccati equation",
            format!(
                "A is {}x{}, G is {}x{}, Q is {}x{}",
                a.nrows(),
                a.ncols(),
                g.nrows(),
                g.ncols(),
                q.nrows(),
                q.ncols()
            ),
        ));
    }
    check_finite("A of the Riccati equation", a)?;
    check_finite("G of the Riccati equation", g)?;
    check_finite("Q of the Riccati equation", q)?;
    if n == 0 {
        return Ok(CareSolution {
            x: DMatrix::zeros(0, 0),
            residual: 0.0,
            closed_loop_abscissa: f64::NEG_INFINITY,
            newton_steps: 0,
        });
    }
    let mut g = g.clone();
    let mut q = q.clone();
    linalg::symmetrize(&mut g);
    linalg::symmetrize(&mut q);

    // Large equations: doubling first (LU factorisations and products only);
    // its refined solution is taken when it passes the checks below, else
    // the Schur method decides.
    let mut best: Option<CareSolution> = None;
    let mut first_err: Option<LtiError> = None;
    if n >= SDA_MIN_ORDER {
        // Below the doubling order of the Lyapunov steps, Newton steps are
        // cheap and the Schur method affordable: the solution is polished
        // to the residual the Schur method reaches at these orders (1e-14
        // to 1e-13 on the bearing's shaped plants), and taken only if it
        // gets near it.
        let (target, accept) = if n >= LYAPUNOV_DOUBLING_MIN_ORDER {
            (SDA_TARGET, CARE_TOLERANCE)
        } else {
            (SMALL_SDA_TARGET, SDA_TARGET)
        };
        match sda_solution(a, &g, &q).and_then(|x0| refine(a, &g, &q, x0, target)) {
            Ok(sol) => {
                if sol.residual <= accept && sol.closed_loop_abscissa < 0.0 {
                    return Ok(sol);
                }
            }
            Err(e) => first_err = Some(e),
        }
    }
    // Balanced and unbalanced Hamiltonian each give a candidate; the one with
    // the smaller residual after refinement wins. Balancing nearly always
    // helps, but Parlett–Reinsch can hurt when small entries matter.
    for balanced in [true, false] {
        match schur_solution(a, &g, &q, balanced).and_then(|x0| refine(a, &g, &q, x0, SCHUR_TARGET))
        {
            Ok(sol) => {
                let better = best.as_ref().is_none_or(|b| sol.residual < b.residual);
                if better {
                    best = Some(sol);
                }
                if best.as_ref().is_some_and(|b| b.residual < 1e-13) {
                    break;
                }
            }
            Err(e) => {
                if first_err.is_none() {
                    first_err = Some(e);
                }
            }
        }
    }
    let Some(sol) = best else {
        return Err(first_err
            .unwrap_or_else(|| LtiError::NoStabilizingSolution("Schur method failed".into())));
    };
    if sol.closed_loop_abscissa.is_nan() || sol.closed_loop_abscissa >= 0.0 {
        return Err(LtiError::NoStabilizingSolution(format!(
            "A - G X has an eigenvalue with real part {:.3e}",
            sol.closed_loop_abscissa
        )));
    }
    if sol.residual.is_nan() || sol.residual > CARE_TOLERANCE {
        return Err(LtiError::RiccatiInaccurate {
            residual: sol.residual,
            tolerance: CARE_TOLERANCE,
        });
    }
    Ok(sol)
}

/// Order from which [`care_general`] tries the doubling algorithm before the
/// Schur method. At 12 states (the bearing's shaped plants) doubling and its
/// Newton steps take about 0.17 ms, the Schur method 0.4–1 ms (its ordered
/// complex Schur form, Newton steps, and at times the unbalanced retry);
/// below 8 both are cheap, and the small rigs' equations keep the Schur
/// method.
pub const SDA_MIN_ORDER: usize = 8;

/// Order from which the Newton steps solve their Lyapunov equations by the
/// squared Smith iteration instead of Bartels–Stewart: below it the n×n
/// Schur form is cheaper than the squarings a stiff spectrum needs.
pub const LYAPUNOV_DOUBLING_MIN_ORDER: usize = 64;

/// The doubling algorithm ([`doubling::care_sda`]) on the Hamiltonian
/// scaled by an exact symplectic diagonal similarity `diag(D⁻¹, D)`
/// (powers of two, from Parlett–Reinsch balancing of the Hamiltonian):
/// `A' = D⁻¹AD`, `G' = D⁻¹GD⁻¹`, `Q' = DQD`, `X = D⁻¹X'D⁻¹`.
fn sda_solution(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let h = hamiltonian(a, g, q);
    let (_, dh) = linalg::balance(&h);
    let d: Vec<f64> = (0..n)
        .map(|i| (0.5 * (dh[i] / dh[n + i]).log2()).round().exp2())
        .collect();
    let as_ = DMatrix::from_fn(n, n, |i, j| a[(i, j)] * d[j] / d[i]);
    let gs = DMatrix::from_fn(n, n, |i, j| g[(i, j)] / (d[i] * d[j]));
    let qs = DMatrix::from_fn(n, n, |i, j| q[(i, j)] * d[i] * d[j]);
    let xs = doubling::care_sda(&as_, &gs, &qs)?;
    let mut x = DMatrix::from_fn(n, n, |i, j| xs[(i, j)] / (d[i] * d[j]));
    linalg::symmetrize(&mut x);
    Ok(x)
}

/// `[A −G; −Q −Aᵀ]`.
fn hamiltonian(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    h
}

/// Laub's Schur method on the (optionally balanced) Hamiltonian.
fn schur_solution(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
    balanced: bool,
) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let h = hamiltonian(a, g, q);
    let (hb, d) = if balanced {
        linalg::balance(&h)
    } else {
        (h.clone(), nalgebra::DVector::from_element(2 * n, 1.0))
    };
    let hnorm = hb.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let mut s = ComplexSchur::new(linalg::to_complex(&hb))?;
    let ev = s.eigenvalues();
    // Eigenvalues on (or numerically at) the imaginary axis: no stabilising
    // solution. Relative to each eigenvalue: a defective pair on the axis
    // (e.g. an uncontrollable oscillator) splits by about √ε ≈ 1.5e-8, so
    // damping below 1e-7 counts as "on the axis".
    if let Some(bad) = ev
        .iter()
        .find(|z| z.re.abs() <= 1e-7 * z.norm() + 1e-14 * hnorm || !z.re.is_finite())
    {
        return Err(LtiError::NoStabilizingSolution(format!(
            "the Hamiltonian has an eigenvalue on the imaginary axis ({:.6e}{:+.6e}i): \
             (A, B) not stabilisable or (Q, A) has an undetectable mode on the axis",
            bad.re, bad.im
        )));
    }
    let k = s.reorder(|z| z.re < 0.0);
    if k != n {
        return Err(LtiError::NoStabilizingSolution(format!(
            "the Hamiltonian has {k} stable eigenvalues, {n} needed"
        )));
    }
    // Invariant subspace of H is D·U(:, 0..n).
    let mut u1 = s.z.view((0, 0), (n, n)).into_owned();
    let mut u2 = s.z.view((n, 0), (n, n)).into_owned();
    for i in 0..n {
        for j in 0..n {
            u1[(i, j)] *= d[i];
            u2[(i, j)] *= d[n + i];
        }
    }
    // X = U₂ U₁⁻¹  ⇔  U₁ᵀ Xᵀ = U₂ᵀ.
    let xt = linalg::solve_c(
        &u1.transpose(),
        &u2.transpose(),
        "U1 block of the stable invariant subspace",
    )
    .map_err(|_| {
        LtiError::NoStabilizingSolution(
            "the stable invariant subspace has a singular U1 block".into(),
        )
    })?;
    let xc = xt.transpose();
    let mut x = xc.map(|v| v.re);
    linalg::symmetrize(&mut x);
    Ok(x)
}

pub(crate) fn residual_matrix(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> (DMatrix<f64>, f64) {
    let atx = a.transpose() * x;
    let xa = x * a;
    let xgx = x * g * x;
    let mut r = &atx + &xa - &xgx + q;
    linalg::symmetrize(&mut r);
    let scale = linalg::fro(&atx) + linalg::fro(&xa) + linalg::fro(&xgx) + linalg::fro(q);
    let rel = if scale > 0.0 {
        linalg::fro(&r) / scale
    } else {
        linalg::fro(&r)
    };
    (r, rel)
}

/// The Newton correction `F Δ + Δ Fᵀ + R = 0`: by the squared Smith
/// iteration on large equations (an inexact correction still contracts the
/// residual, and each step is checked), else by Bartels–Stewart.
fn newton_lyapunov(f: &DMatrix<f64>, r: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    lyapunov_doubling_from(f, r, LYAPUNOV_DOUBLING_MIN_ORDER)
}

/// Relative residual below which a doubling solution is not polished: SDA
/// lands at 3e-13…1e-12 on the bearing's equations (the Schur method at
/// 1e-9 and worse, hence its Newton steps to 1e-14), and a Newton step costs
/// half an SDA solve.
const SDA_TARGET: f64 = 1e-11;
/// Relative residual the Schur method's solutions are polished to.
const SCHUR_TARGET: f64 = 1e-14;
/// Relative residual a doubling solution below
/// [`LYAPUNOV_DOUBLING_MIN_ORDER`] states is polished to.
const SMALL_SDA_TARGET: f64 = 1e-12;

/// Newton–Kleinman polishing until the relative residual is below `target`
/// (or stops falling); keeps the best iterate.
fn refine(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
    x0: DMatrix<f64>,
    target: f64,
) -> Result<CareSolution> {
    let (mut r, mut rel) = residual_matrix(a, g, q, &x0);
    if !rel.is_finite() {
        return Err(LtiError::NoStabilizingSolution(
            "the initial solution overflowed".into(),
        ));
    }
    let mut x = x0;
    let mut steps = 0;
    for _ in 0..6 {
        if rel < target {
            break;
        }
        let ac = a - g * &x;
        // (A − G X)ᵀ Δ + Δ (A − G X) + R = 0.
        let Ok(delta) = newton_lyapunov(&ac.transpose(), &r) else {
            break;
        };
        let mut xn = &x + delta;
        linalg::symmetrize(&mut xn);
        let (rn, reln) = residual_matrix(a, g, q, &xn);
        if reln.is_nan() || reln >= rel {
            break;
        }
        x = xn;
        r = rn;
        rel = reln;
        steps += 1;
    }
    let ac = a - g * &x;
    let abscissa = linalg::eigenvalues(&ac)?
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    Ok(CareSolution {
        x,
        residual: rel,
        closed_loop_abscissa: abscissa,
        newton_steps: steps,
    })
}

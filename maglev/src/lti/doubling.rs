//! Doubling iterations that need only LU factorisations and matrix
//! products (blocked, through faer): the structure-preserving doubling
//! algorithm (SDA) for the continuous Riccati equation and the squared
//! Smith iteration for the continuous Lyapunov equation.
//!
//! Why: the Schur method reduces the 2n×2n Hamiltonian to ordered Schur
//! form, and the Hadamard design solves a dozen Riccati equations of order
//! 288 (Hamiltonians of 576); each doubling step here costs about 14.7 n³
//! flops on n×n matrices (three products, two products with a symmetric
//! result formed by halves, one LU, two solves with n columns), all but
//! the LU split over two threads, and 9 steps converge for the bearing. Both
//! iterations converge quadratically once the Cayley-transformed spectrum
//! is inside the unit disc; their answers are polished by Newton steps and
//! checked by the caller ([`super::riccati`]), which keeps the residual and
//! closed-loop checks of the Schur method.
//!
//! SDA (Chu, Fan, Lin 2005): with `A_p = A − pI`, `W = A_pᵀ + Q A_p⁻¹ G`,
//! `E₀ = I + 2p W⁻ᵀ`, `G₀ = 2p A_p⁻¹ G W⁻¹`, `H₀ = 2p W⁻¹ Q A_p⁻¹`, then
//! `E ← E (I + G H)⁻¹ E`, `G ← G + E (I + G H)⁻¹ G Eᵀ`,
//! `H ← H + Eᵀ H (I + G H)⁻¹ E`; `H → X` (stabilising solution of
//! `AᵀX + XA − XGX + Q = 0`) and `E → 0`.

use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Accum, Mat, Par, Scale};
use nalgebra::DMatrix;

use super::error::{LtiError, Result};
use super::linalg::{from_faer, to_faer};

/// Steps after which a doubling iteration is abandoned.
const MAX_STEPS: usize = 60;

fn symmetrize(m: &mut Mat<f64>) {
    let n = m.nrows();
    for j in 0..n {
        for i in j + 1..n {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}

/// Order from which a doubling step splits its work over two threads: below
/// it, starting a thread costs more than the half step it would take.
const PARALLEL_MIN_ORDER: usize = 64;

/// Runs `here` on this thread and `there` on a second one, when `parallel`
/// and one can be started (else after `here`), and returns both results.
fn both<A, B: Send>(
    parallel: bool,
    here: impl FnOnce() -> A,
    there: impl FnOnce() -> B + Send,
) -> (A, B) {
    if !parallel {
        return (here(), there());
    }
    let slot = std::sync::Mutex::new(Some(there));
    let take = || {
        slot.lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
            .map(|f| f())
    };
    std::thread::scope(|s| {
        let spawned = std::thread::Builder::new()
            .name("sda".into())
            .spawn_scoped(s, take);
        let a = here();
        let b = match spawned {
            Ok(h) => h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
            Err(_) => None,
        };
        // Not run on a thread of its own (none could be started): run here.
        let b = b.or_else(take);
        (
            a,
            b.unwrap_or_else(|| unreachable!("`there` runs exactly once")),
        )
    })
}

/// `dst ← dst + lhs · rhs`.
fn add_product(dst: faer::MatMut<'_, f64>, lhs: faer::MatRef<'_, f64>, rhs: faer::MatRef<'_, f64>) {
    faer::linalg::matmul::matmul(dst, Accum::Add, lhs, rhs, 1.0, Par::Seq);
}

/// [`add_product`] by the two halves of `dst`'s columns, on two threads
/// when `parallel`.
fn add_product_by_halves(
    dst: &mut Mat<f64>,
    lhs: faer::MatRef<'_, f64>,
    rhs: faer::MatRef<'_, f64>,
    parallel: bool,
) {
    let (n, half) = (rhs.ncols(), rhs.ncols() / 2);
    let (left, right) = dst.as_mut().split_at_col_mut(half);
    both(
        parallel,
        || add_product(left, lhs, rhs.subcols(0, half)),
        || add_product(right, lhs, rhs.subcols(half, n - half)),
    );
}

/// `dst ← dst + lhs · rhs` where the sum is known to be symmetric: the
/// lower half is computed, the upper half copied from it.
fn add_lower_product(dst: &mut Mat<f64>, lhs: faer::MatRef<'_, f64>, rhs: faer::MatRef<'_, f64>) {
    triangular::matmul(
        dst.as_mut(),
        BlockStructure::TriangularLower,
        Accum::Add,
        lhs,
        BlockStructure::Rectangular,
        rhs,
        BlockStructure::Rectangular,
        1.0,
        Par::Seq,
    );
    let n = dst.nrows();
    for j in 0..n {
        for i in j + 1..n {
            dst[(j, i)] = dst[(i, j)];
        }
    }
}

fn finite(m: &Mat<f64>) -> bool {
    m.col_iter().all(|c| c.iter().all(|v| v.is_finite()))
}

fn not_converged(what: &str, steps: usize) -> LtiError {
    LtiError::NoConvergence {
        what: what.into(),
        iterations: steps,
    }
}

/// LU-based inverse of `m`; refuses a singular or overflowing one.
fn inverse(m: &Mat<f64>, what: &str) -> Result<Mat<f64>> {
    let inv = m.partial_piv_lu().inverse();
    if finite(&inv) {
        Ok(inv)
    } else {
        Err(LtiError::Singular {
            what: what.into(),
            detail: "LU factorisation has a zero pivot or the inverse overflowed".into(),
        })
    }
}

/// A Cayley shift for `A`: the geometric mean of `|det A|^{1/n}` (the
/// geometric mean of the eigenvalue moduli) and `‖A‖_F/√n` (their root mean
/// square for a normal `A`, an upper bound otherwise). The bearing's shaped
/// plants have moduli from 0.06 to 8000 rad/s: this lands near 1000, where
/// SDA needs 8–10 steps; the plain geometric mean (≈ 180) needs 12, a shift
/// of 30 needs 11 and one from the extreme moduli (≈ 20) 19.
fn shift(a: &Mat<f64>) -> Result<f64> {
    let n = a.nrows();
    let lu = a.partial_piv_lu();
    let u = lu.U();
    let log_det: f64 = (0..n).map(|i| u[(i, i)].abs().ln()).sum();
    let geo = (log_det / n as f64).exp();
    let rms = a.norm_l2() / (n as f64).sqrt();
    let p = (geo * rms).sqrt();
    if p.is_finite() && p > 0.0 {
        Ok(p)
    } else {
        Err(LtiError::Singular {
            what: "A of the doubling iteration".into(),
            detail: format!("no usable Cayley shift (|det A|^(1/n) {geo:.3e}, ‖A‖_F/√n {rms:.3e})"),
        })
    }
}

/// SDA for `AᵀX + XA − XGX + Q = 0` (`G`, `Q` symmetric, any definiteness):
/// the stabilising solution, unrefined. Errors if a step meets a singular
/// matrix or the iteration does not settle in [`MAX_STEPS`] steps.
pub(crate) fn care_sda(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let a = to_faer(a);
    let g = to_faer(g);
    let q = to_faer(q);
    let eye = Mat::<f64>::identity(n, n);
    let p = shift(&a)?;
    let ap = &a - Scale(p) * &eye;
    let api = inverse(&ap, "A − pI of the doubling iteration")?;
    let w = ap.transpose() + &q * (&api * &g);
    let wi = inverse(&w, "Aₚᵀ + Q Aₚ⁻¹ G of the doubling iteration")?;
    let mut e = &eye + Scale(2.0 * p) * wi.transpose();
    let mut gk = Scale(2.0 * p) * (&api * (&g * &wi));
    let mut hk = Scale(2.0 * p) * (&wi * (&q * &api));
    symmetrize(&mut gk);
    symmetrize(&mut hk);
    let parallel = n >= PARALLEL_MIN_ORDER;
    for step in 0..MAX_STEPS {
        // I + G H.
        let mut m = eye.clone();
        add_product_by_halves(&mut m, gk.as_ref(), hk.as_ref(), parallel);
        let lu = m.partial_piv_lu();
        // Eᵀ H (I + G H)⁻¹ E as Eᵀ (H Y₁) (H (I + G H)⁻¹ = (I + H G)⁻¹ H,
        // G and H symmetric); both updates are symmetric, so only their
        // lower halves are formed (half the flops), then mirrored.
        let ((y1, hn), gn) = both(
            parallel,
            || {
                let y1 = lu.solve(&e);
                let mut hn = hk.clone();
                add_lower_product(&mut hn, e.transpose(), (&hk * &y1).as_ref());
                (y1, hn)
            },
            || {
                let y2 = lu.solve(&gk);
                let mut gn = gk.clone();
                add_lower_product(&mut gn, (&e * &y2).as_ref(), e.transpose());
                gn
            },
        );
        let mut en = Mat::<f64>::zeros(n, n);
        add_product_by_halves(&mut en, e.as_ref(), y1.as_ref(), parallel);
        if !(finite(&hn) && finite(&gn) && finite(&en)) {
            return Err(not_converged(
                "structure-preserving doubling (a step overflowed: I + G H singular)",
                step + 1,
            ));
        }
        let change = (&hn - &hk).norm_l2();
        let size = hn.norm_l2();
        let e_size = en.norm_l2();
        hk = hn;
        gk = gn;
        e = en;
        if change <= 1e-15 * size || e_size * e_size <= 1e-17 {
            return Ok(from_faer(hk.as_ref()));
        }
    }
    Err(not_converged("structure-preserving doubling", MAX_STEPS))
}

/// Squared Smith iteration for `A X + X Aᵀ + Q = 0`, `A` stable (unbalanced:
/// the caller scales). `A_d = (pI − A)⁻¹(pI + A)`,
/// `X₀ = 2p (pI − A)⁻¹ Q (pI − A)⁻ᵀ`, `X ← X + A_d X A_dᵀ`, `A_d ← A_d²`.
pub(crate) fn lyapunov_smith(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let a = to_faer(a);
    let q = to_faer(q);
    let eye = Mat::<f64>::identity(n, n);
    let p = shift(&a)?;
    let mi = inverse(
        &(Scale(p) * &eye - &a),
        "pI − A of the Smith iteration (A not stable?)",
    )?;
    let mut ad = &mi * (Scale(p) * &eye + &a);
    let mut x = Scale(2.0 * p) * (&mi * (&q * mi.transpose()));
    for step in 0..MAX_STEPS {
        let inc = &ad * (&x * ad.transpose());
        x = &x + &inc;
        let size = ad.norm_l2();
        if !(finite(&x) && size.is_finite()) {
            return Err(not_converged(
                "squared Smith iteration (overflow: A not stable?)",
                step + 1,
            ));
        }
        if size * size <= 1e-17 || inc.norm_l2() <= 1e-17 * x.norm_l2() {
            symmetrize(&mut x);
            return Ok(from_faer(x.as_ref()));
        }
        ad = &ad * &ad;
    }
    Err(not_converged("squared Smith iteration", MAX_STEPS))
}

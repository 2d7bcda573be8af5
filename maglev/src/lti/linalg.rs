//! Dense eigenvalue machinery: a complex Schur decomposition (Hessenberg
//! reduction, single-shift QR with Wilkinson and exceptional shifts), the
//! swap of adjacent Schur eigenvalues, balancing, and small helpers.
//!
//! Why not `nalgebra::Schur`: it has no exceptional shifts (it may not
//! converge, and `Schur::new` then loops for ever), its deflation test fails
//! for zero diagonals, and it cannot reorder eigenvalues, which the Schur
//! method for Riccati equations needs.

use nalgebra::{Complex, DMatrix, DVector};

use super::error::{LtiError, Result};

pub type C64 = Complex<f64>;

/// `|re| + |im|`, the cheap modulus LAPACK uses in its convergence tests.
#[inline]
fn abs1(z: C64) -> f64 {
    z.re.abs() + z.im.abs()
}

pub(crate) fn to_complex(m: &DMatrix<f64>) -> DMatrix<C64> {
    m.map(|v| C64::new(v, 0.0))
}

/// Plane rotation `G = [c s; -conj(s) c]` with `G [x; y] = [r; 0]`.
#[inline]
fn givens(x: C64, y: C64) -> (f64, C64) {
    let ax = x.norm();
    let ay = y.norm();
    if ay == 0.0 {
        return (1.0, C64::new(0.0, 0.0));
    }
    if ax == 0.0 {
        return (0.0, C64::new(1.0, 0.0));
    }
    let nrm = ax.hypot(ay);
    let c = ax / nrm;
    let s = (x / ax) * y.conj() / nrm;
    (c, s)
}

/// Rows `i`, `i+1` of `m`, columns `cols`: `[ri; rj] <- G [ri; rj]`.
/// (Column-major: the two entries of each column are adjacent.)
#[inline]
fn rot_rows(m: &mut DMatrix<C64>, i: usize, c: f64, s: C64, cols: std::ops::Range<usize>) {
    let nr = m.nrows();
    let sc = s.conj();
    let data = m.as_mut_slice();
    for j in cols {
        let base = i + j * nr;
        if let [a, b] = &mut data[base..base + 2] {
            let (x, y) = (*a, *b);
            *a = x * c + s * y;
            *b = y * c - sc * x;
        }
    }
}

/// Columns `k`, `k+1` of `m`, rows `rows`: `[ck ck1] <- [ck ck1] G^*`.
#[inline]
fn rot_cols(m: &mut DMatrix<C64>, k: usize, c: f64, s: C64, rows: std::ops::Range<usize>) {
    let nr = m.nrows();
    let sc = s.conj();
    let data = m.as_mut_slice();
    let (left, right) = data.split_at_mut((k + 1) * nr);
    let ck = &mut left[k * nr..(k + 1) * nr];
    let ck1 = &mut right[..nr];
    for i in rows {
        let (x, y) = (ck[i], ck1[i]);
        ck[i] = x * c + sc * y;
        ck1[i] = y * c - s * x;
    }
}

/// Complex Schur form `A = Z T Z^*` with `T` upper triangular and `Z`
/// unitary.
#[derive(Debug, Clone)]
pub struct ComplexSchur {
    pub t: DMatrix<C64>,
    pub z: DMatrix<C64>,
}

impl ComplexSchur {
    /// Decomposes `a` (complex, square). Errors if the QR iteration does not
    /// converge (it always has in practice; the guard keeps a bad input from
    /// hanging a process).
    pub fn new(a: DMatrix<C64>) -> Result<Self> {
        let (t, z) = schur_impl(a, true)?;
        Ok(ComplexSchur { t, z })
    }

    pub fn eigenvalues(&self) -> Vec<C64> {
        (0..self.t.nrows()).map(|i| self.t[(i, i)]).collect()
    }

    /// Swaps the eigenvalues at `k` and `k+1` (LAPACK `ztrexc`), keeping
    /// `A = Z T Z^*`.
    pub fn swap(&mut self, k: usize) {
        let n = self.t.nrows();
        if k + 1 >= n {
            return;
        }
        let t11 = self.t[(k, k)];
        let t22 = self.t[(k + 1, k + 1)];
        if t11 == t22 {
            return;
        }
        let (c, s) = givens(self.t[(k, k + 1)], t22 - t11);
        if k + 2 < n {
            rot_rows(&mut self.t, k, c, s, k + 2..n);
        }
        rot_cols(&mut self.t, k, c, s, 0..k);
        self.t[(k, k)] = t22;
        self.t[(k + 1, k + 1)] = t11;
        rot_cols(&mut self.z, k, c, s, 0..n);
    }

    /// Moves every eigenvalue for which `select` holds to the leading
    /// positions, keeping relative order; returns how many were moved.
    pub fn reorder(&mut self, select: impl Fn(C64) -> bool) -> usize {
        let n = self.t.nrows();
        let mut next = 0;
        for i in 0..n {
            if select(self.t[(i, i)]) {
                let mut k = i;
                while k > next {
                    self.swap(k - 1);
                    k -= 1;
                }
                next += 1;
            }
        }
        next
    }
}

/// Hessenberg reduction then shifted QR; with `want_z` the full Schur form
/// (whole rows/columns updated) and its vectors, else eigenvalues only.
fn schur_impl(a: DMatrix<C64>, want_z: bool) -> Result<(DMatrix<C64>, DMatrix<C64>)> {
    let n = a.nrows();
    if n != a.ncols() {
        return Err(super::error::dim_err(
            "Schur decomposition",
            "matrix is not square",
        ));
    }
    if a.iter().any(|v| !v.re.is_finite() || !v.im.is_finite()) {
        return Err(LtiError::NonFinite {
            what: "matrix given to the eigenvalue solver".into(),
        });
    }
    if n == 0 {
        return Ok((a, DMatrix::zeros(0, 0)));
    }
    if n == 1 {
        return Ok((a, DMatrix::identity(1, 1)));
    }
    let hess = nalgebra::Hessenberg::new(a);
    let (q, mut h) = hess.unpack();
    let mut z = if want_z { q } else { DMatrix::zeros(0, 0) };
    for j in 0..n {
        for i in j + 2..n {
            h[(i, j)] = C64::new(0.0, 0.0);
        }
    }
    let hnorm = h.iter().map(|v| abs1(*v)).fold(0.0, f64::max);
    if hnorm == 0.0 {
        if !want_z {
            return Ok((h, z));
        }
        return Ok((h, z));
    }
    let eps = f64::EPSILON;
    let small = f64::MIN_POSITIVE * (n as f64 / eps);
    let itmax = 30 * n.max(10);
    let mut ihi = n - 1;
    let mut its = 0usize;
    let mut total = 0usize;
    loop {
        // Find the lowest negligible subdiagonal in the active block.
        let mut l = ihi;
        while l > 0 {
            let sub = abs1(h[(l, l - 1)]);
            if sub <= small {
                break;
            }
            let mut tst = abs1(h[(l - 1, l - 1)]) + abs1(h[(l, l)]);
            if tst == 0.0 {
                tst = hnorm;
            }
            if sub <= eps * tst {
                break;
            }
            l -= 1;
        }
        if l > 0 {
            h[(l, l - 1)] = C64::new(0.0, 0.0);
        }
        if l == ihi {
            // One eigenvalue converged.
            if ihi == 0 {
                break;
            }
            ihi -= 1;
            its = 0;
            continue;
        }
        its += 1;
        total += 1;
        if total > itmax {
            return Err(LtiError::NoConvergence {
                what: "complex Schur QR iteration".into(),
                iterations: total,
            });
        }
        // Shift.
        let mu = if its.is_multiple_of(10) {
            // Exceptional shift breaks cycles the Wilkinson shift can fall into.
            h[(ihi, ihi)] + C64::new(0.75 * h[(ihi, ihi - 1)].re.abs(), 0.0)
        } else {
            let a11 = h[(ihi - 1, ihi - 1)];
            let a12 = h[(ihi - 1, ihi)];
            let a21 = h[(ihi, ihi - 1)];
            let a22 = h[(ihi, ihi)];
            let p = (a11 - a22) * 0.5;
            let bc = a12 * a21;
            let disc = (p * p + bc).sqrt();
            let denom = if (p.conj() * disc).re >= 0.0 {
                p + disc
            } else {
                p - disc
            };
            if denom.norm() > 0.0 {
                a22 - bc / denom
            } else {
                a22
            }
        };
        // Implicit single-shift QR sweep on rows/cols l..=ihi.
        let (row_end, col_start) = if want_z { (n, 0) } else { (ihi + 1, l) };
        for k in l..ihi {
            let (x, y) = if k == l {
                (h[(l, l)] - mu, h[(l + 1, l)])
            } else {
                (h[(k, k - 1)], h[(k + 1, k - 1)])
            };
            let (c, s) = givens(x, y);
            let first_col = if k == l { l } else { k - 1 };
            rot_rows(&mut h, k, c, s, first_col..row_end);
            if k > l {
                h[(k + 1, k - 1)] = C64::new(0.0, 0.0);
            }
            let last_row = (k + 2).min(ihi);
            rot_cols(&mut h, k, c, s, col_start..last_row + 1);
            if want_z {
                rot_cols(&mut z, k, c, s, 0..n);
            }
        }
    }
    for j in 0..n {
        for i in j + 1..n {
            h[(i, j)] = C64::new(0.0, 0.0);
        }
    }
    Ok((h, z))
}

/// Parlett–Reinsch balancing: returns `(D⁻¹ A D, d)`. Powers of two, so the
/// similarity is exact; it evens out row and column norms, which the
/// eigenvalue accuracy of badly scaled plants (gains of 1e4, poles from
/// 0.06 to 8000 rad/s) depends on.
pub fn balance(a: &DMatrix<f64>) -> (DMatrix<f64>, DVector<f64>) {
    let n = a.nrows();
    let mut m = a.clone();
    let mut d = DVector::from_element(n, 1.0);
    if n == 0 {
        return (m, d);
    }
    let radix = 2.0f64;
    for _sweep in 0..100 {
        let mut converged = true;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += m[(j, i)] * m[(j, i)];
                    r += m[(i, j)] * m[(i, j)];
                }
            }
            let mut c = c.sqrt();
            let mut r = r.sqrt();
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c * c + r * r;
            let mut f = 1.0;
            while c < r / radix {
                c *= radix;
                r /= radix;
                f *= radix;
            }
            while c >= r * radix {
                c /= radix;
                r *= radix;
                f /= radix;
            }
            if c * c + r * r < 0.95 * s {
                converged = false;
                d[i] *= f;
                for j in 0..n {
                    m[(j, i)] *= f;
                    m[(i, j)] /= f;
                }
            }
        }
        if converged {
            break;
        }
    }
    (m, d)
}

/// State scaling `d` that balances the system matrix `[A B; C 0]` with only
/// the states scaled (`A' = D⁻¹AD`, `B' = D⁻¹B`, `C' = CD`, as MATLAB's
/// `ssbal`): Hamiltonians formed from the scaled system are symplectically
/// similar to the original ones but far better scaled (the bearing's loops
/// give ‖H‖ ≈ 1e17 unscaled).
pub fn balance_system(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> DVector<f64> {
    let n = a.nrows();
    let mut m = a.clone();
    let mut bb = b.clone();
    let mut cc = c.clone();
    let mut d = DVector::from_element(n, 1.0);
    let radix = 2.0f64;
    for _sweep in 0..100 {
        let mut converged = true;
        for i in 0..n {
            let mut col = cc.column(i).norm_squared();
            let mut row = bb.row(i).norm_squared();
            for j in 0..n {
                if j != i {
                    col += m[(j, i)] * m[(j, i)];
                    row += m[(i, j)] * m[(i, j)];
                }
            }
            let mut col = col.sqrt();
            let mut row = row.sqrt();
            if col == 0.0 || row == 0.0 {
                continue;
            }
            let s = col * col + row * row;
            let mut f = 1.0;
            while col < row / radix {
                col *= radix;
                row /= radix;
                f *= radix;
            }
            while col >= row * radix {
                col /= radix;
                row *= radix;
                f /= radix;
            }
            if col * col + row * row < 0.95 * s {
                converged = false;
                d[i] *= f;
                for j in 0..n {
                    m[(j, i)] *= f;
                    m[(i, j)] /= f;
                }
                cc.column_mut(i).scale_mut(f);
                bb.row_mut(i).unscale_mut(f);
            }
        }
        if converged {
            break;
        }
    }
    d
}

/// Eigenvalues of a real matrix, computed on its balanced form and sorted by
/// real part then imaginary part (a stable order for tests and reports).
/// Small matrices go through the complex QR above; from
/// [`BLOCKED_EIGEN_MIN`] on, faer's blocked real Schur reduction (multishift
/// QR with aggressive early deflation), 10–30 times faster at the 288–576
/// orders of the Hadamard design.
pub fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<C64>> {
    if a.nrows() != a.ncols() {
        return Err(super::error::dim_err("eigenvalues", "matrix is not square"));
    }
    super::error::check_finite("matrix given to eigenvalues", a)?;
    let (b, _) = balance(a);
    let ev: Vec<C64> = if b.nrows() >= BLOCKED_EIGEN_MIN {
        to_faer(&b)
            .eigenvalues()
            .map_err(|_| LtiError::NoConvergence {
                what: "real Schur QR iteration (faer)".into(),
                iterations: 0,
            })?
            .into_iter()
            .map(|z| C64::new(z.re, z.im))
            .collect()
    } else {
        let (t, _) = schur_impl(to_complex(&b), false)?;
        (0..t.nrows()).map(|i| t[(i, i)]).collect()
    };
    if ev.iter().any(|z| !(z.re.is_finite() && z.im.is_finite())) {
        return Err(LtiError::NonFinite {
            what: "eigenvalues computed".into(),
        });
    }
    Ok(conjugate_pairs(ev))
}

/// Order from which [`eigenvalues`] uses the blocked real Schur reduction,
/// and [`symmetric_eigen`] faer's blocked tridiagonalisation.
pub const BLOCKED_EIGEN_MIN: usize = 40;

/// Eigenvalues and orthonormal eigenvectors (columns) of a symmetric
/// matrix. Below [`BLOCKED_EIGEN_MIN`], nalgebra's unblocked reduction;
/// from it on, faer's blocked one (its lower triangle), 5–10 times faster
/// at the 288 states of the Hadamard design's Riccati solutions.
pub fn symmetric_eigen(m: &DMatrix<f64>) -> Result<(Vec<f64>, DMatrix<f64>)> {
    let n = m.nrows();
    if n >= BLOCKED_EIGEN_MIN {
        let e = to_faer(m)
            .self_adjoint_eigen(faer::Side::Lower)
            .map_err(|_| no_symmetric_convergence())?;
        let s = e.S().column_vector();
        Ok(((0..n).map(|i| s[i]).collect(), from_faer(e.U())))
    } else {
        let e = nalgebra::SymmetricEigen::try_new(m.clone(), f64::EPSILON, 10_000)
            .ok_or_else(no_symmetric_convergence)?;
        Ok((e.eigenvalues.iter().copied().collect(), e.eigenvectors))
    }
}

/// The eigenvalues of [`symmetric_eigen`] alone, in no particular order.
pub fn symmetric_eigenvalues(m: &DMatrix<f64>) -> Result<Vec<f64>> {
    if m.nrows() >= BLOCKED_EIGEN_MIN {
        to_faer(m)
            .self_adjoint_eigenvalues(faer::Side::Lower)
            .map_err(|_| no_symmetric_convergence())
    } else {
        Ok(nalgebra::SymmetricEigen::new(m.clone())
            .eigenvalues
            .iter()
            .copied()
            .collect())
    }
}

fn no_symmetric_convergence() -> LtiError {
    LtiError::NoConvergence {
        what: "symmetric eigendecomposition".into(),
        iterations: 10_000,
    }
}

/// `m` as a faer matrix (both column-major; a copy).
pub(crate) fn to_faer(m: &DMatrix<f64>) -> faer::Mat<f64> {
    faer::Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// A faer matrix as an nalgebra one (a copy).
pub(crate) fn from_faer(m: faer::MatRef<'_, f64>) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// Eigenvalues of a real matrix come in conjugate pairs; rounding breaks
/// the symmetry slightly. Pair them up (each eigenvalue with positive
/// imaginary part with the nearest conjugate of one with negative), make
/// each pair exact, zero tiny imaginary parts, and sort.
fn conjugate_pairs(ev: Vec<C64>) -> Vec<C64> {
    let mut real = Vec::new();
    let mut pos = Vec::new();
    let mut neg = Vec::new();
    for v in ev {
        if v.im.abs() <= 1e-14 * v.norm() {
            real.push(C64::new(v.re, 0.0));
        } else if v.im > 0.0 {
            pos.push(v);
        } else {
            neg.push(v);
        }
    }
    let mut out = real;
    for p in pos {
        let best = neg
            .iter()
            .enumerate()
            .map(|(i, q)| (i, (q.conj() - p).norm()))
            .min_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal));
        match best {
            Some((i, _)) => {
                let q = neg.swap_remove(i);
                let m = (p + q.conj()) * 0.5;
                out.push(m);
                out.push(m.conj());
            }
            None => out.push(p),
        }
    }
    out.extend(neg);
    sort_eigs(&mut out);
    out
}

pub(crate) fn sort_eigs(ev: &mut [C64]) {
    ev.sort_by(|x, y| {
        x.re.partial_cmp(&y.re)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(x.im.partial_cmp(&y.im).unwrap_or(std::cmp::Ordering::Equal))
    });
}

/// Solves `A X = B` by LU; `what` names `A` in the error.
pub(crate) fn solve(a: &DMatrix<f64>, b: &DMatrix<f64>, what: &str) -> Result<DMatrix<f64>> {
    let lu = a.clone().lu();
    let x = lu.solve(b).ok_or_else(|| LtiError::Singular {
        what: what.to_string(),
        detail: "LU factorisation has a zero pivot".into(),
    })?;
    if x.iter().all(|v| v.is_finite()) {
        Ok(x)
    } else {
        Err(LtiError::Singular {
            what: what.to_string(),
            detail: "solution overflowed".into(),
        })
    }
}

pub(crate) fn solve_c(a: &DMatrix<C64>, b: &DMatrix<C64>, what: &str) -> Result<DMatrix<C64>> {
    let lu = a.clone().lu();
    let x = lu.solve(b).ok_or_else(|| LtiError::Singular {
        what: what.to_string(),
        detail: "LU factorisation has a zero pivot".into(),
    })?;
    if x.iter().all(|v| v.re.is_finite() && v.im.is_finite()) {
        Ok(x)
    } else {
        Err(LtiError::Singular {
            what: what.to_string(),
            detail: "solution overflowed".into(),
        })
    }
}

/// Largest singular value of a complex matrix.
pub(crate) fn sigma_max_c(m: &DMatrix<C64>) -> Result<f64> {
    if m.is_empty() {
        return Ok(0.0);
    }
    let svd = nalgebra::SVD::try_new(m.clone(), false, false, f64::EPSILON, 10_000).ok_or(
        LtiError::NoConvergence {
            what: "singular value decomposition".into(),
            iterations: 10_000,
        },
    )?;
    Ok(svd.singular_values.iter().cloned().fold(0.0, f64::max))
}

/// All singular values of a complex matrix, largest first (for σ-plots).
pub fn singular_values(m: &DMatrix<C64>) -> Result<Vec<f64>> {
    if m.is_empty() {
        return Ok(vec![]);
    }
    let svd = nalgebra::SVD::try_new(m.clone(), false, false, f64::EPSILON, 10_000).ok_or(
        LtiError::NoConvergence {
            what: "singular value decomposition".into(),
            iterations: 10_000,
        },
    )?;
    let mut s: Vec<f64> = svd.singular_values.iter().cloned().collect();
    s.sort_by(|a, b| b.partial_cmp(a).unwrap_or(std::cmp::Ordering::Equal));
    Ok(s)
}

/// Frobenius norm, named for readability at the call sites.
pub(crate) fn fro(m: &DMatrix<f64>) -> f64 {
    m.norm()
}

pub(crate) fn symmetrize(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    for i in 0..n {
        for j in i + 1..n {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schur_reconstructs_and_reorders() {
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                1.0, 2.0, 0.5, -1.0, -3.0, 0.2, 1.0, 0.0, 0.0, 4.0, -2.0, 1.0, 1.0, 0.0, 0.3, -0.5,
            ],
        );
        let mut s = ComplexSchur::new(to_complex(&a)).unwrap();
        let back = &s.z * &s.t * s.z.adjoint();
        assert!((back - to_complex(&a)).norm() < 1e-12);
        let k = s.reorder(|z| z.re < 0.0);
        let back = &s.z * &s.t * s.z.adjoint();
        assert!((back - to_complex(&a)).norm() < 1e-12);
        for i in 0..4 {
            assert_eq!(s.t[(i, i)].re < 0.0, i < k);
            for j in 0..i {
                assert_eq!(s.t[(i, j)].norm(), 0.0);
            }
        }
    }

    #[test]
    fn permutation_matrix_converges() {
        // The cyclic permutation is the textbook case where shifted QR
        // without exceptional shifts stalls.
        let mut a = DMatrix::zeros(5, 5);
        for i in 0..5 {
            a[((i + 1) % 5, i)] = 1.0;
        }
        let ev = eigenvalues(&a).unwrap();
        for v in ev {
            assert!((v.norm() - 1.0).abs() < 1e-12);
        }
    }
}

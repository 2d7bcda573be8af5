//! Continuous Lyapunov and Sylvester equations by the Bartels–Stewart
//! method on complex Schur forms (triangular, so the back-substitution needs
//! no 2×2 blocks).

use nalgebra::DMatrix;

use super::error::{check_finite, dim_err, LtiError, Result};
use super::linalg::{self, ComplexSchur, C64};

/// Solves `A X + X Aᵀ + Q = 0` (the control convention: the controllability
/// gramian is `lyapunov(A, B Bᵀ)`). SciPy's `solve_continuous_lyapunov(a, q)`
/// solves `A X + X Aᴴ = q`, i.e. this with `Q = −q`.
pub fn lyapunov(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    if a.ncols() != n || q.shape() != (n, n) {
        return Err(dim_err(
            "Lyapunov equation",
            format!(
                "A is {}x{}, Q is {}x{}",
                a.nrows(),
                a.ncols(),
                q.nrows(),
                q.ncols()
            ),
        ));
    }
    check_finite("A of the Lyapunov equation", a)?;
    check_finite("Q of the Lyapunov equation", q)?;
    if n == 0 {
        return Ok(DMatrix::zeros(0, 0));
    }
    let (ab, dsc) = linalg::balance(a);
    // A = D Ab D⁻¹: with X = D Y D, Ab Y + Y Abᵀ + D⁻¹ Q D⁻¹ = 0.
    let mut qb = q.clone();
    for i in 0..n {
        for j in 0..n {
            qb[(i, j)] /= dsc[i] * dsc[j];
        }
    }
    let s = ComplexSchur::new(linalg::to_complex(&ab))?;
    let u = &s.z;
    let cmat = -(u.adjoint() * linalg::to_complex(&qb) * u);
    let t = &s.t;
    // T Y + Y Tᴴ = C, solved from the bottom-right corner. Row sums run
    // over transposed copies so that every inner product is contiguous.
    let scale = t.iter().map(|v| v.norm()).fold(0.0, f64::max).max(1e-300);
    let tt = t.transpose();
    let mut y = DMatrix::<C64>::zeros(n, n);
    let mut yt = DMatrix::<C64>::zeros(n, n);
    for j in (0..n).rev() {
        for i in (0..n).rev() {
            let mut acc = cmat[(i, j)];
            {
                let ti = &tt.as_slice()[i * n..(i + 1) * n];
                let yj = &y.as_slice()[j * n..(j + 1) * n];
                for k in i + 1..n {
                    acc -= ti[k] * yj[k];
                }
                let yi = &yt.as_slice()[i * n..(i + 1) * n];
                let tj = &tt.as_slice()[j * n..(j + 1) * n];
                for k in j + 1..n {
                    acc -= yi[k] * tj[k].conj();
                }
            }
            let den = t[(i, i)] + t[(j, j)].conj();
            if den.norm() <= 1e2 * f64::EPSILON * scale {
                return Err(LtiError::Singular {
                    what: "Lyapunov operator".into(),
                    detail: format!(
                        "eigenvalues {} and {} of A are symmetric about the imaginary axis",
                        t[(i, i)],
                        t[(j, j)]
                    ),
                });
            }
            let v = acc / den;
            y[(i, j)] = v;
            yt[(j, i)] = v;
        }
    }
    let xc = u * y * u.adjoint();
    let mut x = xc.map(|v| v.re);
    for i in 0..n {
        for j in 0..n {
            x[(i, j)] *= dsc[i] * dsc[j];
        }
    }
    linalg::symmetrize(&mut x);
    Ok(x)
}

/// [`lyapunov_doubling`] from `min_order` states (falling back to
/// [`lyapunov`] when it fails), [`lyapunov`] below: the one size switch
/// of the gramians and of the Riccati solver's Newton steps.
pub(crate) fn lyapunov_doubling_from(
    a: &DMatrix<f64>,
    q: &DMatrix<f64>,
    min_order: usize,
) -> Result<DMatrix<f64>> {
    if a.nrows() >= min_order {
        if let Ok(x) = lyapunov_doubling(a, q) {
            return Ok(x);
        }
    }
    lyapunov(a, q)
}

/// [`lyapunov`] by the squared Smith iteration ([`super::doubling`]) on the
/// balanced `A`: blocked products instead of a Schur form, for large stable
/// `A`. Its accuracy is that of a sum of powers of the Cayley transform
/// (worse than Bartels–Stewart for strongly non-normal `A`): the Riccati
/// solver uses it for Newton corrections, whose residual it checks.
pub fn lyapunov_doubling(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    if a.ncols() != n || q.shape() != (n, n) {
        return Err(dim_err(
            "Lyapunov equation",
            format!(
                "A is {}x{}, Q is {}x{}",
                a.nrows(),
                a.ncols(),
                q.nrows(),
                q.ncols()
            ),
        ));
    }
    check_finite("A of the Lyapunov equation", a)?;
    check_finite("Q of the Lyapunov equation", q)?;
    if n == 0 {
        return Ok(DMatrix::zeros(0, 0));
    }
    let (ab, dsc) = linalg::balance(a);
    let qb = DMatrix::from_fn(n, n, |i, j| q[(i, j)] / (dsc[i] * dsc[j]));
    let y = super::doubling::lyapunov_smith(&ab, &qb)?;
    let mut x = DMatrix::from_fn(n, n, |i, j| y[(i, j)] * dsc[i] * dsc[j]);
    linalg::symmetrize(&mut x);
    Ok(x)
}

/// Solves `A X + X B = C` (real, any sizes that fit). Unique when `A` and
/// `−B` share no eigenvalue.
pub fn sylvester(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let (n, m) = (a.nrows(), b.nrows());
    if a.ncols() != n || b.ncols() != m || c.shape() != (n, m) {
        return Err(dim_err(
            "Sylvester equation",
            format!(
                "A is {}x{}, B is {}x{}, C is {}x{}",
                a.nrows(),
                a.ncols(),
                b.nrows(),
                b.ncols(),
                c.nrows(),
                c.ncols()
            ),
        ));
    }
    check_finite("A of the Sylvester equation", a)?;
    check_finite("B of the Sylvester equation", b)?;
    check_finite("C of the Sylvester equation", c)?;
    if n == 0 || m == 0 {
        return Ok(DMatrix::zeros(n, m));
    }
    let sa = ComplexSchur::new(linalg::to_complex(a))?;
    let sb = ComplexSchur::new(linalg::to_complex(b))?;
    let (ta, u) = (&sa.t, &sa.z);
    let (tb, v) = (&sb.t, &sb.z);
    let cc = u.adjoint() * linalg::to_complex(c) * v;
    let scale = ta
        .iter()
        .chain(tb.iter())
        .map(|z| z.norm())
        .fold(0.0, f64::max)
        .max(1e-300);
    let mut y = DMatrix::<C64>::zeros(n, m);
    // TA Y + Y TB = CC: columns left to right, rows bottom up.
    for j in 0..m {
        for i in (0..n).rev() {
            let mut acc = cc[(i, j)];
            for k in i + 1..n {
                acc -= ta[(i, k)] * y[(k, j)];
            }
            for k in 0..j {
                acc -= y[(i, k)] * tb[(k, j)];
            }
            let den = ta[(i, i)] + tb[(j, j)];
            if den.norm() <= 1e2 * f64::EPSILON * scale {
                return Err(LtiError::Singular {
                    what: "Sylvester operator".into(),
                    detail: format!(
                        "A has eigenvalue {} and B has {}: A and -B share an eigenvalue",
                        ta[(i, i)],
                        tb[(j, j)]
                    ),
                });
            }
            y[(i, j)] = acc / den;
        }
    }
    Ok((u * y * v.adjoint()).map(|z| z.re))
}

//! Hadamard-weighted H∞-Frobenius loop shaping (thesis seed 002, §2.3.1,
//! §4.1–4.2, appendix C; van Diggelen & Glover 1992/1994) and the reduction
//! of the controller it yields by balanced truncation. The plant, the
//! compensators and the weight are the caller's: [`hadamard_loop_shaping`]
//! takes them as arguments. The numbers quoted below are those of the
//! thesis's magnetic bearing, a 24-state shaped plant with 4 inputs and 4
//! outputs.
//!
//! The problem: find `K` stabilising the generalised plant `G` with
//! `‖W ∘ F_l(G, K)‖∞F ≤ γ`. With the Youla parametrisation built on two
//! stabilising gains `F0`, `H0` (the matrix `J`), every stabilising
//! controller is `K = F_l(J, Q)` and the closed loop is affine in `Q`:
//! `T = T11 + T12 Q T21`. Vectorising, `W̄ vec T = W̄ vec T11 +
//! W̄ (T21ᵀ ⊗ T12) vec Q`, a system with one disturbance input `w̄` and the
//! vector `q = vec Q` (16 entries for a 4×4 plant) as control: the
//! Kronecker plant `Ḡ` (288 states for a 24-state, 4×4 shaped plant). Its
//! measurement is `w̄` itself (`C̄2 = 0`, `D̄21 = 1`) and `Ā` is stable, so
//! (2.22) is a *full-information* H∞ problem: its filter Riccati equation
//! has the solution `Y = 0`, one Riccati equation per `γ` remains, and the
//! central `q` rebuilds the state of `Ḡ` by running a copy of it driven by
//! `w̄` and its own output.
//!
//! The γ-iteration: with `R = D̄ᵀD̄ − diag(γ²I, 0)` the `γ`-dependence of the
//! Riccati equation is a rank-`m1` term scaled by `μ = 1/(γ² − γ0²)`
//! (`γ0 = σ̄(D̄⊥ᵀ D̄11)`, below which no `q` exists). The stabilising solution
//! `X(μ)` grows with `μ` and, for the bearing, leaves the positive
//! semidefinite cone by one eigenvalue escaping to `+∞` (and returning from
//! `−∞`): `f(μ) = (μ − μref)/λ(X − Xref)` of the eigenvalue of largest
//! modulus is smooth through the optimum and, for the bearing, linear in `μ`
//! to about 1 % over `γ ∈ [11, 50]`. A safeguarded secant (regula falsi with
//! the Illinois modification, bisection only when a Riccati equation has no
//! stabilising solution) therefore lands next to the root; each step then
//! aims a quarter of the tolerance past the model's root, so that the next
//! one closes the bracket. With the default relative tolerance 1e-3 that is
//! 5–10 Riccati equations for α = 0…100 from γ = 25 (reference, two points
//! for the first secant, the rest in the bracket). The regula-falsi point
//! is accepted up to 1e-6 of the bracket's width from either end: the root
//! lies within 1 % of the infeasible end of the first bracket, so a guard
//! refusing steps within 2 % of an end would reject the secant point every
//! time and reduce the iteration to bisection (13–17 Riccati equations from
//! γ = 100). Every Riccati solution keeps its residual check.
//!
//! Realisation of `K_h`: `Q = vec⁻¹(q)` has 4 copies of the 288 states of
//! `q` (one per input), `K_h = F_l(J, Q)` the 24 of `J` more: 1176 states,
//! and `K = Cpre K_h Cpost` 1188, as the thesis says. That realisation is
//! far from minimal (`q` has one input, `I₄ ⊗` repeats its poles). The
//! Hankel singular values and the balanced truncation are computed on
//! `K_h,m = F_l(J, vec⁻¹(q_m))` with `q_m` the balanced truncation of `q` to
//! its numerical order (all Hankel singular values above
//! [`HadamardSettings::q_hsv_tolerance`] · σ₁, default 1e-8 ≈ √ε, since the
//! gramians come from Lyapunov solutions and values below √ε·σ₁ are
//! rounding): `‖q − q_m‖∞ ≤ 2 Σ_tail` and
//! `‖Q − Q_m‖∞ ≤ ‖q − q_m‖∞` (the Frobenius norm of `vec⁻¹` is the 2-norm),
//! and Hankel singular values move by at most the H∞ change of the system
//! (`|σ_i(G) − σ_i(G')| ≤ ‖G − G'‖_H ≤ ‖G − G'‖∞`), so the leading values
//! and the truncation are those of the 1176-state `K_h` to that accuracy;
//! the difference of `K_h,m` and `K_h` is also measured on a frequency grid
//! (evaluating `K_h = F_l(J, Q)` pointwise from `q`) and reported.
//!
//! The cut of `q` and the state scaling (checked at γ = 1.01–1.2 γopt): the
//! 1176-state `K_h` is stable (for α = 10 no pole right of −1, its
//! eigenvalues computed in full), and so is `q`. On an unscaled realisation
//! the Lyapunov solutions of `q` have a noise floor near 1e-6·σ₁ (a plateau
//! of Hankel values ≈ 5e-6); states kept under it are rounding, and a cut
//! there (1e-10·σ₁) gives a "balanced truncation" `q_m` that is itself
//! unstable, whose unstable poles `vec⁻¹` repeats 4-fold in `K_h,m` (pole
//! +11.9, or +0.03…+500 depending on γ and the cut, for α = 10, 100). The
//! same noise makes `K_h`'s Hankel values from the 9th on move with the cut
//! (σ₉ at α = 0: 0.27…1.04). Hence
//! (1) `q` and `K_h,m` are given an exact power-of-two diagonal state
//! scaling before their gramians are formed (σ₉…σ₁₄ then agree to 7
//! digits for every cut 1e-6…1e-8, and σ₁…σ₁₈ lie within 2 % of python's
//! full-order `K_h`, whose γ is 3e-4 lower);
//! (2) the cut is `q_hsv_tolerance` = 1e-8 and, should `q_m` or `K_h,m`
//! still have an unstable pole, moves up a decade at a time to at most
//! [`Q_HSV_TOLERANCE_MAX`] = 1e-5 (reported as `q_hsv_cut`, with
//! `q_truncation_bound` and `kh_realisation_error`; for α = 0, 10, 100 the
//! cut stays at 1e-8: `q_m` of order 10, 34, 45, `K_h,m` of 64, 160, 204
//! with Bartels–Stewart gramians; the squared Smith gramians used from 64
//! states on resolve the values near the cut differently, and α = 100 gives
//! `K_h,m` of 188, the leading Hankel values and margins unchanged to the
//! printed digits). The
//! margin (2.28) of the full design never depends on the cut (it comes from
//! the affine closed loop). `γ = 1.01 γopt` ([`DEFAULT_GAMMA_FACTOR`]) gives
//! stable `K_h,m` for α = 0, 10, 100, and margins within 1 % of Table 4.2
//! (a larger factor costs margin: α = 0 falls to 0.1379 at 1.05 γopt).
//! With `K_h,m` stable, the balanced truncation applies to all of it (no
//! split into stable and unstable parts).
//!
//! The full-order margin (2.28) is evaluated from the affine closed loop
//! `T11 + T12 Q T21` (the 288-state closed loop of `Ḡ` with `q`, reshaped
//! to 8×8 at each frequency) without forming `K_h`: a logarithmic grid and
//! golden-section refinement of the largest peaks. Positive feedback
//! `u = K y` throughout, as in the thesis.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use super::discretize::c2d_zoh;
use super::error::{check_finite, dim_err, LtiError, Result};
use super::grid::{golden_max_log, local_maxima_by_height, log_grid};
use super::linalg::{self, C64};
use super::loopshape::{ncf_margin, shape_plant};
use super::reduce::{balanced_truncation, Balancer};
use super::riccati::{care, care_general, CareSolution};
use super::robustness::rga_number;
use super::ss::{FreqEvaluator, StateSpace};

/// Generalised plant (2.20) with `D22 = 0`:
/// `ẋ = A x + B1 w + B2 u`, `z = C1 x + D11 w + D12 u`, `y = C2 x + D21 w`.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneralizedPlant {
    pub a: DMatrix<f64>,
    pub b1: DMatrix<f64>,
    pub b2: DMatrix<f64>,
    pub c1: DMatrix<f64>,
    pub c2: DMatrix<f64>,
    pub d11: DMatrix<f64>,
    pub d12: DMatrix<f64>,
    pub d21: DMatrix<f64>,
}

impl GeneralizedPlant {
    /// Checks the dimensions and entries.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        a: DMatrix<f64>,
        b1: DMatrix<f64>,
        b2: DMatrix<f64>,
        c1: DMatrix<f64>,
        c2: DMatrix<f64>,
        d11: DMatrix<f64>,
        d12: DMatrix<f64>,
        d21: DMatrix<f64>,
    ) -> Result<Self> {
        let n = a.nrows();
        let (m1, m2, p1, p2) = (b1.ncols(), b2.ncols(), c1.nrows(), c2.nrows());
        let ok = a.ncols() == n
            && b1.nrows() == n
            && b2.nrows() == n
            && c1.ncols() == n
            && c2.ncols() == n
            && d11.shape() == (p1, m1)
            && d12.shape() == (p1, m2)
            && d21.shape() == (p2, m1);
        if !ok {
            return Err(dim_err(
                "generalised plant",
                format!(
                    "A {:?}, B1 {:?}, B2 {:?}, C1 {:?}, C2 {:?}, D11 {:?}, D12 {:?}, D21 {:?}",
                    a.shape(),
                    b1.shape(),
                    b2.shape(),
                    c1.shape(),
                    c2.shape(),
                    d11.shape(),
                    d12.shape(),
                    d21.shape()
                ),
            ));
        }
        for (name, m) in [
            ("A", &a),
            ("B1", &b1),
            ("B2", &b2),
            ("C1", &c1),
            ("C2", &c2),
            ("D11", &d11),
            ("D12", &d12),
            ("D21", &d21),
        ] {
            check_finite(&format!("{name} of the generalised plant"), m)?;
        }
        Ok(GeneralizedPlant {
            a,
            b1,
            b2,
            c1,
            c2,
            d11,
            d12,
            d21,
        })
    }

    /// (4.6) for a strictly proper shaped plant `Ps` (`p` outputs, `m`
    /// inputs): inputs `[d1 d2 u1]`, outputs
    /// `[u1 y1 y1]`, `y1 = d1 + Ps (d2 + u1)`. `F_l(G, K)` is then the
    /// four-block map `[K; I](I − Ps K)⁻¹ [I Ps]` of (2.28).
    pub fn loop_shaping(ps: &StateSpace) -> Result<Self> {
        if ps.is_discrete() {
            return Err(LtiError::Unsupported(
                "Hadamard synthesis of a discrete plant".into(),
            ));
        }
        if ps.d().iter().any(|v| *v != 0.0) {
            return Err(LtiError::Unsupported(
                "generalised plant (4.6) of a shaped plant with feed-through (D22 ≠ 0)".into(),
            ));
        }
        let (n, p, m) = (ps.nstates(), ps.noutputs(), ps.ninputs());
        let mut b1 = DMatrix::zeros(n, p + m);
        b1.view_mut((0, p), (n, m)).copy_from(ps.b());
        let mut c1 = DMatrix::zeros(m + p, n);
        c1.view_mut((m, 0), (p, n)).copy_from(ps.c());
        let mut d11 = DMatrix::zeros(m + p, p + m);
        d11.view_mut((m, 0), (p, p))
            .copy_from(&DMatrix::identity(p, p));
        let mut d12 = DMatrix::zeros(m + p, m);
        d12.view_mut((0, 0), (m, m))
            .copy_from(&DMatrix::identity(m, m));
        let mut d21 = DMatrix::zeros(p, p + m);
        d21.view_mut((0, 0), (p, p))
            .copy_from(&DMatrix::identity(p, p));
        GeneralizedPlant::new(
            ps.a().clone(),
            b1,
            ps.b().clone(),
            c1,
            ps.c().clone(),
            d11,
            d12,
            d21,
        )
    }

    pub fn nstates(&self) -> usize {
        self.a.nrows()
    }
    /// `(p1, m1, p2, m2)`: sizes of z, w, y, u.
    pub fn sizes(&self) -> (usize, usize, usize, usize) {
        (
            self.c1.nrows(),
            self.b1.ncols(),
            self.c2.nrows(),
            self.b2.ncols(),
        )
    }
}

/// The stabilising gains of the parametrisation `J`: `A + B2 F0` and
/// `A + H0 C2` stable.
#[derive(Debug, Clone)]
pub struct Parametrisation {
    pub f0: DMatrix<f64>,
    pub h0: DMatrix<f64>,
    /// Largest real part of the eigenvalues of `A + B2 F0`, `A + H0 C2`.
    pub abscissa_f0: f64,
    pub abscissa_h0: f64,
    /// Relative residuals of the two Riccati equations that gave them.
    pub residual_f0: f64,
    pub residual_h0: f64,
}

/// `F0 = −B2ᵀ X`, `H0 = −Z C2ᵀ` from the LQ / Kalman Riccati equations
/// `AᵀX + XA − X B2 B2ᵀ X + C2ᵀC2 = 0` and its dual. For the loop-shaping
/// plant (4.6) these are the normalised-coprime-factor equations (2.12–2.13)
/// of `Ps`, so `T12`, `T21` are built on normalised coprime factors and the
/// `K0 = F_l(J, 0)` is the observer-based LQG controller of `Ps`.
/// (The optimal `γ` does not depend on the choice; the realisation's
/// conditioning does.)
pub fn lq_parametrisation(gp: &GeneralizedPlant) -> Result<Parametrisation> {
    let (m2, p2) = (gp.b2.ncols(), gp.c2.nrows());
    let xs = care(
        &gp.a,
        &gp.b2,
        &(gp.c2.transpose() * &gp.c2),
        &DMatrix::identity(m2, m2),
    )?;
    let zs = care(
        &gp.a.transpose(),
        &gp.c2.transpose(),
        &(&gp.b2 * gp.b2.transpose()),
        &DMatrix::identity(p2, p2),
    )?;
    let f0 = -(gp.b2.transpose() * &xs.x);
    let h0 = -(&zs.x * gp.c2.transpose());
    let abscissa_f0 = abscissa(&(&gp.a + &gp.b2 * &f0))?;
    let abscissa_h0 = abscissa(&(&gp.a + &h0 * &gp.c2))?;
    Ok(Parametrisation {
        f0,
        h0,
        abscissa_f0,
        abscissa_h0,
        residual_f0: xs.residual,
        residual_h0: zs.residual,
    })
}

fn abscissa(a: &DMatrix<f64>) -> Result<f64> {
    Ok(linalg::eigenvalues(a)?
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max))
}

/// `vec`: columns stacked (2.21).
fn vec_of(m: &DMatrix<f64>) -> DVector<f64> {
    DVector::from_column_slice(m.as_slice())
}

/// `Ḡ` of §2.3.1 with `C̄2 = 0`, `[D̄21 D̄22] = [1 0]`. The unweighted
/// output matrices are kept with the weight `w̄ = vec W` so that the same
/// dynamics serve the weighted synthesis and the unweighted margin.
#[derive(Debug, Clone)]
pub struct KroneckerPlant {
    pub a: DMatrix<f64>,
    pub b1: DMatrix<f64>,
    pub b2: DMatrix<f64>,
    /// Unweighted `C̄1`, `D̄11`, `D̄12` (`W̄ = I`).
    pub c1: DMatrix<f64>,
    pub d11: DMatrix<f64>,
    pub d12: DMatrix<f64>,
    /// `vec W` (diagonal of `W̄`).
    pub wbar: DVector<f64>,
    /// `(p1, m1, p2, m2)` of the generalised plant.
    pub sizes: (usize, usize, usize, usize),
}

/// Builds `Ḡ` (§2.3.1):
/// `Ā = [(A + H0C2)ᵀ ⊗ I_p1, C2ᵀ ⊗ (C1 + D12F0); 0, I_p2 ⊗ (A + B2F0)]`,
/// `B̄1 = [vec C1; vec(−H0)]`, `B̄2 = [C2ᵀ ⊗ D12; I_p2 ⊗ B2]`,
/// `C̄1 = W̄[(B1 + H0D21)ᵀ ⊗ I_p1, D21ᵀ ⊗ (C1 + D12F0)]`, `D̄11 = W̄ vec D11`,
/// `D̄12 = W̄(D21ᵀ ⊗ D12)`. (The thesis prints the first block of `Ā`
/// without the transpose; its A.6 and the Kronecker identity
/// `vec(T12 Q T21) = (T21ᵀ ⊗ T12) vec Q` need it.)
pub fn kronecker_plant(
    gp: &GeneralizedPlant,
    par: &Parametrisation,
    w: &DMatrix<f64>,
) -> Result<KroneckerPlant> {
    let n = gp.nstates();
    let (p1, m1, p2, m2) = gp.sizes();
    if w.shape() != (p1, m1) {
        return Err(dim_err(
            "Hadamard weight",
            format!("W is {:?}, the closed loop is {p1}x{m1}", w.shape()),
        ));
    }
    if w.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(LtiError::InvalidParameter(
            "Hadamard weight entries must be positive and finite".into(),
        ));
    }
    if par.f0.shape() != (m2, n) || par.h0.shape() != (n, p2) {
        return Err(dim_err(
            "parametrisation",
            format!(
                "F0 is {:?}, H0 is {:?}; need {m2}x{n} and {n}x{p2}",
                par.f0.shape(),
                par.h0.shape()
            ),
        ));
    }
    let ip1 = DMatrix::<f64>::identity(p1, p1);
    let ip2 = DMatrix::<f64>::identity(p2, p2);
    let ah = &gp.a + &par.h0 * &gp.c2;
    let af = &gp.a + &gp.b2 * &par.f0;
    let cf = &gp.c1 + &gp.d12 * &par.f0;
    let (n1, n2) = (n * p1, n * p2);
    let mut a = DMatrix::zeros(n1 + n2, n1 + n2);
    a.view_mut((0, 0), (n1, n1))
        .copy_from(&ah.transpose().kronecker(&ip1));
    a.view_mut((0, n1), (n1, n2))
        .copy_from(&gp.c2.transpose().kronecker(&cf));
    a.view_mut((n1, n1), (n2, n2))
        .copy_from(&ip2.kronecker(&af));
    let mut b1 = DMatrix::zeros(n1 + n2, 1);
    b1.view_mut((0, 0), (n1, 1)).copy_from(&vec_of(&gp.c1));
    b1.view_mut((n1, 0), (n2, 1))
        .copy_from(&vec_of(&(-&par.h0)));
    let mut b2 = DMatrix::zeros(n1 + n2, m2 * p2);
    b2.view_mut((0, 0), (n1, m2 * p2))
        .copy_from(&gp.c2.transpose().kronecker(&gp.d12));
    b2.view_mut((n1, 0), (n2, m2 * p2))
        .copy_from(&ip2.kronecker(&gp.b2));
    let bh = &gp.b1 + &par.h0 * &gp.d21;
    let mut c1 = DMatrix::zeros(p1 * m1, n1 + n2);
    c1.view_mut((0, 0), (p1 * m1, n1))
        .copy_from(&bh.transpose().kronecker(&ip1));
    c1.view_mut((0, n1), (p1 * m1, n2))
        .copy_from(&gp.d21.transpose().kronecker(&cf));
    let d11 = DMatrix::from_column_slice(p1 * m1, 1, vec_of(&gp.d11).as_slice());
    let d12 = gp.d21.transpose().kronecker(&gp.d12);
    Ok(KroneckerPlant {
        a,
        b1,
        b2,
        c1,
        d11,
        d12,
        wbar: vec_of(w),
        sizes: (p1, m1, p2, m2),
    })
}

impl KroneckerPlant {
    pub fn nstates(&self) -> usize {
        self.a.nrows()
    }

    /// The weighted full-information problem (2.22).
    pub fn weighted(&self) -> FullInformation {
        let scale = |m: &DMatrix<f64>| {
            let mut out = m.clone();
            for (i, wi) in self.wbar.iter().enumerate() {
                out.row_mut(i).scale_mut(*wi);
            }
            out
        };
        FullInformation {
            a: self.a.clone(),
            b1: self.b1.clone(),
            b2: self.b2.clone(),
            c1: scale(&self.c1),
            d11: scale(&self.d11),
            d12: scale(&self.d12),
        }
    }

    /// Unweighted `vec T` of the closed loop with `q`: the 64×1 system
    /// `[Ā + B̄2 F̃ | B̄1 + B̄2 L; C̄1 + D̄12 F̃ | D̄11 + D̄12 L]` (the copy of
    /// `Ḡ` inside `q` tracks `Ḡ` exactly, its error states are
    /// uncontrollable from `w̄` and dropped).
    pub fn closed_loop_vec(&self, central: &FiCentral) -> Result<StateSpace> {
        StateSpace::new(
            &self.a + &self.b2 * &central.k_x,
            &self.b1 + &self.b2 * &central.k_w,
            &self.c1 + &self.d12 * &central.k_x,
            &self.d11 + &self.d12 * &central.k_w,
        )
    }
}

/// `T11 = F_l(G, K0)`, the closed loop of the observer-based controller
/// `K0 = F_l(J, 0)`, states `[x; x − x̂]`. `Ḡ` with `u = 0` must reproduce
/// `W̄ vec T11`.
pub fn t11(gp: &GeneralizedPlant, par: &Parametrisation) -> Result<StateSpace> {
    let n = gp.nstates();
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, 0), (n, n))
        .copy_from(&(&gp.a + &gp.b2 * &par.f0));
    a.view_mut((0, n), (n, n)).copy_from(&(-&gp.b2 * &par.f0));
    a.view_mut((n, n), (n, n))
        .copy_from(&(&gp.a + &par.h0 * &gp.c2));
    let m1 = gp.b1.ncols();
    let mut b = DMatrix::zeros(2 * n, m1);
    b.view_mut((0, 0), (n, m1)).copy_from(&gp.b1);
    b.view_mut((n, 0), (n, m1))
        .copy_from(&(&gp.b1 + &par.h0 * &gp.d21));
    let p1 = gp.c1.nrows();
    let mut c = DMatrix::zeros(p1, 2 * n);
    c.view_mut((0, 0), (p1, n))
        .copy_from(&(&gp.c1 + &gp.d12 * &par.f0));
    c.view_mut((0, n), (p1, n)).copy_from(&(-&gp.d12 * &par.f0));
    StateSpace::new(a, b, c, gp.d11.clone())
}

/// A full-information H∞ problem `ẋ = A x + B1 w + B2 u`,
/// `z = C1 x + D11 w + D12 u`, the controller knowing `x` and `w`;
/// `D12` of full column rank.
#[derive(Debug, Clone)]
pub struct FullInformation {
    pub a: DMatrix<f64>,
    pub b1: DMatrix<f64>,
    pub b2: DMatrix<f64>,
    pub c1: DMatrix<f64>,
    pub d11: DMatrix<f64>,
    pub d12: DMatrix<f64>,
}

/// The Riccati solution of a full-information problem at one `γ`.
#[derive(Debug, Clone)]
pub struct FiRiccati {
    pub gamma: f64,
    pub care: CareSolution,
    /// `F = −R⁻¹(BᵀX + DᵀC1)`, rows `[w; u]`.
    pub f: DMatrix<f64>,
    /// `R = DᵀD − diag(γ² I, 0)`, `D = [D11 D12]`.
    pub r: DMatrix<f64>,
    pub x_eig_min: f64,
    pub x_eig_max: f64,
    /// `1/λ` for the eigenvalue `λ` of `X` of largest modulus: positive
    /// and falling to 0 as `γ` falls to `γopt`, negative beyond.
    pub escape: f64,
}

/// The central controller `u = k_x x + k_w w`.
#[derive(Debug, Clone)]
pub struct FiCentral {
    pub k_x: DMatrix<f64>,
    pub k_w: DMatrix<f64>,
    /// Largest real part of the eigenvalues of `A + B2 k_x`.
    pub abscissa: f64,
}

impl FullInformation {
    fn check(&self) -> Result<()> {
        let n = self.a.nrows();
        let (m1, m2, p) = (self.b1.ncols(), self.b2.ncols(), self.c1.nrows());
        let ok = self.a.ncols() == n
            && self.b1.nrows() == n
            && self.b2.nrows() == n
            && self.c1.ncols() == n
            && self.d11.shape() == (p, m1)
            && self.d12.shape() == (p, m2);
        if !ok {
            return Err(dim_err(
                "full-information problem",
                format!(
                    "A {:?}, B1 {:?}, B2 {:?}, C1 {:?}, D11 {:?}, D12 {:?}",
                    self.a.shape(),
                    self.b1.shape(),
                    self.b2.shape(),
                    self.c1.shape(),
                    self.d11.shape(),
                    self.d12.shape()
                ),
            ));
        }
        for (name, m) in [
            ("A", &self.a),
            ("B1", &self.b1),
            ("B2", &self.b2),
            ("C1", &self.c1),
            ("D11", &self.d11),
            ("D12", &self.d12),
        ] {
            check_finite(&format!("{name} of the full-information problem"), m)?;
        }
        let sv = linalg::singular_values(&linalg::to_complex(&self.d12))?;
        let smin = sv.last().copied().unwrap_or(0.0);
        if m2 == 0 || smin <= 1e-12 * sv[0].max(f64::MIN_POSITIVE) {
            return Err(LtiError::InvalidParameter(format!(
                "D12 of the full-information problem must have full column rank \
                 (A.5), smallest singular value {smin:.3e}"
            )));
        }
        Ok(())
    }

    /// `γ0 = σ̄(D⊥ᵀ D11)` with `D⊥` spanning the complement of `range D12`:
    /// no controller achieves `γ ≤ γ0` (the high-frequency limit).
    pub fn gamma_floor(&self) -> Result<f64> {
        self.check()?;
        let p = self.d12.nrows();
        let g = self.d12.transpose() * &self.d12;
        let proj = &self.d12 * linalg::solve(&g, &self.d12.transpose(), "D12ᵀD12")?;
        let m = self.d11.transpose() * (DMatrix::identity(p, p) - proj) * &self.d11;
        let ev = linalg::symmetric_eigenvalues(&m)?;
        Ok(ev.iter().cloned().fold(0.0, f64::max).max(0.0).sqrt())
    }

    /// The Riccati equation `AᵀX + XA + C1ᵀC1 − (XB + C1ᵀD)R⁻¹(BᵀX + DᵀC1) = 0`
    /// at `γ`, `B = [B1 B2]`, stabilising solution with its residual check.
    pub fn riccati(&self, gamma: f64) -> Result<FiRiccati> {
        self.check()?;
        if !gamma.is_finite() || gamma <= 0.0 {
            return Err(LtiError::InvalidParameter(format!(
                "gamma must be positive and finite, got {gamma}"
            )));
        }
        let (m1, m2) = (self.b1.ncols(), self.b2.ncols());
        let n = self.a.nrows();
        let mut b = DMatrix::zeros(n, m1 + m2);
        b.view_mut((0, 0), (n, m1)).copy_from(&self.b1);
        b.view_mut((0, m1), (n, m2)).copy_from(&self.b2);
        let p = self.c1.nrows();
        let mut d = DMatrix::zeros(p, m1 + m2);
        d.view_mut((0, 0), (p, m1)).copy_from(&self.d11);
        d.view_mut((0, m1), (p, m2)).copy_from(&self.d12);
        let mut r = d.transpose() * &d;
        for i in 0..m1 {
            r[(i, i)] -= gamma * gamma;
        }
        let s = self.c1.transpose() * &d;
        let ri = linalg::solve(
            &r,
            &DMatrix::identity(m1 + m2, m1 + m2),
            "R = DᵀD − diag(γ²I, 0) (γ at the floor γ0?)",
        )?;
        let ah = &self.a - &b * &ri * s.transpose();
        let g = &b * &ri * b.transpose();
        let q = self.c1.transpose() * &self.c1 - &s * &ri * s.transpose();
        let sol = care_general(&ah, &g, &q)?;
        let f = -(&ri * (b.transpose() * &sol.x + s.transpose()));
        let ev = linalg::symmetric_eigenvalues(&sol.x)?;
        let x_eig_min = ev.iter().cloned().fold(f64::INFINITY, f64::min);
        let x_eig_max = ev.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let big = if x_eig_max.abs() >= x_eig_min.abs() {
            x_eig_max
        } else {
            x_eig_min
        };
        Ok(FiRiccati {
            gamma,
            care: sol,
            f,
            r,
            x_eig_min,
            x_eig_max,
            escape: 1.0 / big,
        })
    }

    /// Central controller of (2.22) at a feasible `γ` (completing the square:
    /// `u = F2 x − R22⁻¹R21 (w − F1 x)`), and the abscissa of its closed loop.
    pub fn central(&self, ric: &FiRiccati) -> Result<FiCentral> {
        let (m1, m2) = (self.b1.ncols(), self.b2.ncols());
        let f1 = ric.f.rows(0, m1).into_owned();
        let f2 = ric.f.rows(m1, m2).into_owned();
        let r22 = ric.r.view((m1, m1), (m2, m2)).into_owned();
        let r21 = ric.r.view((m1, 0), (m2, m1)).into_owned();
        let k_w = -linalg::solve(&r22, &r21, "R22 = D12ᵀD12")?;
        let k_x = f2 - &k_w * f1;
        let ab = abscissa(&(&self.a + &self.b2 * &k_x))?;
        if ab.is_nan() || ab >= 0.0 {
            return Err(LtiError::Unstable {
                what: "closed loop of the full-information central controller".into(),
                max_real: ab,
            });
        }
        Ok(FiCentral {
            k_x,
            k_w,
            abscissa: ab,
        })
    }

    /// The central `q` as a system from `w` (the measurement of `Ḡ`) to
    /// `u`: a copy of the plant driven by `w` and `u`,
    /// `[A + B2 k_x | B1 + B2 k_w; k_x | k_w]`.
    pub fn controller(&self, c: &FiCentral) -> Result<StateSpace> {
        StateSpace::new(
            &self.a + &self.b2 * &c.k_x,
            &self.b1 + &self.b2 * &c.k_w,
            c.k_x.clone(),
            c.k_w.clone(),
        )
    }
}

/// One step of the γ-iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct GammaStep {
    pub gamma: f64,
    /// `X ⪰ 0` stabilising solution found.
    pub feasible: bool,
    /// `1/λ` of the eigenvalue of largest modulus of `X`, if solved.
    pub escape: Option<f64>,
    /// Relative Riccati residual, if solved.
    pub residual: Option<f64>,
    /// Why the Riccati equation failed, if it did.
    pub failure: Option<String>,
}

/// Result of the γ-iteration.
#[derive(Debug, Clone)]
pub struct GammaSearch {
    /// Smallest feasible `γ` found (an upper bound of the optimum).
    pub gamma_opt: f64,
    /// Largest infeasible `γ` found (a lower bound).
    pub gamma_infeasible: f64,
    /// `γ0`, the floor.
    pub gamma_floor: f64,
    pub steps: Vec<GammaStep>,
}

/// Solves at `gamma`; the escape value is taken on `X − X_ref` (the growth
/// since the first feasible point), whose eigenvalue of largest modulus is
/// the escaping one: `X` itself may have larger eigenvalues that do not
/// move with `γ` (slow, weakly controllable states).
fn classify(
    fi: &FullInformation,
    gamma: f64,
    x_ref: Option<&DMatrix<f64>>,
) -> (GammaStep, Option<DMatrix<f64>>) {
    let solved = fi.riccati(gamma).and_then(|r| {
        let escape = match x_ref {
            Some(xr) => {
                let ev = linalg::symmetric_eigenvalues(&(&r.care.x - xr))?;
                let big = ev
                    .iter()
                    .fold(0.0f64, |a, &v| if v.abs() > a.abs() { v } else { a });
                if big == 0.0 {
                    f64::INFINITY
                } else {
                    1.0 / big
                }
            }
            None => f64::INFINITY,
        };
        Ok((r, escape))
    });
    match solved {
        Ok((r, escape)) => {
            let feasible = r.x_eig_min >= -1e-9 * r.x_eig_max.abs().max(1.0);
            (
                GammaStep {
                    gamma,
                    feasible,
                    escape: Some(escape),
                    residual: Some(r.care.residual),
                    failure: None,
                },
                Some(r.care.x),
            )
        }
        Err(e) => (
            GammaStep {
                gamma,
                feasible: false,
                escape: None,
                residual: None,
                failure: Some(e.to_string()),
            },
            None,
        ),
    }
}

/// γ-iteration for the full-information problem: the smallest `γ` with a
/// stabilising `X ⪰ 0`, to relative accuracy `rtol`, in the variable
/// `μ = 1/(γ² − γ0²)`: regula falsi (Illinois) on the escape function
/// `1/λ(X(μ) − X(μ_ref))` (smooth through the optimum, where one eigenvalue
/// of `X` passes through infinity), bisection where no value is available
/// (a Riccati equation without an accurate stabilising solution).
/// `gamma_start` must be feasible (it is doubled, up to 40 times, until it
/// is). Returns with a bracket `γopt − γinfeasible ≤ rtol·γopt`.
pub fn fi_gamma_search(
    fi: &FullInformation,
    gamma_start: f64,
    rtol: f64,
    max_steps: usize,
) -> Result<GammaSearch> {
    if !(rtol.is_finite() && rtol > 0.0) {
        return Err(LtiError::InvalidParameter(format!(
            "γ-iteration tolerance must be positive, got {rtol}"
        )));
    }
    if !gamma_start.is_finite() {
        return Err(LtiError::InvalidParameter(format!(
            "γ-iteration start must be finite, got {gamma_start}"
        )));
    }
    let g0 = fi.gamma_floor()?;
    let gamma_of = |mu: f64| (g0 * g0 + 1.0 / mu).sqrt();
    let mu_of = |g: f64| 1.0 / (g * g - g0 * g0);
    let mut steps = Vec::new();
    let mut g = gamma_start.max(2.0 * g0).max(1e-6);
    let x_ref = loop {
        let (s, x) = classify(fi, g, None);
        let ok = s.feasible;
        steps.push(s);
        if ok {
            if let Some(x) = x {
                break x;
            }
        }
        if steps.len() >= 40 {
            return Err(LtiError::NoConvergence {
                what: format!("search for a feasible γ (last tried {g:.3e})"),
                iterations: steps.len(),
            });
        }
        g *= 2.0;
    };
    let mu_ref = mu_of(g);
    // Feasible side (μ, f) and infeasible side (μ, f or NaN).
    let mut lo: (f64, f64) = (mu_ref, f64::NAN);
    let mut prev: Option<(f64, f64)> = None;
    let mut hi: Option<(f64, f64)> = None;
    let mut last_side = 0i8;
    let mut forced = false;
    while steps.len() < max_steps {
        if let Some((mh, _)) = hi {
            if gamma_of(lo.0) - gamma_of(mh) <= rtol * gamma_of(lo.0) {
                break;
            }
        }
        let mut mu = match (hi, prev) {
            // The model is nearly linear: the secant through the two latest
            // feasible points first, regula falsi when it leaves the bracket.
            (Some((mh, fh)), Some((m1, f1)))
                if fh.is_nan() && f1.is_finite() && lo.1.is_finite() && f1 != lo.1 && {
                    let m = lo.0 - lo.1 * (lo.0 - m1) / (lo.1 - f1);
                    m > lo.0 && m < mh && (m - lo.0) < 0.5 * (mh - lo.0)
                } =>
            {
                lo.0 - lo.1 * (lo.0 - m1) / (lo.1 - f1)
            }
            (Some((mh, fh)), _) if fh.is_finite() && lo.1.is_finite() => {
                ml_secant(lo.0, lo.1, mh, fh)
            }
            // No value at the infeasible end (X indefinite through another
            // eigenvalue, or no stabilising solution): bisect in log μ, the
            // bracket can span two decades of μ after a long extrapolation.
            (Some((mh, _)), _) => (lo.0 * mh).sqrt(),
            (None, Some((m1, f1))) if f1.is_finite() && lo.1.is_finite() && f1 != lo.1 => {
                lo.0 - lo.1 * (lo.0 - m1) / (lo.1 - f1)
            }
            _ => 2.0 * lo.0,
        };
        match hi {
            Some((mh, fh)) => {
                // Regula falsi may land next to an end (the model is nearly
                // linear and the root often lies close to the infeasible
                // end); bisection only without a usable value.
                let w = mh - lo.0;
                let margin = if fh.is_finite() { 1e-6 } else { 0.02 };
                if !(mu.is_finite() && mu > lo.0 + margin * w && mu < mh - margin * w) {
                    mu = if fh.is_finite() {
                        0.5 * (lo.0 + mh)
                    } else {
                        (lo.0 * mh).sqrt()
                    };
                }
            }
            None => {
                if !(mu.is_finite() && mu > lo.0) {
                    mu = 2.0 * lo.0;
                }
                mu = mu.min(1000.0 * lo.0);
            }
        }
        // Aim to close the bracket: the model's root `γ̂` is accurate to well
        // under `rtol` near the optimum, so step just below it (likely
        // infeasible), then just above the infeasible end (likely feasible,
        // closing the bracket to `0.9 rtol`), or just below the feasible end.
        // A forced step is never taken twice in a row (no creeping).
        let g_est = gamma_of(mu);
        let g_lo = gamma_of(lo.0);
        let tol = rtol * g_lo;
        let mut g_try = g_est;
        let mut this_forced = false;
        if let Some((mh, _)) = hi {
            let g_hi = gamma_of(mh);
            if !forced && g_est - g_hi < 0.5 * tol && g_lo - g_hi > tol {
                g_try = (g_est + 0.25 * tol).min(g_hi + 0.9 * tol);
                this_forced = true;
            } else if !forced && g_lo - g_est < 0.5 * tol && g_lo - g_hi > tol {
                g_try = (g_est - 0.25 * tol).max(g_lo - 0.9 * tol);
                this_forced = true;
            } else {
                g_try = (g_est * (1.0 - 0.25 * rtol)).max(g_hi + 0.05 * (g_est - g_hi));
            }
        } else if !forced && g_lo - g_est < 0.5 * tol {
            g_try = (g_est - 0.25 * tol).max(g_lo - 0.9 * tol);
            this_forced = true;
        } else if g_est < g_lo {
            g_try = g_est * (1.0 - 0.25 * rtol);
        }
        if g_try > g0 && g_try < g_lo && g_try.is_finite() {
            mu = mu_of(g_try);
        } else {
            this_forced = false;
        }
        forced = this_forced;
        let (s, _) = classify(fi, gamma_of(mu), Some(&x_ref));
        // `λ(X − X_ref) ≈ c (μ − μ_ref)/(μ* − μ)` (one escaping direction),
        // so `(μ − μ_ref)/λ` is nearly linear in `μ` with its root at `μ*`.
        let fval = s.escape.map(|f| f * (mu - mu_ref)).unwrap_or(f64::NAN);
        let feasible = s.feasible && fval > 0.0;
        let fval = if fval.is_finite() { fval } else { f64::NAN };
        steps.push(s);
        if feasible {
            prev = Some(lo);
            lo = (mu, fval);
            // Illinois: the side kept twice in a row gets its value halved.
            if last_side == 1 {
                if let Some((mh, fh)) = hi {
                    hi = Some((mh, 0.5 * fh));
                }
            }
            last_side = 1;
        } else {
            let f = if fval < 0.0 { fval } else { f64::NAN };
            hi = Some((mu, f));
            if last_side == -1 && lo.1.is_finite() {
                lo.1 *= 0.5;
            }
            last_side = -1;
        }
    }
    let gamma_opt = gamma_of(lo.0);
    let gamma_infeasible = hi.map(|(m, _)| gamma_of(m)).unwrap_or(g0);
    Ok(GammaSearch {
        gamma_opt,
        gamma_infeasible,
        gamma_floor: g0,
        steps,
    })
}

/// `sys` after the exact diagonal similarity of [`linalg::balance_system`]
/// (powers of two: no rounding).
fn diagonally_scaled(sys: &StateSpace) -> Result<StateSpace> {
    let d = linalg::balance_system(sys.a(), sys.b(), sys.c());
    let n = sys.nstates();
    let a = DMatrix::from_fn(n, n, |i, j| sys.a()[(i, j)] * d[j] / d[i]);
    let b = DMatrix::from_fn(n, sys.ninputs(), |i, j| sys.b()[(i, j)] / d[i]);
    let c = DMatrix::from_fn(sys.noutputs(), n, |i, j| sys.c()[(i, j)] * d[j]);
    StateSpace::new(a, b, c, sys.d().clone())
}

fn ml_secant(ml: f64, fl: f64, mh: f64, fh: f64) -> f64 {
    ml - fl * (mh - ml) / (fh - fl)
}

/// `Q = vec⁻¹(q)`: `q` has one input and `m2·p2` outputs (columns of `Q`
/// stacked); `Q` gets one copy of `q`'s states per input:
/// `[I ⊗ Aq | I ⊗ Bq; [Cq,1 … Cq,p2] | vec⁻¹ Dq]`.
pub fn vec_inverse(q: &StateSpace, m2: usize, p2: usize) -> Result<StateSpace> {
    if q.ninputs() != 1 || q.noutputs() != m2 * p2 {
        return Err(dim_err(
            "vec⁻¹(q)",
            format!("q is {}x{}, need {}x1", q.noutputs(), q.ninputs(), m2 * p2),
        ));
    }
    let r = q.nstates();
    let mut a = DMatrix::zeros(r * p2, r * p2);
    let mut b = DMatrix::zeros(r * p2, p2);
    let mut c = DMatrix::zeros(m2, r * p2);
    let mut d = DMatrix::zeros(m2, p2);
    for j in 0..p2 {
        a.view_mut((j * r, j * r), (r, r)).copy_from(q.a());
        b.view_mut((j * r, j), (r, 1)).copy_from(q.b());
        c.view_mut((0, j * r), (m2, r))
            .copy_from(&q.c().rows(j * m2, m2));
        d.view_mut((0, j), (m2, 1))
            .copy_from(&q.d().rows(j * m2, m2));
    }
    StateSpace::new(a, b, c, d)
}

/// `K = F_l(J, Q)` with `J = [A + B2F0 + H0C2 | −H0  B2; F0 | 0  I; −C2 | I  0]`.
pub fn youla_controller(
    gp: &GeneralizedPlant,
    par: &Parametrisation,
    q: &StateSpace,
) -> Result<StateSpace> {
    let n = gp.nstates();
    let (_, _, p2, m2) = gp.sizes();
    if q.ninputs() != p2 || q.noutputs() != m2 {
        return Err(dim_err(
            "F_l(J, Q)",
            format!("Q is {}x{}, must be {m2}x{p2}", q.noutputs(), q.ninputs()),
        ));
    }
    let nq = q.nstates();
    let (aq, bq, cq, dq) = (q.a(), q.b(), q.c(), q.d());
    let aj = &gp.a + &gp.b2 * &par.f0 + &par.h0 * &gp.c2;
    let mut a = DMatrix::zeros(n + nq, n + nq);
    a.view_mut((0, 0), (n, n))
        .copy_from(&(&aj - &gp.b2 * dq * &gp.c2));
    a.view_mut((0, n), (n, nq)).copy_from(&(&gp.b2 * cq));
    a.view_mut((n, 0), (nq, n)).copy_from(&(-(bq * &gp.c2)));
    a.view_mut((n, n), (nq, nq)).copy_from(aq);
    let mut b = DMatrix::zeros(n + nq, p2);
    b.view_mut((0, 0), (n, p2))
        .copy_from(&(-&par.h0 + &gp.b2 * dq));
    b.view_mut((n, 0), (nq, p2)).copy_from(bq);
    let mut c = DMatrix::zeros(m2, n + nq);
    c.view_mut((0, 0), (m2, n))
        .copy_from(&(&par.f0 - dq * &gp.c2));
    c.view_mut((0, n), (m2, nq)).copy_from(cq);
    StateSpace::new(a, b, c, dq.clone())
}

/// `F_l(J(s), Q(s))` at one point, `Q(s) = vec⁻¹ q(s)`: the controller's
/// value without its realisation.
fn youla_value(
    gp: &GeneralizedPlant,
    j: &FreqEvaluator,
    q: &FreqEvaluator,
    w: f64,
) -> Result<DMatrix<C64>> {
    let (_, _, p2, m2) = gp.sizes();
    let jv = j.freq_resp(w)?; // (m2 + p2) x (p2 + m2): [u; e] from [y; r]
    let qv = q.freq_resp(w)?;
    let mut qm = DMatrix::zeros(m2, p2);
    for jj in 0..p2 {
        for i in 0..m2 {
            qm[(i, jj)] = qv[(i + m2 * jj, 0)];
        }
    }
    let j11 = jv.view((0, 0), (m2, p2)).into_owned();
    let j12 = jv.view((0, p2), (m2, m2)).into_owned();
    let j21 = jv.view((m2, 0), (p2, p2)).into_owned();
    let j22 = jv.view((m2, p2), (p2, m2)).into_owned();
    let eye = DMatrix::<C64>::identity(p2, p2);
    let inner = linalg::solve_c(&(eye - &j22 * &qm), &j21, "I − J22 Q")?;
    Ok(j11 + j12 * qm * inner)
}

fn j_system(gp: &GeneralizedPlant, par: &Parametrisation) -> Result<StateSpace> {
    let n = gp.nstates();
    let (_, _, p2, m2) = gp.sizes();
    let aj = &gp.a + &gp.b2 * &par.f0 + &par.h0 * &gp.c2;
    let mut b = DMatrix::zeros(n, p2 + m2);
    b.view_mut((0, 0), (n, p2)).copy_from(&(-&par.h0));
    b.view_mut((0, p2), (n, m2)).copy_from(&gp.b2);
    let mut c = DMatrix::zeros(m2 + p2, n);
    c.view_mut((0, 0), (m2, n)).copy_from(&par.f0);
    c.view_mut((m2, 0), (p2, n)).copy_from(&(-&gp.c2));
    let mut d = DMatrix::zeros(m2 + p2, p2 + m2);
    d.view_mut((0, p2), (m2, m2))
        .copy_from(&DMatrix::identity(m2, m2));
    d.view_mut((m2, 0), (p2, p2))
        .copy_from(&DMatrix::identity(p2, p2));
    StateSpace::new(aj, b, c, d)
}

/// Peak over frequency of `value(ω)`: a logarithmic grid on `[w_lo, w_hi]`
/// plus golden-section refinement around the three largest local maxima.
/// Returns `(peak, ω_peak)`.
fn grid_peak(
    w_lo: f64,
    w_hi: f64,
    points: usize,
    value: &dyn Fn(f64) -> Result<f64>,
) -> Result<(f64, f64)> {
    let ws = log_grid(w_lo, w_hi, points);
    let points = ws.len();
    let vals: Vec<f64> = ws.iter().map(|w| value(*w)).collect::<Result<_>>()?;
    let maxima = local_maxima_by_height(&vals);
    let mut best = (f64::NEG_INFINITY, 0.0);
    for &i in maxima.iter().take(3) {
        let lo = ws[i.saturating_sub(1)];
        let hi = ws[(i + 1).min(points - 1)];
        let (x, v) = golden_max_log(lo, hi, 1e-10, value)?;
        for (v, x) in [(v, x), (vals[i], ws[i])] {
            if v > best.0 {
                best = (v, x);
            }
        }
    }
    Ok(best)
}

/// Results of the rank and regularity conditions A.1–A.7 (computed, not
/// assumed). The `ω`-conditions are checked on `ω = 0` and a logarithmic
/// grid of [`REGULARITY_GRID`] points over 1e−3…1e6 rad/s; each reports the
/// smallest relative singular value `σ_min/σ_max` met.
#[derive(Debug, Clone, PartialEq)]
pub struct RegularityChecks {
    /// A.1: abscissas of `A + B2 F0` and `A + H0 C2` (negative: `(A, B2)`
    /// stabilisable, `(A, C2)` detectable, shown constructively).
    pub a1_abscissa_f0: f64,
    pub a1_abscissa_h0: f64,
    /// A.2: smallest singular value of `D12` (column rank), of `D21` (row rank).
    pub a2_d12_sigma_min: f64,
    pub a2_d21_sigma_min: f64,
    /// A.3: `[A − jωI, B2; C1, D12]` column rank.
    pub a3_min_rel_sigma: f64,
    /// A.4: `[A − jωI, B1; C2, D21]` row rank.
    pub a4_min_rel_sigma: f64,
    /// A.5: smallest relative singular value of `W̄ (D21ᵀ ⊗ D12)`.
    pub a5_min_rel_sigma: f64,
    /// A.6: the column rank of `[Ā − jωI, B̄2; C̄1, D̄12]` for all `ω` is
    /// equivalent (D̄12 of full column rank) to the γ = ∞ Riccati equation of
    /// the full-information problem having a stabilising solution; this is
    /// its closed-loop abscissa (negative) and residual.
    pub a6_lq_abscissa: f64,
    pub a6_lq_residual: f64,
    /// A.7: `[A − jωI, B1 Wi; C2, D21 Wi]` row rank, worst over `i = 1…p1`.
    pub a7_min_rel_sigma: f64,
    /// Threshold used for "full rank".
    pub rank_tolerance: f64,
    /// All conditions hold.
    pub passed: bool,
}

/// Points of the frequency grid for A.3, A.4, A.7.
pub const REGULARITY_GRID: usize = 60;
/// Relative singular value below which a matrix counts as rank deficient.
pub const RANK_TOLERANCE: f64 = 1e-12;

fn rel_sigma_min(m: &DMatrix<C64>, rank: usize) -> Result<f64> {
    let sv = linalg::singular_values(m)?;
    let smax = sv.first().copied().unwrap_or(0.0);
    if smax == 0.0 || rank == 0 {
        return Ok(0.0);
    }
    Ok(sv.get(rank - 1).copied().unwrap_or(0.0) / smax)
}

fn pencil(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    w: f64,
) -> DMatrix<C64> {
    let n = a.nrows();
    let (m, p) = (b.ncols(), c.nrows());
    let mut out = DMatrix::<C64>::zeros(n + p, n + m);
    for i in 0..n {
        for j in 0..n {
            out[(i, j)] = C64::new(a[(i, j)], 0.0);
        }
        out[(i, i)] -= C64::new(0.0, w);
        for j in 0..m {
            out[(i, n + j)] = C64::new(b[(i, j)], 0.0);
        }
    }
    for i in 0..p {
        for j in 0..n {
            out[(n + i, j)] = C64::new(c[(i, j)], 0.0);
        }
        for j in 0..m {
            out[(n + i, n + j)] = C64::new(d[(i, j)], 0.0);
        }
    }
    out
}

fn grid(points: usize) -> Vec<f64> {
    let mut ws = vec![0.0];
    for i in 0..points {
        ws.push(10f64.powf(-3.0 + 9.0 * i as f64 / (points.max(2) - 1) as f64));
    }
    ws
}

/// Evaluates A.1–A.7 for a generalised plant, its parametrisation, the
/// weight and the Kronecker plant built from them.
pub fn regularity_checks(
    gp: &GeneralizedPlant,
    par: &Parametrisation,
    w: &DMatrix<f64>,
    kp: &KroneckerPlant,
) -> Result<RegularityChecks> {
    // Exact diagonal state scaling first (a similarity: ranks unchanged;
    // a shaped plant's entries can span 1e-2…1e8, as the bearing's do).
    let bb = DMatrix::from_fn(gp.nstates(), gp.b1.ncols() + gp.b2.ncols(), |i, j| {
        if j < gp.b1.ncols() {
            gp.b1[(i, j)]
        } else {
            gp.b2[(i, j - gp.b1.ncols())]
        }
    });
    let cc = DMatrix::from_fn(gp.c1.nrows() + gp.c2.nrows(), gp.nstates(), |i, j| {
        if i < gp.c1.nrows() {
            gp.c1[(i, j)]
        } else {
            gp.c2[(i - gp.c1.nrows(), j)]
        }
    });
    let dsc = linalg::balance_system(&gp.a, &bb, &cc);
    let mut gps = gp.clone();
    for i in 0..gp.nstates() {
        for j in 0..gp.nstates() {
            gps.a[(i, j)] *= dsc[j] / dsc[i];
        }
        gps.b1.row_mut(i).unscale_mut(dsc[i]);
        gps.b2.row_mut(i).unscale_mut(dsc[i]);
        gps.c1.column_mut(i).scale_mut(dsc[i]);
        gps.c2.column_mut(i).scale_mut(dsc[i]);
    }
    let gp = &gps;
    let n = gp.nstates();
    let (p1, m1, p2, m2) = gp.sizes();
    let sv = |m: &DMatrix<f64>| -> Result<f64> {
        Ok(linalg::singular_values(&linalg::to_complex(m))?
            .last()
            .copied()
            .unwrap_or(0.0))
    };
    let a2_d12 = if gp.d12.nrows() >= gp.d12.ncols() {
        sv(&gp.d12)?
    } else {
        0.0
    };
    let a2_d21 = if gp.d21.ncols() >= gp.d21.nrows() {
        sv(&gp.d21)?
    } else {
        0.0
    };
    let mut a3 = f64::INFINITY;
    let mut a4 = f64::INFINITY;
    let mut a7 = f64::INFINITY;
    for w_ in grid(REGULARITY_GRID) {
        a3 = a3.min(rel_sigma_min(
            &pencil(&gp.a, &gp.b2, &gp.c1, &gp.d12, w_),
            n + m2,
        )?);
        a4 = a4.min(rel_sigma_min(
            &pencil(&gp.a, &gp.b1, &gp.c2, &gp.d21, w_),
            n + p2,
        )?);
        for i in 0..p1 {
            let wi = DMatrix::from_diagonal(&w.row(i).transpose());
            a7 = a7.min(rel_sigma_min(
                &pencil(&gp.a, &(&gp.b1 * &wi), &gp.c2, &(&gp.d21 * &wi), w_),
                n + p2,
            )?);
        }
    }
    let fi = kp.weighted();
    let d12w = &fi.d12;
    let s5 = linalg::singular_values(&linalg::to_complex(d12w))?;
    let a5 = s5.last().copied().unwrap_or(0.0) / s5.first().copied().unwrap_or(1.0);
    // γ = ∞ limit: the u-part only, `AᵀX + XA + C1ᵀC1 − (XB2 + C1ᵀD12)
    // R22⁻¹(B2ᵀX + D12ᵀC1) = 0`.
    let r22 = d12w.transpose() * d12w;
    let s = fi.c1.transpose() * d12w;
    let ri = linalg::solve(&r22, &DMatrix::identity(m2 * p2, m2 * p2), "D̄12ᵀD̄12")?;
    let ah = &fi.a - &fi.b2 * &ri * s.transpose();
    let g = &fi.b2 * &ri * fi.b2.transpose();
    let q = fi.c1.transpose() * &fi.c1 - &s * &ri * s.transpose();
    let lq = care_general(&ah, &g, &q)?;
    let _ = m1;
    let tol = RANK_TOLERANCE;
    let passed = par.abscissa_f0 < 0.0
        && par.abscissa_h0 < 0.0
        && a2_d12 > tol
        && a2_d21 > tol
        && a3 > tol
        && a4 > tol
        && a5 > tol
        && lq.closed_loop_abscissa < 0.0
        && a7 > tol;
    Ok(RegularityChecks {
        a1_abscissa_f0: par.abscissa_f0,
        a1_abscissa_h0: par.abscissa_h0,
        a2_d12_sigma_min: a2_d12,
        a2_d21_sigma_min: a2_d21,
        a3_min_rel_sigma: a3,
        a4_min_rel_sigma: a4,
        a5_min_rel_sigma: a5,
        a6_lq_abscissa: lq.closed_loop_abscissa,
        a6_lq_residual: lq.residual,
        a7_min_rel_sigma: a7,
        rank_tolerance: tol,
        passed,
    })
}

/// RGA number `Σ|Λ(G) − I|` of the disturbance-to-output map `(I − P K)⁻¹ P`
/// (eq. 2.2–2.3) at 1, 10, 100 Hz and its peak over 0.1–1000 Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RgaNumbers {
    pub at_1hz: f64,
    pub at_10hz: f64,
    pub at_100hz: f64,
    pub peak: f64,
    pub peak_hz: f64,
}

/// `(I − P(jω) K(jω))⁻¹ P(jω)` for `u = K y`.
pub fn disturbance_map_at(p: &FreqEvaluator, k: &FreqEvaluator, w: f64) -> Result<DMatrix<C64>> {
    let pv = p.freq_resp(w)?;
    let kv = k.freq_resp(w)?;
    let ny = pv.nrows();
    let eye = DMatrix::<C64>::identity(ny, ny);
    linalg::solve_c(&(eye - &pv * kv), &pv, "I − P K")
}

/// RGA numbers of `(I − P K)⁻¹ P` for a plant and a controller (both for
/// the physical loop `u = K y`).
pub fn rga_numbers(plant: &StateSpace, controller: &StateSpace) -> Result<RgaNumbers> {
    let pe = FreqEvaluator::new(plant);
    let ke = FreqEvaluator::new(controller);
    let at = |hz: f64| -> Result<f64> {
        rga_number(&disturbance_map_at(
            &pe,
            &ke,
            2.0 * std::f64::consts::PI * hz,
        )?)
    };
    let (peak, w) = grid_peak(
        2.0 * std::f64::consts::PI * 0.1,
        2.0 * std::f64::consts::PI * 1000.0,
        300,
        &|w| rga_number(&disturbance_map_at(&pe, &ke, w)?),
    )?;
    Ok(RgaNumbers {
        at_1hz: at(1.0)?,
        at_10hz: at(10.0)?,
        at_100hz: at(100.0)?,
        peak,
        peak_hz: w / (2.0 * std::f64::consts::PI),
    })
}

/// The loop `u = K y` around a strictly proper continuous `plant` driven by
/// a disturbance entering its state through `b_w` (`n × m_w`): the system
/// from the disturbance to the plant's output, states `[x; x_K]`,
/// `[A + B D_K C, B C_K; B_K C, A_K | b_w; 0; C, 0 | 0]`.
pub fn disturbance_loop_positive(
    plant: &StateSpace,
    controller: &StateSpace,
    b_w: &DMatrix<f64>,
) -> Result<StateSpace> {
    if plant.is_discrete() {
        return Err(LtiError::Unsupported(
            "disturbance loop of a discrete plant".into(),
        ));
    }
    if controller.is_discrete() {
        return Err(LtiError::SampleTimeMismatch(
            "disturbance loop: the plant is continuous, the controller discrete".into(),
        ));
    }
    if plant.d().iter().any(|v| *v != 0.0) {
        return Err(LtiError::Unsupported(
            "disturbance loop of a plant with feed-through (D ≠ 0)".into(),
        ));
    }
    let (n, nk) = (plant.nstates(), controller.nstates());
    let (ny, nw) = (plant.noutputs(), b_w.ncols());
    if controller.ninputs() != ny || controller.noutputs() != plant.ninputs() {
        return Err(dim_err(
            "disturbance loop",
            format!(
                "controller is {}x{}, the plant needs {}x{ny}",
                controller.noutputs(),
                controller.ninputs(),
                plant.ninputs()
            ),
        ));
    }
    if b_w.nrows() != n {
        return Err(dim_err(
            "disturbance loop",
            format!("b_w has {} rows, the plant {n} states", b_w.nrows()),
        ));
    }
    check_finite("disturbance input matrix b_w", b_w)?;
    let (ap, bp, cp) = (plant.a(), plant.b(), plant.c());
    let (ak, bk, ck, dk) = (
        controller.a(),
        controller.b(),
        controller.c(),
        controller.d(),
    );
    let mut a = DMatrix::zeros(n + nk, n + nk);
    a.view_mut((0, 0), (n, n)).copy_from(&(ap + bp * dk * cp));
    a.view_mut((0, n), (n, nk)).copy_from(&(bp * ck));
    a.view_mut((n, 0), (nk, n)).copy_from(&(bk * cp));
    a.view_mut((n, n), (nk, nk)).copy_from(ak);
    let mut b = DMatrix::zeros(n + nk, nw);
    b.view_mut((0, 0), (n, nw)).copy_from(b_w);
    let mut c = DMatrix::zeros(ny, n + nk);
    c.view_mut((0, 0), (ny, n)).copy_from(cp);
    StateSpace::new(a, b, c, DMatrix::zeros(ny, nw))
}

/// The outputs of a continuous `sys` at `t = (k + 1) h`, `k < steps`, for
/// the constant input `u` from `t = 0` and a zero initial state: exact
/// (ZOH) stepping, so the samples are those of the continuous response.
pub fn step_response_zoh(
    sys: &StateSpace,
    u: &DVector<f64>,
    h: f64,
    steps: usize,
) -> Result<Vec<DVector<f64>>> {
    if u.len() != sys.ninputs() {
        return Err(dim_err(
            "step response",
            format!(
                "u has {} entries, the system {} inputs",
                u.len(),
                sys.ninputs()
            ),
        ));
    }
    if u.iter().any(|v| !v.is_finite()) {
        return Err(LtiError::NonFinite {
            what: "step input".into(),
        });
    }
    let d = c2d_zoh(sys, h)?;
    let bu = d.b() * u;
    let du = d.d() * u;
    let feedthrough = du.iter().any(|v| *v != 0.0);
    let mut x = DVector::zeros(sys.nstates());
    let mut ys = Vec::with_capacity(steps);
    for _ in 0..steps {
        x = d.a() * &x + &bu;
        let mut y = d.c() * &x;
        if feedthrough {
            y += &du;
        }
        ys.push(y);
    }
    Ok(ys)
}

/// The RGA number of `(I − P K)⁻¹ P` at each frequency of `hz` (Figs.
/// 5.9–5.12), `u = K y`.
pub fn rga_curve(plant: &StateSpace, controller: &StateSpace, hz: &[f64]) -> Result<Vec<f64>> {
    let pe = FreqEvaluator::new(plant);
    let ke = FreqEvaluator::new(controller);
    hz.iter()
        .map(|f| {
            rga_number(&disturbance_map_at(
                &pe,
                &ke,
                2.0 * std::f64::consts::PI * f,
            )?)
        })
        .collect()
}

/// The singular values (descending) of `sys(j 2π f)` at each `f` of `hz`
/// (Figs. 4.3–4.5).
pub fn sigma_curve(sys: &StateSpace, hz: &[f64]) -> Result<Vec<Vec<f64>>> {
    let ev = FreqEvaluator::new(sys);
    hz.iter()
        .map(|f| linalg::singular_values(&ev.freq_resp(2.0 * std::f64::consts::PI * f)?))
        .collect()
}

/// Settings of a synthesis ([`hadamard_loop_shaping`]).
#[derive(Debug, Clone, PartialEq)]
pub struct HadamardSettings {
    /// States kept in `K_h` by balanced truncation.
    pub reduced_order: usize,
    /// `γ = gamma_factor · γopt` (> 1: at `γopt` itself the central
    /// controller degenerates).
    pub gamma_factor: f64,
    /// Relative tolerance of the γ-iteration (width of the final bracket).
    pub gamma_rtol: f64,
    /// First `γ` of the iteration (doubled until feasible); the secant model
    /// is linear only near the optimum, so a start near it saves Riccati
    /// equations.
    pub gamma_start: f64,
    /// Hankel singular values of `q` below this times σ₁ are dropped to get
    /// the numerically minimal `q_m` (see the module notes).
    pub q_hsv_tolerance: f64,
    /// Compute the regularity checks A.1–A.7.
    pub regularity: bool,
}

impl HadamardSettings {
    /// Refuses a gamma factor not above 1 and a Hankel cut of `q` outside
    /// (0, 1e-3).
    pub fn validate(&self) -> Result<()> {
        if !(self.gamma_factor.is_finite() && self.gamma_factor > 1.0) {
            return Err(LtiError::InvalidParameter(format!(
                "gamma factor must exceed 1, got {}",
                self.gamma_factor
            )));
        }
        if !(self.q_hsv_tolerance.is_finite()
            && self.q_hsv_tolerance > 0.0
            && self.q_hsv_tolerance < 1e-3)
        {
            return Err(LtiError::InvalidParameter(format!(
                "q Hankel tolerance must lie in (0, 1e-3), got {}",
                self.q_hsv_tolerance
            )));
        }
        Ok(())
    }
}

/// Largest relative Hankel cut of `q` tried when the numerically minimal
/// `q_m` comes out unstable (see [`hadamard_loop_shaping`]).
pub const Q_HSV_TOLERANCE_MAX: f64 = 1e-5;

/// Default `γ/γopt`.
pub const DEFAULT_GAMMA_FACTOR: f64 = 1.01;

/// Wall times of the steps of a design, s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HadamardTimings {
    pub setup: f64,
    pub regularity: f64,
    pub gamma_iteration: f64,
    pub central: f64,
    pub margin_full: f64,
    pub reduction: f64,
    pub analysis: f64,
    pub total: f64,
}

/// One Hadamard-weighted loop-shaping synthesis.
#[derive(Debug, Clone)]
pub struct HadamardSynthesis {
    /// Optimal `γ` of (2.22) (upper bound from the iteration) and the lower
    /// bound bracketing it.
    pub gamma_opt: f64,
    pub gamma_lower: f64,
    /// `γ` of the central controller.
    pub gamma: f64,
    /// Riccati equations solved by the γ-iteration.
    pub gamma_evaluations: usize,
    /// The `γ` of each of them, in the order solved (a benchmark replays
    /// them in another solver).
    pub gammas_solved: Vec<f64>,
    /// Achieved `sup_ω ‖W ∘ F_l(G, K_h)‖F` (≤ γ).
    pub weighted_norm: f64,
    /// States of `Ḡ` and of `q` (equal; 288 for the bearing).
    pub kronecker_order: usize,
    /// Order of the realisation `K_h = F_l(J, vec⁻¹ q)` (1176 for the
    /// bearing) and of `Cpre K_h Cpost` (1188).
    pub synthesis_order: usize,
    pub controller_order_full: usize,
    /// Numerical order of `q` and of `K_h,m = F_l(J, vec⁻¹ q_m)`.
    pub q_numerical_order: usize,
    /// Relative Hankel cut of `q` actually used (≥ the setting).
    pub q_hsv_cut: f64,
    pub kh_numerical_order: usize,
    /// `2 Σ_tail` of `q`'s truncation, and the largest relative difference
    /// between `K_h,m(jω)` and `K_h(jω)` on a grid.
    pub q_truncation_bound: f64,
    pub kh_realisation_error: f64,
    /// Largest real part of the poles of `K_h,m`.
    pub kh_abscissa: f64,
    pub reduced_order: usize,
    /// Order of `K_r = Cpre K_h,r Cpost` (36 for the bearing at order 24).
    pub reduced_controller_order: usize,
    /// Hankel singular values of `K_h` (of `K_h,m`, all of them).
    pub hankel_singular_values: Vec<f64>,
    /// (C.5) `2 Σ_{i > order} σ_i`.
    pub error_bound: f64,
    /// (2.28) with the full-order and the reduced `K_h`.
    pub margin_full: f64,
    pub margin_reduced: f64,
    /// Frequency of the full-order margin's peak, rad/s.
    pub margin_full_peak_rad_s: f64,
    /// RGA number of `(I − P K)⁻¹ P` on the plant, reduced controller.
    pub rga: RgaNumbers,
    pub regularity: Option<RegularityChecks>,
    /// Relative residual of the final Riccati equation, largest residual of
    /// all Riccati equations solved in the iteration.
    pub riccati_residual: f64,
    pub riccati_residual_max: f64,
    /// `K_h,m`: `K_h` of numerical order (the full design, see the module
    /// notes), for the shaped plant.
    pub k_h: StateSpace,
    /// `K_h` truncated to `reduced_order` states, for the shaped plant.
    pub k_hr: StateSpace,
    /// `K_r = Cpre K_h,r Cpost`, for `u = K y` on the plant.
    pub controller: StateSpace,
    /// `Cpre`, `Cpost`, `Ps` used.
    pub cpre: StateSpace,
    pub cpost: StateSpace,
    pub shaped_plant: StateSpace,
    pub timings: HadamardTimings,
}

/// Hadamard-weighted H∞-Frobenius loop shaping of `plant` (continuous,
/// strictly proper, `u = K y`) with the compensators `cpre`, `cpost` and the
/// weight `w` on the closed-loop map of (4.6): `Ps = Cpost P Cpre`,
/// generalised plant (4.6), Kronecker plant, γ-iteration, central `q`,
/// `K_h = F_l(J, vec⁻¹ q)`, balanced truncation, margins (2.28) and RGA
/// numbers of `(I − P K)⁻¹ P`.
pub fn hadamard_loop_shaping(
    plant: &StateSpace,
    cpre: &StateSpace,
    cpost: &StateSpace,
    w: &DMatrix<f64>,
    settings: &HadamardSettings,
) -> Result<HadamardSynthesis> {
    let t0 = Instant::now();
    settings.validate()?;
    let ps = shape_plant(cpost, plant, cpre)?;
    let gp = GeneralizedPlant::loop_shaping(&ps)?;
    let par = lq_parametrisation(&gp)?;
    let kp = kronecker_plant(&gp, &par, w)?;
    let fi = kp.weighted();
    let (_, _, p2, m2) = gp.sizes();
    let t_setup = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let regularity = if settings.regularity {
        Some(regularity_checks(&gp, &par, w, &kp)?)
    } else {
        None
    };
    let t_reg = t1.elapsed().as_secs_f64();

    let t2 = Instant::now();
    let search = fi_gamma_search(&fi, settings.gamma_start, settings.gamma_rtol, 40)?;
    let riccati_residual_max = search
        .steps
        .iter()
        .filter_map(|s| s.residual)
        .fold(0.0, f64::max);
    let t_gamma = t2.elapsed().as_secs_f64();

    let t3 = Instant::now();
    let gamma = settings.gamma_factor * search.gamma_opt;
    let ric = fi.riccati(gamma)?;
    if ric.x_eig_min < -1e-9 * ric.x_eig_max.abs().max(1.0) {
        return Err(LtiError::NoStabilizingSolution(format!(
            "X(γ = {gamma}) is not positive semidefinite (λmin {:.3e})",
            ric.x_eig_min
        )));
    }
    let central = fi.central(&ric)?;
    let q = fi.controller(&central)?;
    let t_central = t3.elapsed().as_secs_f64();

    // Full-order margin and weighted norm from the affine closed loop.
    let t4 = Instant::now();
    let cl = kp.closed_loop_vec(&central)?;
    let ev = FreqEvaluator::new(&cl);
    let (p1, m1, _, _) = kp.sizes;
    let reshape = |v: &DMatrix<C64>| {
        let mut t = DMatrix::<C64>::zeros(p1, m1);
        for j in 0..m1 {
            for i in 0..p1 {
                t[(i, j)] = v[(i + p1 * j, 0)];
            }
        }
        t
    };
    let (peak, w_peak) = grid_peak(1e-3, 1e6, 240, &|x| {
        linalg::sigma_max_c(&reshape(&ev.freq_resp(x)?))
    })?;
    let wbar = kp.wbar.clone();
    let (weighted_norm, _) = grid_peak(1e-3, 1e6, 120, &|x| {
        let v = ev.freq_resp(x)?;
        Ok(v.iter()
            .zip(wbar.iter())
            .map(|(z, wi)| (z * *wi).norm_sqr())
            .sum::<f64>()
            .sqrt())
    })?;
    let margin_full = 1.0 / peak;
    let t_margin = t4.elapsed().as_secs_f64();

    // Orders of the realisation the thesis reports.
    let t5 = Instant::now();
    let kh_full = youla_controller(&gp, &par, &vec_inverse(&q, m2, p2)?)?;
    let synthesis_order = kh_full.nstates();
    let controller_order_full = synthesis_order + cpre.nstates() + cpost.nstates();
    drop(kh_full);

    // Numerically minimal q, K_h,m, balanced truncation. The cut starts at
    // `settings.q_hsv_tolerance` (≈ √ε: the gramians come from Lyapunov
    // solutions, so Hankel values below √ε·σ₁ are rounding noise and the
    // states behind them are not a reliable realisation) and moves up a
    // decade at a time, to at most `Q_HSV_TOLERANCE_MAX`, while `q_m` or
    // `K_h,m` has an unstable pole (on the bearing always a spurious pole of
    // `q_m`, repeated by `vec⁻¹`: the full `q` and the 1176-state `K_h` are
    // stable). Both go through an exact diagonal (power-of-two) state
    // scaling first: the bearing's shaped plant has entries over 1e-2…1e8,
    // and without the scaling the Lyapunov solutions lose enough accuracy
    // that `K_h`'s Hankel values from the 9th on move by 30 % with the cut
    // of `q` (0.27…1.04 for σ₉ at α = 0).
    let q = diagonally_scaled(&q)?;
    let q_bal = Balancer::new(&q)?;
    let q_hsv = q_bal.hankel_singular_values();
    let s1 = q_hsv.first().copied().unwrap_or(0.0);
    let mut q_tol = settings.q_hsv_tolerance;
    let (rq, qbt, kh_m) = loop {
        let rq = q_hsv.iter().filter(|s| **s > q_tol * s1).count().max(1);
        let qbt = q_bal.truncate(rq)?;
        let kh_m = diagonally_scaled(&youla_controller(
            &gp,
            &par,
            &vec_inverse(&qbt.reduced, m2, p2)?,
        )?)?;
        if (qbt.reduced.is_stable()? && kh_m.is_stable()?) || q_tol >= Q_HSV_TOLERANCE_MAX {
            break (rq, qbt, kh_m);
        }
        q_tol *= 10.0;
    };
    // Pointwise check of K_h,m against K_h = F_l(J, vec⁻¹ q).
    let je = FreqEvaluator::new(&j_system(&gp, &par)?);
    let qe = FreqEvaluator::new(&q);
    let khe = FreqEvaluator::new(&kh_m);
    let mut kh_err = 0.0f64;
    for i in 0..25 {
        let x = 10f64.powf(-2.0 + 7.0 * i as f64 / 24.0);
        let exact = youla_value(&gp, &je, &qe, x)?;
        let approx = khe.freq_resp(x)?;
        let den = linalg::sigma_max_c(&exact)?.max(f64::MIN_POSITIVE);
        kh_err = kh_err.max(linalg::sigma_max_c(&(approx - &exact))? / den);
    }
    if !kh_m.is_stable()? {
        return Err(LtiError::Unstable {
            what: "K_h (balanced truncation needs a stable controller; try a larger gamma factor)"
                .into(),
            max_real: kh_m.stability_abscissa()?,
        });
    }
    let bt = balanced_truncation(&kh_m, settings.reduced_order)?;
    let k_hr = bt.reduced;
    let controller = cpre.mul(&k_hr.mul(cpost)?)?;
    let t_red = t5.elapsed().as_secs_f64();

    let t6 = Instant::now();
    let margin_reduced = ncf_margin(&ps, &k_hr)?;
    let rga = rga_numbers(plant, &controller)?;
    let t_an = t6.elapsed().as_secs_f64();

    Ok(HadamardSynthesis {
        gamma_opt: search.gamma_opt,
        gamma_lower: search.gamma_infeasible,
        gamma,
        gamma_evaluations: search.steps.len(),
        gammas_solved: search.steps.iter().map(|s| s.gamma).collect(),
        weighted_norm,
        kronecker_order: kp.nstates(),
        synthesis_order,
        controller_order_full,
        q_numerical_order: rq,
        q_hsv_cut: q_tol,
        kh_numerical_order: kh_m.nstates(),
        q_truncation_bound: qbt.error_bound,
        kh_realisation_error: kh_err,
        kh_abscissa: kh_m.stability_abscissa()?,
        reduced_order: settings.reduced_order,
        reduced_controller_order: controller.nstates(),
        hankel_singular_values: bt.hankel_singular_values,
        error_bound: bt.error_bound,
        margin_full,
        margin_reduced,
        margin_full_peak_rad_s: w_peak,
        rga,
        regularity,
        riccati_residual: ric.care.residual,
        riccati_residual_max: riccati_residual_max.max(ric.care.residual),
        k_h: kh_m,
        k_hr,
        controller,
        cpre: cpre.clone(),
        cpost: cpost.clone(),
        shaped_plant: ps,
        timings: HadamardTimings {
            setup: t_setup,
            regularity: t_reg,
            gamma_iteration: t_gamma,
            central: t_central,
            margin_full: t_margin,
            reduction: t_red,
            analysis: t_an,
            total: t0.elapsed().as_secs_f64(),
        },
    })
}

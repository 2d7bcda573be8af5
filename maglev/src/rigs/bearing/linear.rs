//! The 12-state linear model of eq. (3.1)–(3.2), built from the physical
//! parameters (appendix A) rather than copied from Table 3.2, so that a
//! changed rotor gets its own model.
//!
//! Derived directly in gap coordinates: with `φ_a` the net force of axis
//! `a` towards its primary magnet, linearised as `φ'_a = ki_a i'_a − ks_a g'_a`
//! (eq. A.23 with eq. A.17–A.18), the rigid rotor gives
//! `g̈ = −G φ + gyroscopic terms`, `G` the compliance of
//! [`BearingParams::compliance`]. The gyroscopic terms follow from
//! eq. (A.12): `θ̈ ∋ −p Jx/Jy ψ̇`, `ψ̈ ∋ p Jx/Jy θ̇`, with
//! `θ = (g_r1 − g_l1)/(ll + lr)`, `ψ = (g_r3 − g_l3)/(ll + lr)`.

use super::BearingParams;
use nalgebra::DMatrix;

/// State names in the thesis's order (eq. 3.1): vertical block, then
/// horizontal block; each gaps, gap rates, coil current deviations.
pub const STATE_NAMES: [&str; 12] = [
    "g_l1", "g_r1", "dg_l1", "dg_r1", "i_l1", "i_r1", "g_l3", "g_r3", "dg_l3", "dg_r3", "i_l3",
    "i_r3",
];
/// Coil voltage deviations e'_l1, e'_r1, e'_l3, e'_r3, V.
pub const INPUT_NAMES: [&str; 4] = ["e_l1", "e_r1", "e_l3", "e_r3"];
/// Gap deviations g'_l1, g'_r1, g'_l3, g'_r3, m.
pub const OUTPUT_NAMES: [&str; 4] = ["g_l1", "g_r1", "g_l3", "g_r3"];

/// Index of axis `a`'s gap, rate and current in the 12-state vector.
pub(crate) fn state_index(a: usize) -> (usize, usize, usize) {
    let (block, side) = (a / 2, a % 2);
    let o = 6 * block;
    (o + side, o + 2 + side, o + 4 + side)
}

/// `ẋ = A x + B u + B_force f`, `y = C x + D u`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearModel {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
    /// External forces at the bearing ends, N: for the full model the
    /// columns are left down, right down, left lateral (+Y, towards
    /// magnet 3), right lateral; for a 6-state block the two ends of that
    /// plane. Not part of eq. (3.1); there for disturbance studies.
    pub b_force: DMatrix<f64>,
}

impl LinearModel {
    pub fn states(&self) -> usize {
        self.a.nrows()
    }
}

/// The 12-state model at spin `spin_rad_s` (p of eq. 3.1; positive about
/// the +X axis of appendix A's right-handed frame, Z down).
pub fn linear_model(params: &BearingParams, spin_rad_s: f64) -> LinearModel {
    let n = 12;
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, 4);
    let mut b_force = DMatrix::zeros(n, 4);
    let mut c = DMatrix::zeros(4, n);
    let g = params.compliance();
    let r_over_l = params.resistance / params.inductance;
    for ax in 0..4 {
        let (gi, ri, ii) = state_index(ax);
        let side = ax % 2;
        a[(gi, ri)] = 1.0;
        a[(ii, ii)] = -r_over_l;
        b[(ii, ax)] = 1.0 / params.inductance;
        c[(ax, gi)] = 1.0;
        // The two axes of the same plane act on this axis's gap through G.
        for (other_side, &gso) in g[side].iter().enumerate() {
            let other = ax - side + other_side;
            let (go, _, io) = state_index(other);
            a[(ri, go)] = gso * params.position_stiffness(other);
            a[(ri, io)] = -gso * params.current_gain(other);
        }
        // External forces: downward pushes a vertical gap open (towards
        // the far side from magnet 1), +Y closes a horizontal gap (towards
        // magnet 3).
        for (other_side, &gso) in g[side].iter().enumerate() {
            let col = if ax < 2 { other_side } else { 2 + other_side };
            let sign = if ax < 2 { 1.0 } else { -1.0 };
            b_force[(ri, col)] = sign * gso;
        }
    }
    let ap = gyroscopic_block(params);
    for i in 0..6 {
        for j in 0..6 {
            a[(i, 6 + j)] += spin_rad_s * ap[(i, j)];
            a[(6 + i, j)] -= spin_rad_s * ap[(i, j)];
        }
    }
    LinearModel {
        a,
        b,
        c,
        d: DMatrix::zeros(4, 4),
        b_force,
    }
}

/// `Ap` of eq. (3.1): the upper-right block is `p Ap`, the lower-left
/// `−p Ap`. Its non-zero entries are `∓ll c`, `±lr c`, `c = Jx/(Jy (ll+lr))`
/// (2.898e−2 for Table 3.1; Table 3.2 prints 3.034e−2, a misprint).
pub fn gyroscopic_block(params: &BearingParams) -> DMatrix<f64> {
    let c = params.gyro_coefficient();
    let (ll, lr) = (params.ll, params.lr);
    let mut ap = DMatrix::zeros(6, 6);
    ap[(2, 2)] = -ll * c;
    ap[(2, 3)] = ll * c;
    ap[(3, 2)] = lr * c;
    ap[(3, 3)] = -lr * c;
    ap
}

/// `(Av, Bv, Cv)` at p = 0, the vertical plant the loop-shaping design of
/// appendix B uses on its own.
pub fn vertical_block(params: &BearingParams) -> LinearModel {
    block(params, 0)
}

/// `(Ah, Bh, Ch)` at p = 0.
pub fn horizontal_block(params: &BearingParams) -> LinearModel {
    block(params, 1)
}

fn block(params: &BearingParams, which: usize) -> LinearModel {
    let full = linear_model(params, 0.0);
    let o = 6 * which;
    LinearModel {
        a: full.a.view((o, o), (6, 6)).into_owned(),
        b: full.b.view((o, 2 * which), (6, 2)).into_owned(),
        c: full.c.view((2 * which, o), (2, 6)).into_owned(),
        d: DMatrix::zeros(2, 2),
        b_force: full.b_force.view((o, 2 * which), (6, 2)).into_owned(),
    }
}

//! McFarlane–Glover H∞ loop shaping (thesis §2.2, appendix B), positive
//! feedback `u = K y` throughout as in the thesis.
//!
//! Shaped plant `Ps = Cpost P Cpre`; normalised-coprime-factor Riccati
//! equations (2.12–2.13) give `X`, `Z`; `γmin = sqrt(1 + λmax(XZ))` (the
//! thesis prints (2.14) without the root; its own numbers need it),
//! `εmax = 1/γmin`; the central controller (2.15) for `γ > γmin`; the final
//! controller `K = Cpre K∞ Cpost`; the margin (B.9)
//! `b(P, K) = 1/‖[I; K](I − P K)⁻¹ [I P]‖∞`.
//!
//! One more misprint: (2.12–2.13) define `R = D Dᵀ`; the McFarlane–Glover
//! equations need `R = I + D Dᵀ` (with `D = 0`, as for the bearing,
//! `R = D Dᵀ` would be singular).

use std::time::Instant;

use nalgebra::DMatrix;

use super::error::{dim_err, LtiError, Result};
use super::hinf::hinf_norm;
use super::linalg;
use super::riccati::care_general;
use super::ss::{block_diag, StateSpace};

/// A SISO compensator `k Π(1 + s/(2π z_i)) / Π(1 + s/(2π p_j))`, zeros and
/// poles in Hz (thesis eq. 4.3–4.4).
#[derive(Debug, Clone, PartialEq)]
pub struct LeadLagHz {
    pub gain: f64,
    pub zeros_hz: Vec<f64>,
    pub poles_hz: Vec<f64>,
}

impl LeadLagHz {
    pub fn to_state_space(&self) -> Result<StateSpace> {
        StateSpace::lead_lag_hz(self.gain, &self.zeros_hz, &self.poles_hz)
    }

    /// `diag(c, …, c)` with `n` copies.
    pub fn diagonal(&self, n: usize) -> Result<StateSpace> {
        let c = self.to_state_space()?;
        let copies: Vec<&StateSpace> = std::iter::repeat_n(&c, n).collect();
        block_diag(&copies)
    }

    /// Vertical pre-compensator `c1` of the thesis (B.1, 4.3).
    pub fn thesis_vertical() -> Self {
        LeadLagHz {
            gain: 1800.0,
            zeros_hz: vec![12.0, 30.0, 50.0],
            poles_hz: vec![0.01, 700.0, 1200.0],
        }
    }

    /// Horizontal pre-compensator `c2` of the thesis (B.5, 4.4).
    pub fn thesis_horizontal() -> Self {
        LeadLagHz {
            gain: 1200.0,
            zeros_hz: vec![10.0, 17.0, 40.0],
            poles_hz: vec![0.01, 700.0, 1200.0],
        }
    }
}

/// `Cpost · P · Cpre`.
pub fn shape_plant(cpost: &StateSpace, p: &StateSpace, cpre: &StateSpace) -> Result<StateSpace> {
    cpost.mul(&p.mul(cpre)?)
}

/// Solutions of the normalised-coprime-factor Riccati equations of a plant
/// and the optimal robustness they give.
#[derive(Debug, Clone)]
pub struct NcfRiccati {
    /// Control Riccati solution of (2.12).
    pub x: DMatrix<f64>,
    /// Filter Riccati solution of (2.13).
    pub z: DMatrix<f64>,
    /// `sqrt(1 + λmax(XZ))`.
    pub gamma_min: f64,
    /// `1/γmin`, the largest normalised-coprime stability margin any
    /// controller can achieve on this plant.
    pub eps_max: f64,
    /// Relative residuals of the two Riccati solutions.
    pub residual_x: f64,
    pub residual_z: f64,
}

/// `X`, `Z` and `γmin` of a (shaped) plant, eq. (2.12–2.14).
pub fn ncf_riccati(ps: &StateSpace) -> Result<NcfRiccati> {
    if ps.is_discrete() {
        return Err(LtiError::Unsupported(
            "loop shaping of a discrete plant (design in continuous time)".into(),
        ));
    }
    let (a, b, c, d) = (ps.a(), ps.b(), ps.c(), ps.d());
    let (p, m) = (ps.noutputs(), ps.ninputs());
    let s = DMatrix::identity(m, m) + d.transpose() * d;
    let r = DMatrix::identity(p, p) + d * d.transpose();
    let si = linalg::solve(&s, &DMatrix::identity(m, m), "S = I + DᵀD")?;
    let ri = linalg::solve(&r, &DMatrix::identity(p, p), "R = I + DDᵀ")?;
    let at = a - b * &si * d.transpose() * c;
    let g_x = b * &si * b.transpose();
    let q_x = c.transpose() * &ri * c;
    let xs = care_general(&at, &g_x, &q_x)?;
    // Filter equation is the control equation of the dual.
    let zs = care_general(&at.transpose(), &q_x, &g_x)?;
    let xz = &xs.x * &zs.x;
    let lam = linalg::eigenvalues(&xz)?
        .iter()
        .map(|z| z.re)
        .fold(0.0, f64::max);
    let gamma_min = (1.0 + lam).sqrt();
    Ok(NcfRiccati {
        x: xs.x,
        z: zs.x,
        gamma_min,
        eps_max: 1.0 / gamma_min,
        residual_x: xs.residual,
        residual_z: zs.residual,
    })
}

/// Central controller (2.15) for `γ > γmin`, for positive feedback
/// `u = K∞ y` on `ps`:
/// `[A + BF + γ²L⁻ᵀZCᵀ(C + DF) | γ²L⁻ᵀZCᵀ ; BᵀX | −Dᵀ]`,
/// `F = −S⁻¹(DᵀC + BᵀX)`, `L = (1 − γ²)I + XZ`.
pub fn central_controller(ps: &StateSpace, ncf: &NcfRiccati, gamma: f64) -> Result<StateSpace> {
    if !gamma.is_finite() {
        return Err(LtiError::NonFinite {
            what: "gamma".into(),
        });
    }
    if gamma <= ncf.gamma_min {
        return Err(LtiError::GammaTooSmall {
            gamma,
            gamma_min: ncf.gamma_min,
        });
    }
    let (a, b, c, d) = (ps.a(), ps.b(), ps.c(), ps.d());
    let (n, m) = (ps.nstates(), ps.ninputs());
    if ncf.x.shape() != (n, n) || ncf.z.shape() != (n, n) {
        return Err(dim_err(
            "central controller",
            format!(
                "X, Z are {}x{}, the plant has {n} states",
                ncf.x.nrows(),
                ncf.x.ncols()
            ),
        ));
    }
    let s = DMatrix::identity(m, m) + d.transpose() * d;
    let f = -linalg::solve(
        &s,
        &(d.transpose() * c + b.transpose() * &ncf.x),
        "S = I + DᵀD",
    )?;
    let g2 = gamma * gamma;
    let l = DMatrix::identity(n, n) * (1.0 - g2) + &ncf.x * &ncf.z;
    // L⁻ᵀ Z Cᵀ = solve(Lᵀ, Z Cᵀ).
    let bk = linalg::solve(
        &l.transpose(),
        &(&ncf.z * c.transpose()),
        "L = (1 − γ²)I + XZ (γ too close to γmin)",
    )? * g2;
    let ak = a + b * &f + &bk * (c + d * &f);
    let ck = b.transpose() * &ncf.x;
    let dk = -d.transpose();
    StateSpace::new(ak, bk, ck, dk)
}

/// `[I; K](I − P K)⁻¹ [I P]` for positive feedback `u = K y`: inputs
/// `[w₁ (added to the measurement); w₂ (added to the plant input)]`,
/// outputs `[e = y + w₁; K e]`. Its `w₁ → e` block is the sensitivity
/// `(I − PK)⁻¹`, its `w₂ → e` block the disturbance-to-output map
/// `(I − PK)⁻¹P` of the thesis's RGA study; its `A` is the closed loop.
pub fn four_block_positive(p: &StateSpace, k: &StateSpace) -> Result<StateSpace> {
    if p.sample_time() != k.sample_time() {
        return Err(LtiError::SampleTimeMismatch(
            "plant and controller of a loop".into(),
        ));
    }
    let (np, nk) = (p.nstates(), k.nstates());
    let (ny, nu) = (p.noutputs(), p.ninputs());
    if k.ninputs() != ny || k.noutputs() != nu {
        return Err(dim_err(
            "closed loop",
            format!(
                "plant is {ny}x{nu} (outputs x inputs), controller is {}x{}, must be {nu}x{ny}",
                k.noutputs(),
                k.ninputs()
            ),
        ));
    }
    let (a, b, c, d) = (p.a(), p.b(), p.c(), p.d());
    let (ak, bk, ck, dk) = (k.a(), k.b(), k.c(), k.d());
    let e = linalg::solve(
        &(DMatrix::identity(ny, ny) - d * dk),
        &DMatrix::identity(ny, ny),
        "I − D·Dk (loop not well posed)",
    )?;
    let ce_x = &e * c;
    let ce_k = &e * d * ck;
    let de1 = e.clone();
    let de2 = &e * d;
    let cu_x = dk * &ce_x;
    let cu_k = ck + dk * &ce_k;
    let du1 = dk * &de1;
    let du2 = dk * &de2;
    let n = np + nk;
    let mut aa = DMatrix::zeros(n, n);
    aa.view_mut((0, 0), (np, np)).copy_from(&(a + b * &cu_x));
    aa.view_mut((0, np), (np, nk)).copy_from(&(b * &cu_k));
    aa.view_mut((np, 0), (nk, np)).copy_from(&(bk * &ce_x));
    aa.view_mut((np, np), (nk, nk))
        .copy_from(&(ak + bk * &ce_k));
    let mut bb = DMatrix::zeros(n, ny + nu);
    bb.view_mut((0, 0), (np, ny)).copy_from(&(b * &du1));
    bb.view_mut((0, ny), (np, nu))
        .copy_from(&(b * (DMatrix::identity(nu, nu) + &du2)));
    bb.view_mut((np, 0), (nk, ny)).copy_from(&(bk * &de1));
    bb.view_mut((np, ny), (nk, nu)).copy_from(&(bk * &de2));
    let mut cc = DMatrix::zeros(ny + nu, n);
    cc.view_mut((0, 0), (ny, np)).copy_from(&ce_x);
    cc.view_mut((0, np), (ny, nk)).copy_from(&ce_k);
    cc.view_mut((ny, 0), (nu, np)).copy_from(&cu_x);
    cc.view_mut((ny, np), (nu, nk)).copy_from(&cu_k);
    let mut dd = DMatrix::zeros(ny + nu, ny + nu);
    dd.view_mut((0, 0), (ny, ny)).copy_from(&de1);
    dd.view_mut((0, ny), (ny, nu)).copy_from(&de2);
    dd.view_mut((ny, 0), (nu, ny)).copy_from(&du1);
    dd.view_mut((ny, ny), (nu, nu)).copy_from(&du2);
    StateSpace::from_parts(aa, bb, cc, dd, p.sample_time())
}

/// Closed-loop poles of `u = K y` on `p` (positive feedback).
pub fn closed_loop_poles_positive(p: &StateSpace, k: &StateSpace) -> Result<Vec<linalg::C64>> {
    four_block_positive(p, k)?.poles()
}

/// Normalised-coprime stability margin (B.9) `b(P, K)` for positive feedback
/// `u = K y`: `1/‖[I; K](I − PK)⁻¹[I P]‖∞`, and 0 when the loop is not
/// internally stable (the usual definition).
pub fn ncf_margin(p: &StateSpace, k: &StateSpace) -> Result<f64> {
    let cl = four_block_positive(p, k)?;
    // hinf_norm checks the loop's stability from the poles it needs anyway.
    match hinf_norm(&cl) {
        Ok(h) => Ok(1.0 / h.norm),
        Err(LtiError::Unstable { .. }) => Ok(0.0),
        Err(e) => Err(e),
    }
}

/// How `γ` is chosen for a channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gamma {
    /// This value (must exceed `γmin`).
    Absolute(f64),
    /// `factor · γmin` (`factor > 1`; the thesis's values are 1.05 γmin).
    RelativeToMin(f64),
}

/// One channel of an LSDP design.
#[derive(Debug, Clone, PartialEq)]
pub struct LsdpChannelSpec {
    /// Indices of the plant's inputs and outputs in this channel (the same
    /// for both: the bearing's channels are square).
    pub io: Vec<usize>,
    /// Pre-compensator, one copy per input.
    pub cpre: LeadLagHz,
    /// Post-compensator `gain · I`.
    pub cpost_gain: f64,
    pub gamma: Gamma,
}

/// Two channels designed apart and joined block-diagonally (appendix B).
#[derive(Debug, Clone, PartialEq)]
pub struct LsdpSpec {
    pub vertical: LsdpChannelSpec,
    pub horizontal: LsdpChannelSpec,
}

impl LsdpSpec {
    /// The thesis's `K_LSDP`: channels (gaps l1, r1) and (l3, r3),
    /// `Cpost = 10000 I`, `c1`, `c2`, `γv = 7.0796`, `γh = 4.4222`.
    pub fn thesis() -> Self {
        LsdpSpec {
            vertical: LsdpChannelSpec {
                io: vec![0, 1],
                cpre: LeadLagHz::thesis_vertical(),
                cpost_gain: 10000.0,
                gamma: Gamma::Absolute(7.0796),
            },
            horizontal: LsdpChannelSpec {
                io: vec![2, 3],
                cpre: LeadLagHz::thesis_horizontal(),
                cpost_gain: 10000.0,
                gamma: Gamma::Absolute(4.4222),
            },
        }
    }
}

/// A designed channel.
#[derive(Debug, Clone)]
pub struct LsdpChannel {
    pub cpre: StateSpace,
    pub cpost: StateSpace,
    pub shaped_plant: StateSpace,
    pub ncf: NcfRiccati,
    pub gamma: f64,
    /// `K∞`, for the shaped plant.
    pub k_inf: StateSpace,
    /// `Cpre K∞ Cpost`, for the plant.
    pub controller: StateSpace,
    /// `b(Ps, K∞)` of this channel alone.
    pub margin: f64,
}

/// The joined design; matrices in the plant's input/output order.
#[derive(Debug, Clone)]
pub struct LsdpDesign {
    pub vertical: LsdpChannel,
    pub horizontal: LsdpChannel,
    pub eps_max_v: f64,
    pub eps_max_h: f64,
    pub gamma_min_v: f64,
    pub gamma_min_h: f64,
    pub gamma_v: f64,
    pub gamma_h: f64,
    /// `diag(Cpre_v, Cpre_h)`.
    pub cpre: StateSpace,
    /// `diag(Cpost_v, Cpost_h)`.
    pub cpost: StateSpace,
    /// `diag(K∞v, K∞h)`.
    pub k_inf: StateSpace,
    /// `K_LSDP = Cpre K∞ Cpost`, for `u = K y` on the plant.
    pub controller: StateSpace,
    /// (B.9) `b(Cpost P Cpre, K∞)` on the design plant.
    pub margin: f64,
    /// Wall time of the design, s.
    pub design_seconds: f64,
}

fn design_channel(plant: &StateSpace, spec: &LsdpChannelSpec) -> Result<LsdpChannel> {
    if !spec.cpost_gain.is_finite() || spec.cpost_gain == 0.0 {
        return Err(LtiError::InvalidParameter(format!(
            "post-compensator gain must be finite and non-zero, got {}",
            spec.cpost_gain
        )));
    }
    let cpre = spec.cpre.diagonal(plant.ninputs())?;
    let cpost = StateSpace::scalar_gain(spec.cpost_gain, plant.noutputs())?;
    let shaped_plant = shape_plant(&cpost, plant, &cpre)?;
    let ncf = ncf_riccati(&shaped_plant)?;
    let gamma = match spec.gamma {
        Gamma::Absolute(g) => g,
        Gamma::RelativeToMin(f) => {
            if !(f.is_finite() && f > 1.0) {
                return Err(LtiError::InvalidParameter(format!(
                    "gamma factor must exceed 1, got {f}"
                )));
            }
            f * ncf.gamma_min
        }
    };
    let k_inf = central_controller(&shaped_plant, &ncf, gamma)?;
    let controller = cpre.mul(&k_inf.mul(&cpost)?)?;
    let margin = ncf_margin(&shaped_plant, &k_inf)?;
    Ok(LsdpChannel {
        cpre,
        cpost,
        shaped_plant,
        ncf,
        gamma,
        k_inf,
        controller,
        margin,
    })
}

/// Designs the two channels apart and joins them: `plant_v`, `plant_h` are
/// the channel plants (the bearing's vertical and horizontal planes at
/// p = 0); the joined matrices take inputs/outputs `[v…, h…]`.
pub fn lsdp_design(
    plant_v: &StateSpace,
    plant_h: &StateSpace,
    spec: &LsdpSpec,
) -> Result<LsdpDesign> {
    let t0 = Instant::now();
    let v = design_channel(plant_v, &spec.vertical)?;
    let h = design_channel(plant_h, &spec.horizontal)?;
    let cpre = block_diag(&[&v.cpre, &h.cpre])?;
    let cpost = block_diag(&[&v.cpost, &h.cpost])?;
    let k_inf = block_diag(&[&v.k_inf, &h.k_inf])?;
    let controller = block_diag(&[&v.controller, &h.controller])?;
    // The joined loop is block-diagonal (up to the order of its inputs and
    // outputs), so its H∞ norm is the larger of the channels' and the
    // margin (B.9) the smaller of theirs: no third, 48-state norm.
    let margin = v.margin.min(h.margin);
    Ok(LsdpDesign {
        eps_max_v: v.ncf.eps_max,
        eps_max_h: h.ncf.eps_max,
        gamma_min_v: v.ncf.gamma_min,
        gamma_min_h: h.ncf.gamma_min,
        gamma_v: v.gamma,
        gamma_h: h.gamma,
        vertical: v,
        horizontal: h,
        cpre,
        cpost,
        k_inf,
        controller,
        margin,
        design_seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Splits a full plant into its two channels (`spec.*.io`), keeping exactly
/// each channel's states (structural pruning, exact at p = 0 where the
/// planes are decoupled), designs them, and permutes the joined matrices
/// back to the plant's input/output order. Refuses a plant whose channels
/// are coupled (spin ≠ 0): the thesis designs the planes apart at rest.
pub fn lsdp_design_from_plant(plant: &StateSpace, spec: &LsdpSpec) -> Result<LsdpDesign> {
    let (nv, nh) = (&spec.vertical.io, &spec.horizontal.io);
    let n_io = plant.ninputs();
    if plant.noutputs() != n_io {
        return Err(dim_err(
            "LSDP design",
            format!(
                "plant is {}x{}, the channel split needs a square plant",
                plant.noutputs(),
                n_io
            ),
        ));
    }
    let mut all: Vec<usize> = nv.iter().chain(nh).cloned().collect();
    all.sort_unstable();
    if all != (0..n_io).collect::<Vec<_>>() {
        return Err(LtiError::InvalidParameter(format!(
            "channel indices {nv:?} and {nh:?} must split the plant's {n_io} inputs/outputs"
        )));
    }
    let pv_full = plant.select(nv, nv)?;
    let ph_full = plant.select(nh, nh)?;
    let sv = pv_full.structural_states();
    let sh = ph_full.structural_states();
    let cross_vh = plant.select(nh, nv)?;
    let cross_hv = plant.select(nv, nh)?;
    let coupled = sv.iter().any(|i| sh.contains(i))
        || !cross_vh.structural_states().is_empty()
        || !cross_hv.structural_states().is_empty()
        || cross_vh.d().iter().any(|v| *v != 0.0)
        || cross_hv.d().iter().any(|v| *v != 0.0);
    if coupled {
        return Err(LtiError::InvalidParameter(
            "the vertical and horizontal channels of the plant are coupled (spin not zero?); \
             the LSDP design takes them apart at p = 0"
                .into(),
        ));
    }
    let d = lsdp_design(
        &pv_full.prune_structural()?,
        &ph_full.prune_structural()?,
        spec,
    )?;
    // Joined order is [nv…, nh…]; position of plant index j in it:
    let joined: Vec<usize> = nv.iter().chain(nh).cloned().collect();
    let perm: Vec<usize> = (0..n_io)
        .map(|j| joined.iter().position(|x| *x == j).unwrap_or(j))
        .collect();
    let reorder = |s: &StateSpace| s.select(&perm, &perm);
    Ok(LsdpDesign {
        cpre: reorder(&d.cpre)?,
        cpost: reorder(&d.cpost)?,
        k_inf: reorder(&d.k_inf)?,
        controller: reorder(&d.controller)?,
        ..d
    })
}

/// Margin (B.9) of a design on a (possibly spinning) plant:
/// `b(Cpost P Cpre, K∞)`, the robustness the design guarantees in the
/// shaped coordinates where it was computed.
pub fn lsdp_margin(design: &LsdpDesign, plant: &StateSpace) -> Result<f64> {
    let shaped = shape_plant(&design.cpost, plant, &design.cpre)?;
    ncf_margin(&shaped, &design.k_inf)
}

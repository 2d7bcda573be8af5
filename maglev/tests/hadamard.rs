//! Hadamard-weighted H∞-Frobenius loop shaping (issue 7; thesis seed 002,
//! §2.3.1, §4.1–4.2, appendix C).
//!
//! Python references: /work/main/oracles/hadamard/hadamard_ref.py,
//! stage3.py, check_min.py (numpy 2.4, scipy 1.17): the same Kronecker plant
//! built independently in numpy, the full-information Riccati equation by
//! scipy.linalg.solve_continuous_are (indefinite R, cross term), γopt by a
//! secant on the escaping eigenvalue, the 1176-state K_h = F_l(J, vec⁻¹ q)
//! formed in full, its Hankel singular values by the square-root method on
//! scipy Lyapunov solutions, margins on a 400-point grid refined by golden
//! section. γ = 1.01 γopt throughout. stage4.py checks the α = 10, 100
//! γ brackets and full-order margins (stage3.py crashed there: its plain
//! secant stepped into a γ where scipy refuses the Hamiltonian).

use std::f64::consts::PI;

use maglev::lti::grid::log_grid;
use maglev::lti::hadamard::*;
use maglev::lti::{
    block_diag, four_block_positive, lsdp_design_from_plant, shape_plant, LsdpSpec, StateSpace,
};
use maglev::rigs::bearing::hadamard::{
    bearing_hadamard_weight, disturbance_peaks, hadamard_design, DisturbancePeaks,
};
use maglev::rigs::bearing::{self, BearingRig};
use nalgebra::DMatrix;

fn plant_at(rpm: f64) -> StateSpace {
    let lm = bearing::linear_model(
        &BearingRig::built_in().unwrap().params(),
        bearing::rpm_to_rad_s(rpm),
    );
    StateSpace::new(lm.a, lm.b, lm.c, lm.d).unwrap()
}

fn shaped(rpm: f64) -> StateSpace {
    let spec = LsdpSpec::thesis();
    let cv = spec.vertical.cpre.to_state_space().unwrap();
    let ch = spec.horizontal.cpre.to_state_space().unwrap();
    let cpre = block_diag(&[&cv, &cv, &ch, &ch]).unwrap();
    let cpost = StateSpace::scalar_gain(1e4, 4).unwrap();
    shape_plant(&cpost, &plant_at(rpm), &cpre).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn weight_has_alpha_on_the_cross_terms_of_the_d2_to_y1_block_only() {
    let w = bearing_hadamard_weight(10.0).unwrap();
    assert_eq!(w.shape(), (8, 8));
    for i in 0..8 {
        for j in 0..8 {
            let cross = i >= 4 && j >= 4 && ((i - 4 < 2) != (j - 4 < 2));
            assert_eq!(w[(i, j)], if cross { 11.0 } else { 1.0 }, "({i},{j})");
        }
    }
    assert!(bearing_hadamard_weight(-1.0).is_err());
    assert!(bearing_hadamard_weight(f64::NAN).is_err());
}

#[test]
fn kronecker_plant_has_288_states_and_reproduces_weighted_vec_t11() {
    let gp = GeneralizedPlant::loop_shaping(&shaped(10000.0)).unwrap();
    assert_eq!(gp.sizes(), (8, 8, 4, 4));
    let par = lq_parametrisation(&gp).unwrap();
    assert!(par.abscissa_f0 < 0.0 && par.abscissa_h0 < 0.0);
    let w = bearing_hadamard_weight(100.0).unwrap();
    let kp = kronecker_plant(&gp, &par, &w).unwrap();
    assert_eq!(kp.nstates(), 288);
    let fi = kp.weighted();
    let gw = StateSpace::new(fi.a.clone(), fi.b1.clone(), fi.c1.clone(), fi.d11.clone()).unwrap();
    assert!(gw.is_stable().unwrap());
    let t11 = t11(&gp, &par).unwrap();
    for x in [0.05, 3.0, 300.0, 3e4] {
        let v = gw.freq_resp(x).unwrap();
        let t = t11.freq_resp(x).unwrap();
        let mut err = 0.0f64;
        let mut scale = 0.0f64;
        for j in 0..8 {
            for i in 0..8 {
                let e = t[(i, j)] * w[(i, j)];
                err = err.max((v[(i + 8 * j, 0)] - e).norm());
                scale = scale.max(e.norm());
            }
        }
        assert!(err <= 1e-9 * scale, "ω = {x}: {err:e} vs {scale:e}");
    }
}

#[test]
fn affine_closed_loop_equals_the_loop_with_the_youla_controller() {
    // A static Q (not optimal, just some Q): Ḡ's closed loop with q = vec Q
    // must equal F_l(G, F_l(J, Q)) = [K; I](I − Ps K)⁻¹[I Ps] (rows [u; y]).
    let ps = shaped(10000.0);
    let gp = GeneralizedPlant::loop_shaping(&ps).unwrap();
    let par = lq_parametrisation(&gp).unwrap();
    let kp = kronecker_plant(&gp, &par, &DMatrix::from_element(8, 8, 1.0)).unwrap();
    let q0 = DMatrix::from_fn(4, 4, |i, j| 1e-3 * ((i + 2 * j) as f64).sin());
    let q = StateSpace::gain(DMatrix::from_column_slice(16, 1, q0.as_slice())).unwrap();
    let central = FiCentral {
        k_x: DMatrix::zeros(16, 288),
        k_w: q.d().clone(),
        abscissa: -1.0,
    };
    let cl = kp.closed_loop_vec(&central).unwrap();
    let k = youla_controller(&gp, &par, &vec_inverse(&q, 4, 4).unwrap()).unwrap();
    assert_eq!(k.nstates(), 24);
    let fb = four_block_positive(&ps, &k).unwrap();
    assert!(fb.is_stable().unwrap());
    for x in [0.1, 10.0, 1000.0] {
        let v = cl.freq_resp(x).unwrap();
        let t = fb.freq_resp(x).unwrap();
        let mut err = 0.0f64;
        for j in 0..8 {
            for i in 0..8 {
                // four_block rows are [e; K e], F_l(G, K) rows [u; y].
                let ti = if i < 4 { i + 4 } else { i - 4 };
                err = err.max((v[(i + 8 * j, 0)] - t[(ti, j)]).norm());
            }
        }
        assert!(err < 1e-8, "ω = {x}: {err:e}");
    }
    // vec⁻¹ of a dynamic q repeats its states once per column.
    let qd = StateSpace::new(
        DMatrix::from_element(1, 1, -2.0),
        DMatrix::from_element(1, 1, 1.0),
        DMatrix::from_fn(16, 1, |i, _| i as f64),
        DMatrix::zeros(16, 1),
    )
    .unwrap();
    let qm = vec_inverse(&qd, 4, 4).unwrap();
    assert_eq!(qm.nstates(), 4);
    let v = qm.freq_resp(1.0).unwrap();
    let s = qd.freq_resp(1.0).unwrap();
    assert!((v[(1, 2)] - s[(1 + 4 * 2, 0)]).norm() < 1e-14);
    assert!(vec_inverse(&qd, 4, 3).is_err());
}

#[allow(clippy::too_many_arguments)]
fn fi(
    a: &[f64],
    b1: &[f64],
    b2: &[f64],
    c1: &[f64],
    d11: &[f64],
    d12: &[f64],
    n: usize,
    p: usize,
) -> FullInformation {
    FullInformation {
        a: DMatrix::from_row_slice(n, n, a),
        b1: DMatrix::from_row_slice(n, 1, b1),
        b2: DMatrix::from_row_slice(n, 1, b2),
        c1: DMatrix::from_row_slice(p, n, c1),
        d11: DMatrix::from_row_slice(p, 1, d11),
        d12: DMatrix::from_row_slice(p, 1, d12),
    }
}

#[test]
fn full_information_solver_finds_known_optimal_gammas() {
    // (a) ẋ = −x + w + u, z = [x; u]: γopt = 1/sqrt(b² + a²/c²) = 1/√2
    // (closed form; the optimum is where the Hamiltonian reaches the axis).
    // (b) model matching min‖t1 + t2 q‖∞, t1 = (s+3)/(s+1), t2 = (1−s)/(1+s):
    // interpolation at the zero s = 1 of t2 gives γopt = |t1(1)| = 2 (q = −1).
    // (c) (b) with a constant second output 1·w: γopt = √(4 + 1), floor γ0 = 1.
    let cases = [
        (
            fi(
                &[-1.0],
                &[1.0],
                &[1.0],
                &[1.0, 0.0],
                &[0.0, 0.0],
                &[0.0, 1.0],
                1,
                2,
            ),
            0.5f64.sqrt(),
            0.0,
        ),
        (
            fi(
                &[-1.0, 0.0, 0.0, -1.0],
                &[1.0, 0.0],
                &[0.0, 1.0],
                &[2.0, 2.0],
                &[1.0],
                &[-1.0],
                2,
                1,
            ),
            2.0,
            0.0,
        ),
        (
            fi(
                &[-1.0, 0.0, 0.0, -1.0],
                &[1.0, 0.0],
                &[0.0, 1.0],
                &[2.0, 2.0, 0.0, 0.0],
                &[1.0, 1.0],
                &[-1.0, 0.0],
                2,
                2,
            ),
            5.0f64.sqrt(),
            1.0,
        ),
    ];
    for (k, (p, gopt, floor)) in cases.iter().enumerate() {
        assert!((p.gamma_floor().unwrap() - floor).abs() < 1e-12, "case {k}");
        let s = fi_gamma_search(p, 100.0, 1e-7, 80).unwrap();
        assert!(
            rel(s.gamma_opt, *gopt) < 1e-5,
            "case {k}: {} vs {gopt}",
            s.gamma_opt
        );
        assert!(s.gamma_infeasible <= s.gamma_opt);
        for st in &s.steps {
            if let Some(r) = st.residual {
                assert!(r < 1e-8, "case {k}: residual {r:e} at γ {}", st.gamma);
            }
        }
        // Central controller above the optimum: stable loop, norm ≤ γ.
        let g = 1.05 * gopt;
        let r = p.riccati(g).unwrap();
        assert!(r.care.residual < 1e-10);
        let c = p.central(&r).unwrap();
        let q = p.controller(&c).unwrap();
        assert!(q.is_stable().unwrap());
        let n = p.a.nrows();
        let cl = StateSpace::new(
            &p.a + &p.b2 * &c.k_x,
            &p.b1 + &p.b2 * &c.k_w,
            &p.c1 + &p.d12 * &c.k_x,
            &p.d11 + &p.d12 * &c.k_w,
        )
        .unwrap();
        let nrm = maglev::lti::hinf_norm(&cl).unwrap().norm;
        assert!(
            nrm <= g * (1.0 + 1e-9) && nrm >= *gopt * (1.0 - 1e-9),
            "case {k}: {nrm} n {n}"
        );
        // Below the optimum no admissible X.
        let below = p.riccati(0.98 * gopt);
        assert!(below.map(|r| r.x_eig_min < 0.0).unwrap_or(true), "case {k}");
    }
    let bad = fi(
        &[-1.0],
        &[1.0],
        &[1.0],
        &[1.0, 0.0],
        &[0.0, 0.0],
        &[0.0, 0.0],
        1,
        2,
    );
    assert!(bad.gamma_floor().is_err(), "D12 = 0 must be refused (A.5)");
}

/// Thesis Table 4.3, K_0h.
const TABLE_4_3_ALPHA0: [f64; 8] = [
    3.4226, 3.3562, 3.2090, 3.1379, 1.7702, 1.7379, 1.6047, 1.5691,
];
/// Python (check_min.py, the full 1176-state K_h at γ = 1.01 γopt).
const PY_HSV_ALPHA0: [f64; 8] = [
    3.363071, 3.29819, 3.180732, 3.110107, 1.749632, 1.717925, 1.596148, 1.560804,
];

/// Python σ9…σ18 of the same full-order K_h (check_min.py, stage3.py).
const PY_HSV_ALPHA0_9_18: [f64; 10] = [
    0.270072, 0.263806, 0.161841, 0.154906, 0.09571014, 0.09379952, 0.05501482, 0.05184588,
    0.01523074, 0.01099470,
];

#[test]
fn design_alpha0_orders_margins_hankel_values_and_checks() {
    let d = hadamard_design(0.0, 24).unwrap();
    eprintln!("α = 0: {:?}", d.timings);
    // Orders: structural as the thesis (1176, 1188), reduced 24 → 36.
    assert_eq!(d.kronecker_order, 288);
    assert_eq!(d.synthesis_order, 1176);
    assert_eq!(d.controller_order_full, 1188);
    assert_eq!(d.k_hr.nstates(), 24);
    assert_eq!(d.reduced_controller_order, 36);
    assert_eq!(d.controller.nstates(), 36);
    // γ: python secant 11.122360761 (γopt); bracket and factor.
    // The iteration stops at a bracket of relative width 1e-3, which must
    // contain python's value.
    assert!(
        rel(d.gamma_opt, 11.122360761) < 1e-3,
        "γopt {}",
        d.gamma_opt
    );
    assert!(d.gamma_lower <= 11.122360761 * (1.0 + 1e-9) && 11.122360761 <= d.gamma_opt);
    assert!(d.gamma_opt - d.gamma_lower <= 1e-3 * d.gamma_opt);
    assert!(
        d.gamma_evaluations <= 12,
        "{} Riccati equations",
        d.gamma_evaluations
    );
    // The 30 s budget is a benchmark's (`maglev-bench --synthesis`), not a
    // test's: these machines are shared.
    assert!(rel(d.gamma, 1.01 * d.gamma_opt) < 1e-12);
    assert!(d.weighted_norm <= d.gamma * (1.0 + 1e-6) && d.weighted_norm > d.gamma_opt * 0.999);
    assert!(d.riccati_residual < 1e-8 && d.riccati_residual_max < 1e-8);
    // Margins (2.28): thesis 0.1408 (full and reduced) within 3 %; python
    // 0.14162337 (affine closed loop) within 0.3 %.
    assert!(rel(d.margin_full, 0.1408) < 0.03, "{}", d.margin_full);
    assert!(rel(d.margin_reduced, 0.1408) < 0.03, "{}", d.margin_reduced);
    assert!(rel(d.margin_full, 0.14162337) < 3e-3, "{}", d.margin_full);
    assert!(rel(d.margin_reduced, d.margin_full) < 1e-3);
    // Hankel singular values: leading 8 within 3 % of Table 4.3 and 0.5 % of
    // python's full-order K_h.
    let h = &d.hankel_singular_values;
    assert!(h.len() >= 30);
    for i in 0..8 {
        assert!(
            rel(h[i], TABLE_4_3_ALPHA0[i]) < 0.03,
            "σ{} {} vs {}",
            i + 1,
            h[i],
            TABLE_4_3_ALPHA0[i]
        );
        assert!(
            rel(h[i], PY_HSV_ALPHA0[i]) < 5e-3,
            "σ{} {} vs py {}",
            i + 1,
            h[i],
            PY_HSV_ALPHA0[i]
        );
    }
    // σ9…σ18 (run-to-run and cut-dependent before the state scaling of
    // q and K_h,m): within 2 % of python's full-order K_h (stage3.py,
    // out_stage3_a0.txt; its γ is 3e-4 lower, which accounts for most of
    // the difference).
    for (i, py) in PY_HSV_ALPHA0_9_18.iter().enumerate() {
        assert!(
            rel(h[8 + i], *py) < 0.02,
            "σ{} {} vs py {py}",
            i + 9,
            h[8 + i]
        );
    }
    let tail: f64 = 2.0 * h[24..].iter().sum::<f64>();
    assert!(rel(d.error_bound, tail) < 1e-12);
    assert!(d.kh_realisation_error < 1e-6, "{}", d.kh_realisation_error);
    // A.1–A.7 computed.
    let reg = d.regularity.as_ref().unwrap();
    assert!(reg.passed, "{reg:?}");
    assert!(reg.a1_abscissa_f0 < 0.0 && reg.a6_lq_abscissa < 0.0 && reg.a5_min_rel_sigma > 0.5);
    // K_r = Cpre K_hr Cpost stabilises the bearing at 10000 and 20000 rpm.
    for rpm in [10000.0, 20000.0] {
        let cl = four_block_positive(&plant_at(rpm), &d.controller).unwrap();
        assert!(cl.is_stable().unwrap(), "{rpm} rpm");
    }
    assert!(d.rga.at_10hz > 0.0 && d.rga.peak >= d.rga.at_10hz);
}

/// Three designs (the whole test about 15 s alone here).
#[test]
fn alpha_sweep_margins_rga_and_disturbance_against_k_lsdp() {
    let params = BearingRig::built_in().unwrap().params();
    let lsdp = lsdp_design_from_plant(&plant_at(0.0), &LsdpSpec::thesis()).unwrap();
    let rga_l = rga_numbers(&plant_at(10000.0), &lsdp.controller).unwrap();
    let pk_l: Vec<DisturbancePeaks> = [10000.0, 20000.0]
        .iter()
        .map(|r| disturbance_peaks(&params, *r, &lsdp.controller, 100.0).unwrap())
        .collect();
    eprintln!("K_LSDP: rga {rga_l:?} peaks {pk_l:?}");
    let mut out = Vec::new();
    for (alpha, full, red) in [
        (0.0, 0.1408, 0.1408),
        (10.0, 0.1387, 0.1387),
        (100.0, 0.1352, 0.1339),
    ] {
        let d = hadamard_design(alpha, 24).unwrap();
        let pk: Vec<DisturbancePeaks> = [10000.0, 20000.0]
            .iter()
            .map(|r| disturbance_peaks(&params, *r, &d.controller, 100.0).unwrap())
            .collect();
        eprintln!(
            "α {alpha}: γopt {} ({} Riccati) γ {} q order {} (cut {:e}) K_h,m {} margin {} {} hsv {:?} bound {} rga {:?} peaks {pk:?} t {:?}",
            d.gamma_opt,
            d.gamma_evaluations,
            d.gamma,
            d.q_numerical_order,
            d.q_hsv_cut,
            d.kh_numerical_order,
            d.margin_full,
            d.margin_reduced,
            &d.hankel_singular_values[..30],
            d.error_bound,
            d.rga,
            d.timings
        );
        assert!(
            d.kh_abscissa < 0.0,
            "α {alpha}: K_h,m abscissa {}",
            d.kh_abscissa
        );
        assert!(d.riccati_residual_max < 1e-8, "α {alpha}");
        // The work, not the time (the benchmark measures that): a slow
        // γ-iteration shows as Riccati equations.
        assert!(
            d.gamma_evaluations <= 12,
            "α {alpha}: {}",
            d.gamma_evaluations
        );
        assert!(
            rel(d.margin_full, full) < 0.03,
            "α {alpha} full {}",
            d.margin_full
        );
        assert!(
            rel(d.margin_reduced, red) < 0.03,
            "α {alpha} reduced {}",
            d.margin_reduced
        );
        // Each reduced controller as a controller process loads and runs
        // it: the file's loader accepts it (sampled loop stable at the
        // rig's spin, Tustin at 5 kHz), and in the sampled closed loop
        // with the linearised magnets at 10000 rpm the 100 N step leaves
        // the rotor levitated. (tests/tests/bearing.rs runs α = 100 as
        // four processes, bit-identical to this loop.)
        let rig = BearingRig::built_in().unwrap();
        use maglev::rigs::bearing::controller_file;
        let file = controller_file::hadamard_file(&d, 10000.0, &rig).unwrap();
        assert_eq!(file.provenance.design["alpha"], alpha);
        let checked = controller_file::check(&file.to_toml(controller_file::HEADER), "K_r", &rig)
            .unwrap_or_else(|e| panic!("α {alpha}: {e}"));
        let loaded = controller_file::discrete_controller(&checked).unwrap();
        let linear = BearingRig::parse(
            &maglev::rigs::bearing::thesis_rig_text()
                .replace("magnets = \"nonlinear\"", "magnets = \"linearised\"")
                .replace("clearance_m = 0.25e-3", "clearance_m = 0.54e-3"),
            "linearised",
        )
        .unwrap();
        let mut sim = bearing::BearingSim::new(&linear);
        let periods = (0.8 / linear.control_period_s()).round() as usize;
        let trace =
            bearing::run_closed_loop(&mut sim, &loaded, periods, bearing::Timing::OneStepDelay);
        let peak = trace.peak_gaps();
        assert!(
            peak[0] > 300e-6 && peak.iter().all(|p| *p < linear.touchdown.clearance_m),
            "α {alpha}: peaks {peak:?}"
        );
        out.push((d, pk));
    }
    assert!(
        out[0].0.margin_full > out[1].0.margin_full && out[1].0.margin_full > out[2].0.margin_full
    );
    // Thesis finding: RGA at 10 Hz and horizontal peak fall from α = 0 to
    // 100, and are below K_LSDP's for α = 100.
    assert!(out[2].0.rga.at_10hz < out[0].0.rga.at_10hz);
    assert!(out[2].0.rga.at_10hz < rga_l.at_10hz);
    #[allow(clippy::needless_range_loop)]
    for k in 0..2 {
        assert!(
            out[2].1[k].horizontal_peak < out[0].1[k].horizontal_peak,
            "spin {k}"
        );
        assert!(
            out[2].1[k].horizontal_peak < pk_l[k].horizontal_peak,
            "spin {k}"
        );
    }
    let _ = PI;
}

/// The curves `--plot` draws: the RGA number of a system worked by hand,
/// the singular values of a known system, the grid.
#[test]
fn plotted_curves_of_known_systems() {
    // K = 0: the map is P itself. P = [[1, 2], [3, 4]] (static):
    // Λ = P ∘ P⁻ᵀ = [[-2, 3], [3, -2]], Σ|Λ − I| = 3 + 3 + 3 + 3 = 12.
    let p = StateSpace::new(
        DMatrix::zeros(0, 0),
        DMatrix::zeros(0, 2),
        DMatrix::zeros(2, 0),
        DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 3.0, 4.0]),
    )
    .unwrap();
    let k0 = StateSpace::new(
        DMatrix::zeros(0, 0),
        DMatrix::zeros(0, 2),
        DMatrix::zeros(2, 0),
        DMatrix::zeros(2, 2),
    )
    .unwrap();
    let r = rga_curve(&p, &k0, &[0.1, 10.0]).unwrap();
    assert!(r.iter().all(|v| (v - 12.0).abs() < 1e-12), "{r:?}");
    // diag(3/(s+1), 1/(s+1)) at 1/(2π) Hz (ω = 1): 3/√2 and 1/√2.
    let sys = StateSpace::new(
        DMatrix::from_diagonal_element(2, 2, -1.0),
        DMatrix::from_row_slice(2, 2, &[3.0, 0.0, 0.0, 1.0]),
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 2),
    )
    .unwrap();
    let s = sigma_curve(&sys, &[1.0 / (2.0 * PI)]).unwrap();
    assert!((s[0][0] - 3.0 / 2f64.sqrt()).abs() < 1e-12, "{s:?}");
    assert!((s[0][1] - 1.0 / 2f64.sqrt()).abs() < 1e-12, "{s:?}");
    let grid = log_grid(0.1, 1000.0, 5);
    assert_eq!(grid.len(), 5);
    assert!((grid[0] - 0.1).abs() < 1e-15 && (grid[4] - 1000.0).abs() < 1e-9);
    assert!((grid[2] - 10.0).abs() < 1e-12);
}

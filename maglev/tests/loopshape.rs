//! McFarlane–Glover loop shaping on the bearing (rig 3) against the thesis
//! (seed 002, appendix B) and an independent Python implementation.
//!
//! Python references: oracles/lti/loopshape_ref.py, with the model of
//! oracles/lti/bearing_model.py (numpy 2.4, scipy 1.17, python-control 0.10.2, slycot
//! 0.7.1): the 12-state model built from docs/rigs.md, Riccati equations by
//! scipy.linalg.solve_continuous_are, the central controller (2.15) in
//! numpy, margins and sensitivity peaks by control.linfnorm (SLICOT AB13DD)
//! on the closed loop, positive feedback `u = K y`.
//!
//! The plant comes from `maglev::rigs::bearing` (built from Table 3.1 with `Jy`
//! corrected).

use std::f64::consts::PI;

use maglev::lti::{
    self, c2d_tustin, c2d_zoh, central_controller, four_block_positive, lsdp_design,
    lsdp_design_from_plant, lsdp_margin, ncf_margin, ncf_riccati, rga_number, sensitivity_peaks,
    Gamma, Iso14839Zone, LsdpSpec, LtiError, SensitivityPoint, StateSpace,
};
use maglev::rigs::bearing::{self, BearingRig};
use nalgebra::{Complex, DMatrix};

type C64 = Complex<f64>;

fn ss(lm: bearing::LinearModel) -> StateSpace {
    StateSpace::new(lm.a, lm.b, lm.c, lm.d).unwrap()
}

fn params() -> bearing::BearingParams {
    BearingRig::built_in().unwrap().params()
}

fn plant_at_rpm(rpm: f64) -> StateSpace {
    ss(bearing::linear_model(&params(), rpm * PI / 30.0))
}

fn thesis_design() -> lti::LsdpDesign {
    let p = params();
    lsdp_design(
        &ss(bearing::vertical_block(&p)),
        &ss(bearing::horizontal_block(&p)),
        &LsdpSpec::thesis(),
    )
    .unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Table B.1, poles of K_LSDP.
const TABLE_B1_POLES: [(f64, f64); 36] = [
    (-7.5398e3, 0.0),
    (-4.3982e3, 0.0),
    (-6.2832e-2, 0.0),
    (-7.5398e3, 0.0),
    (-4.3982e3, 0.0),
    (-6.2831e-2, 0.0),
    (-8.3003e3, 0.0),
    (-8.2847e3, 0.0),
    (-4.6937e3, 1.9466e3),
    (-4.6937e3, -1.9466e3),
    (-4.6633e3, 1.9499e3),
    (-4.6633e3, -1.9499e3),
    (-2.9993e2, 0.0),
    (-2.9938e2, 0.0),
    (-1.9522e2, 0.0),
    (-1.9500e2, 0.0),
    (-7.3496e1, 0.0),
    (-7.3490e1, 0.0),
    (-7.5398e3, 0.0),
    (-4.3982e3, 0.0),
    (-6.2832e-2, 0.0),
    (-7.5398e3, 0.0),
    (-4.3982e3, 0.0),
    (-6.2832e-2, 0.0),
    (-7.8663e3, 0.0),
    (-7.8560e3, 0.0),
    (-4.0444e3, 1.4671e3),
    (-4.0444e3, -1.4671e3),
    (-4.0029e3, 1.4464e3),
    (-4.0029e3, -1.4464e3),
    (-2.2876e2, 0.0),
    (-2.2829e2, 0.0),
    (-1.0960e2, 0.0),
    (-1.0954e2, 0.0),
    (-6.1691e1, 0.0),
    (-6.1685e1, 0.0),
];

/// K∞ poles from the Python implementation (numpy.linalg.eigvals of
/// eq. 2.15's A matrix), vertical then horizontal.
const PY_KINF_POLES: [(f64, f64); 24] = [
    (-8300.19984439, 0.0),
    (-8284.70671857, 0.0),
    (-4693.55284453, -1946.57421236),
    (-4693.55284453, 1946.57421236),
    (-4663.15619257, -1949.92548911),
    (-4663.15619257, 1949.92548911),
    (-299.92655509, 0.0),
    (-299.38153706, 0.0),
    (-195.22076405, 0.0),
    (-195.00293755, 0.0),
    (-73.49619302, 0.0),
    (-73.48966929, 0.0),
    (-7866.37163125, 0.0),
    (-7856.13897749, 0.0),
    (-4044.72896392, -1467.29171045),
    (-4044.72896392, 1467.29171045),
    (-4003.2256318, -1446.62432123),
    (-4003.2256318, 1446.62432123),
    (-228.76391423, 0.0),
    (-228.28573701, 0.0),
    (-109.59993843, 0.0),
    (-109.53935657, 0.0),
    (-61.69080308, 0.0),
    (-61.68496556, 0.0),
];

/// Greedy one-to-one match: for each reference pole the nearest unused
/// computed pole; returns the largest relative distance.
fn worst_match(computed: &[C64], reference: &[(f64, f64)]) -> f64 {
    assert_eq!(computed.len(), reference.len());
    let mut used = vec![false; computed.len()];
    let mut worst: f64 = 0.0;
    for (re, im) in reference {
        let r = C64::new(*re, *im);
        let (k, d) = computed
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, c)| (k, (c - r).norm() / r.norm()))
            .min_by(|a, b| a.1.partial_cmp(&b.1).unwrap())
            .unwrap();
        used[k] = true;
        worst = worst.max(d);
    }
    worst
}

#[test]
fn shaped_plants_have_the_thesis_eps_max_and_gamma_min() {
    let d = thesis_design();
    // Thesis (B.3), (B.7) and issue 6: 0.1483, 0.2374; γmin 6.743, 4.212.
    assert!(
        rel(d.eps_max_v, 0.1483) < 0.005,
        "eps_max_v {}",
        d.eps_max_v
    );
    assert!(
        rel(d.eps_max_h, 0.2374) < 0.005,
        "eps_max_h {}",
        d.eps_max_h
    );
    assert!(
        rel(d.gamma_min_v, 6.743) < 0.005,
        "gamma_min_v {}",
        d.gamma_min_v
    );
    assert!(
        rel(d.gamma_min_h, 4.212) < 0.005,
        "gamma_min_h {}",
        d.gamma_min_h
    );
    // Python (scipy solve_continuous_are): much tighter.
    assert!(
        rel(d.gamma_min_v, 6.742456428111883) < 1e-8,
        "{}",
        d.gamma_min_v
    );
    assert!(
        rel(d.gamma_min_h, 4.211663187225593) < 1e-8,
        "{}",
        d.gamma_min_h
    );
    assert!(rel(d.eps_max_v, 0.14831389874921802) < 1e-8);
    assert!(rel(d.eps_max_h, 0.237435890655526) < 1e-8);
    // Every Riccati solution passed its residual check, and tightly.
    for ch in [&d.vertical, &d.horizontal] {
        assert!(
            ch.ncf.residual_x < 1e-12,
            "X residual {}",
            ch.ncf.residual_x
        );
        assert!(
            ch.ncf.residual_z < 1e-12,
            "Z residual {}",
            ch.ncf.residual_z
        );
        assert_eq!(ch.shaped_plant.nstates(), 12);
    }
    assert_eq!((d.gamma_v, d.gamma_h), (7.0796, 4.4222));
}

#[test]
fn k_lsdp_has_order_36_and_the_poles_of_table_b1() {
    let d = thesis_design();
    assert_eq!(d.controller.nstates(), 36);
    assert_eq!((d.controller.ninputs(), d.controller.noutputs()), (4, 4));
    let poles = d.controller.poles().unwrap();
    let w = worst_match(&poles, &TABLE_B1_POLES);
    assert!(w < 0.005, "worst pole mismatch against Table B.1: {w}");
    // Against Python's K∞ (the printed table has 5 digits; Python has more).
    let kp = d.k_inf.poles().unwrap();
    let w = worst_match(&kp, &PY_KINF_POLES);
    assert!(w < 1e-7, "worst K∞ pole mismatch against Python: {w}");
}

#[test]
fn k_lsdp_margin_on_the_rest_plant_is_the_thesis_value() {
    let d = thesis_design();
    // Thesis (B.9): 0.1414. Python (AB13DD on the closed loop): 0.1414393232116596.
    assert!(rel(d.margin, 0.1414) < 0.005, "margin {}", d.margin);
    assert!(
        rel(d.margin, 0.1414393232116596) < 1e-8,
        "margin {}",
        d.margin
    );
    // The design guarantees at least 1/γv on the vertical channel.
    assert!(d.vertical.margin >= 1.0 / d.gamma_v);
    assert!(rel(d.horizontal.margin, 0.2264606589729992) < 1e-8);
    // The same through the public margin of a design on a full 12-state plant.
    let m0 = lsdp_margin(&d, &plant_at_rpm(0.0)).unwrap();
    assert!(rel(m0, 0.1414393232116596) < 1e-8, "{m0}");
}

#[test]
fn k_lsdp_stabilises_the_bearing_at_rest_and_spinning() {
    let d = thesis_design();
    // (rpm, Python closed-loop abscissa of (P, K_LSDP), Python margin b(Ps, K∞))
    let cases = [
        (0.0, -47.07687671936388, 0.14143932321227382),
        (10000.0, -35.82349175454742, 0.12282570569405604),
        (20000.0, -26.864691934805442, 0.09185673632921063),
    ];
    for (rpm, abscissa, margin) in cases {
        let p = plant_at_rpm(rpm);
        let cl = four_block_positive(&p, &d.controller).unwrap();
        assert_eq!(cl.nstates(), 48);
        let s = cl.stability_abscissa().unwrap();
        assert!(s < 0.0, "closed loop unstable at {rpm} rpm: {s}");
        assert!(
            (s - abscissa).abs() < 1e-6 * abscissa.abs(),
            "{rpm} rpm: {s} vs {abscissa}"
        );
        let m = lsdp_margin(&d, &p).unwrap();
        assert!(rel(m, margin) < 1e-7, "{rpm} rpm: margin {m} vs {margin}");
    }
    // The thesis's convention is positive feedback: the same controller with
    // negative feedback (u = −K y) destabilises the rotor.
    let p = plant_at_rpm(0.0);
    let cl = four_block_positive(&p, &d.controller.neg()).unwrap();
    assert!(cl.stability_abscissa().unwrap() > 100.0);
    assert_eq!(ncf_margin(&d.shaped_plant(), &d.k_inf.neg()).unwrap(), 0.0);
}

trait Shaped {
    fn shaped_plant(&self) -> StateSpace;
}
impl Shaped for lti::LsdpDesign {
    fn shaped_plant(&self) -> StateSpace {
        lti::block_diag(&[&self.vertical.shaped_plant, &self.horizontal.shaped_plant]).unwrap()
    }
}

#[test]
fn design_from_the_full_plant_equals_design_from_the_blocks() {
    let d = thesis_design();
    let f = lsdp_design_from_plant(&plant_at_rpm(0.0), &LsdpSpec::thesis()).unwrap();
    assert_eq!(f.controller.nstates(), 36);
    assert!(rel(f.eps_max_v, d.eps_max_v) < 1e-12);
    assert!(rel(f.eps_max_h, d.eps_max_h) < 1e-12);
    assert!(rel(f.margin, d.margin) < 1e-9);
    for w in [1.0, 60.0, 1000.0] {
        let a = f.controller.freq_resp(w).unwrap();
        let b = d.controller.freq_resp(w).unwrap();
        assert!((&a - &b).norm() < 1e-9 * b.norm(), "ω = {w}");
    }
    // A spinning plant couples the planes: refused, not silently designed.
    let e = lsdp_design_from_plant(&plant_at_rpm(10000.0), &LsdpSpec::thesis()).unwrap_err();
    assert!(matches!(e, LtiError::InvalidParameter(_)), "{e}");
    assert!(e.to_string().contains("coupled"), "{e}");
}

#[test]
fn gamma_must_exceed_gamma_min() {
    let p = params();
    let mut spec = LsdpSpec::thesis();
    spec.vertical.gamma = Gamma::Absolute(6.7);
    let e = lsdp_design(
        &ss(bearing::vertical_block(&p)),
        &ss(bearing::horizontal_block(&p)),
        &spec,
    )
    .unwrap_err();
    assert!(matches!(e, LtiError::GammaTooSmall { .. }), "{e}");
    assert!(e.to_string().contains("gamma_min"), "{e}");
    // The thesis's γ are 1.05 γmin.
    spec.vertical.gamma = Gamma::RelativeToMin(1.05);
    spec.horizontal.gamma = Gamma::RelativeToMin(1.05);
    let d = lsdp_design(
        &ss(bearing::vertical_block(&p)),
        &ss(bearing::horizontal_block(&p)),
        &spec,
    )
    .unwrap();
    assert!(rel(d.gamma_v, 7.0796) < 1e-4, "{}", d.gamma_v);
    assert!(rel(d.gamma_h, 4.4222) < 1e-4, "{}", d.gamma_h);
    spec.vertical.gamma = Gamma::RelativeToMin(0.9);
    assert!(lsdp_design(
        &ss(bearing::vertical_block(&p)),
        &ss(bearing::horizontal_block(&p)),
        &spec
    )
    .is_err());
}

fn m(r: usize, c: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(r, c, v)
}

#[test]
fn central_controller_reaches_its_gamma_on_an_unstable_plant_with_feedthrough() {
    // numpy default_rng(7), unstable A (eigenvalues 0.93 ± 0.28i), D ≠ 0.
    let a = m(
        5,
        5,
        &[
            0.00123, 0.298746, -0.274138, -0.890592, -0.454671, -0.991647, 0.060144, 1.340215,
            -0.492207, -0.620475, 0.489842, 0.356887, 0.105414, -0.930468, -0.029252, 0.695303,
            -1.344215, -0.457616, -1.901223, -1.289538, -1.841735, -0.235091, -1.267446, 0.271264,
            0.156751,
        ],
    );
    let b = m(
        5,
        2,
        &[
            -0.186931, -2.51676, -0.538693, -0.048501, 0.113309, -1.530136, -0.477753, -0.978519,
            -0.808837, 1.060899,
        ],
    );
    let c = m(
        3,
        5,
        &[
            -0.807535, -0.032522, 0.88439, -0.5836, -0.111702, 0.110464, 0.063782, -1.225056,
            0.07614, 1.358823, -1.547145, 0.859383, 0.119354, -0.64147, 2.000417,
        ],
    );
    let d = m(
        3,
        2,
        &[0.38113, -0.599644, 0.037258, 0.288345, -0.094391, 0.341455],
    );
    let p = StateSpace::new(a, b, c, d).unwrap();
    let ncf = ncf_riccati(&p).unwrap();
    // scipy.linalg.solve_continuous_are with S = I + DᵀD, R = I + DDᵀ.
    assert!(
        rel(ncf.gamma_min, 24.616846425034048) < 1e-8,
        "{}",
        ncf.gamma_min
    );
    let gamma = 1.2 * ncf.gamma_min;
    let k = central_controller(&p, &ncf, gamma).unwrap();
    let b_pk = ncf_margin(&p, &k).unwrap();
    // ‖[I; K](I − PK)⁻¹[I P]‖∞ ≤ γ, and Python gets the same margin.
    assert!(b_pk >= 1.0 / gamma, "{b_pk} < 1/γ = {}", 1.0 / gamma);
    assert!(rel(b_pk, 0.03442902662419128) < 1e-7, "{b_pk}");
    assert!(matches!(
        central_controller(&p, &ncf, ncf.gamma_min),
        Err(LtiError::GammaTooSmall { .. })
    ));
}

#[test]
fn sensitivity_peaks_and_rga_number_of_k_lsdp() {
    let d = thesis_design();
    // control.linfnorm of each S_ii = ((I − PK)⁻¹)_ii.
    let cases = [
        (
            0.0,
            [3.0478276037852137, 1.7604190400047528],
            [10.5713, 13.4315],
        ),
        (
            10000.0,
            [3.1322326616860616, 1.8041193347715678],
            [10.5468, 12.3379],
        ),
    ];
    for (rpm, peak, f_hz) in cases {
        let s =
            sensitivity_peaks(&plant_at_rpm(rpm), &d.controller, SensitivityPoint::Output).unwrap();
        assert_eq!(s.len(), 4);
        for (axis, sp) in s.iter().enumerate() {
            let want = peak[axis / 2];
            assert!(
                rel(sp.peak, want) < 1e-7,
                "{rpm} rpm axis {axis}: {} vs {want}",
                sp.peak
            );
            assert!(rel(sp.frequency_hz, f_hz[axis / 2]) < 1e-3);
        }
        // Vertical axes in zone B, horizontal in A.
        assert_eq!(s[0].zone, Iso14839Zone::B);
        assert_eq!(s[1].zone, Iso14839Zone::B);
        assert_eq!(s[2].zone, Iso14839Zone::A);
        assert_eq!(s[3].zone, Iso14839Zone::A);
    }
    // RGA number of the disturbance-to-gap map (I − PK)⁻¹P (eq. 2.2–2.3):
    // numpy on control.ss(...)(j 2π f).
    let rga_cases = [
        (0.0, 10.0, 2.575460653169028e-05),
        (10000.0, 1.0, 3.636583547569101e-05),
        (10000.0, 10.0, 0.17991868334579086),
        (10000.0, 100.0, 0.047912225579476914),
    ];
    for (rpm, f, want) in rga_cases {
        let cl = four_block_positive(&plant_at_rpm(rpm), &d.controller).unwrap();
        let t = cl.select(&[0, 1, 2, 3], &[4, 5, 6, 7]).unwrap();
        let r = rga_number(&t.freq_resp(2.0 * PI * f).unwrap()).unwrap();
        let tol = if want > 1e-3 { 1e-7 } else { 1e-4 };
        assert!(rel(r, want) < tol, "{rpm} rpm, {f} Hz: {r} vs {want}");
    }
}

#[test]
fn k_lsdp_design_is_fast() {
    let t0 = std::time::Instant::now();
    let d = thesis_design();
    let total = t0.elapsed().as_secs_f64();
    println!(
        "K_LSDP design: {:.1} ms (lsdp_design's own clock {:.1} ms)",
        total * 1e3,
        d.design_seconds * 1e3
    );
    assert!(d.design_seconds > 0.0 && d.design_seconds <= total);
    assert!(total < 5.0, "design took {total} s");
}

#[test]
fn k_lsdp_discretised_at_5_khz_still_stabilises_the_sampled_bearing() {
    let d = thesis_design();
    let ts = 1.0 / 5000.0;
    // Plant sampled with a zero-order hold, as the DAC drives the coils.
    let pd = c2d_zoh(&plant_at_rpm(10000.0), ts).unwrap();
    let f_pw = 2.0 * PI * 100.0;
    for (name, kd) in [
        ("Tustin", c2d_tustin(&d.controller, ts, None).unwrap()),
        (
            "Tustin, pre-warped at 100 Hz",
            c2d_tustin(&d.controller, ts, Some(f_pw)).unwrap(),
        ),
    ] {
        assert_eq!(kd.nstates(), 36);
        assert!(kd.is_stable().unwrap(), "{name}: controller unstable");
        let cl = four_block_positive(&pd, &kd).unwrap();
        let rho = cl.stability_abscissa().unwrap();
        assert!(
            rho < 1.0,
            "{name}: sampled closed loop has spectral radius {rho}"
        );
    }
    // A ZOH-discretised controller does NOT do: its poles reach 8300 rad/s
    // (ωT ≈ 1.7 at 5 kHz) with a high-frequency gain of 1.5e7, the hold
    // assumption on its input is far off, and it is strictly proper (one
    // sample of delay). The rotor's own unstable modes stay unstable.
    let kz = c2d_zoh(&d.controller, ts).unwrap();
    let rho = four_block_positive(&pd, &kz)
        .unwrap()
        .stability_abscissa()
        .unwrap();
    assert!(rho > 1.0, "ZOH controller unexpectedly stabilising: {rho}");
    // Tustin keeps the controller's response near the loop's crossover, and
    // pre-warping makes it exact at the chosen frequency.
    let kt = c2d_tustin(&d.controller, ts, None).unwrap();
    let kp = c2d_tustin(&d.controller, ts, Some(f_pw)).unwrap();
    let w = 2.0 * PI * 10.0;
    let kc = d.controller.freq_resp(w).unwrap();
    assert!((kt.freq_resp(w).unwrap() - &kc).norm() < 1e-3 * kc.norm());
    let kc = d.controller.freq_resp(f_pw).unwrap();
    assert!((kp.freq_resp(f_pw).unwrap() - &kc).norm() < 1e-9 * kc.norm());
    assert!((kt.freq_resp(f_pw).unwrap() - &kc).norm() > 1e-6 * kc.norm());
}

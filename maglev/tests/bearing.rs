//! Rig 3 (seed 002): the linear model against the thesis's tables and an
//! independent numpy computation, the nonlinear simulation against the
//! linear model, the rig file's checks, and the closed-loop helper.
//!
//! Reference numbers marked "numpy" were computed with numpy 2.4 / scipy
//! 1.17 by the appendix-A route: `A = [[0, I, 0], [C1 (A1 + B1 C2 C1) C1⁻¹,
//! C1 A2 C1⁻¹, C1 B1 C3], [0, 0, −R/L I]]` (eq. A.27, α = 0, lm = 0) in the
//! rotor coordinates `(ys, zs, θ, ψ)`, permuted into the thesis's state
//! order, eigenvalues by `numpy.linalg.eigvals`, responses by
//! `scipy.linalg.expm` of the augmented `[[A, B], [0, 0]]`. The Rust model
//! is derived differently (directly in gap coordinates).

use maglev::rigs::bearing::{
    horizontal_block, linear_model, rpm_to_rad_s, run_closed_loop, vertical_block, BearingRig,
    BearingSim, ControllerError, ControllerRunner, DiscreteController, EndForces, LinearModel,
    Timing, BUILT_IN_TEXT,
};
use nalgebra::{DMatrix, DVector};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

// ---------------------------------------------------------------------------
// Allocation counting (per thread, so that parallel tests do not interfere).

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

// ---------------------------------------------------------------------------
// Helpers.

fn rig() -> BearingRig {
    BearingRig::built_in().unwrap()
}

/// The built-in rig without its disturbance step (the tests add their own).
fn quiet_sim() -> BearingSim {
    let mut sim = BearingSim::new(&rig());
    sim.clear_disturbances();
    sim
}

const P_10K: f64 = 1047.2; // the thesis's p for 10000 rpm

/// Table 3.2 prints 4 significant digits: within one unit of the 4th.
fn assert_printed(got: f64, mantissa: f64, exp: i32, what: &str) {
    let want = mantissa * 10f64.powi(exp);
    let unit = 10f64.powi(exp - 3);
    assert!(
        (got - want).abs() <= unit,
        "{what}: {got:.6e} vs printed {want:.4e}"
    );
}

fn rel_close(got: f64, want: f64, rel: f64) -> bool {
    (got - want).abs() <= rel * want.abs()
}

/// Eigenvalues sorted by real part, then imaginary part.
fn poles(a: &DMatrix<f64>) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = a
        .complex_eigenvalues()
        .iter()
        .map(|z| (z.re, z.im))
        .collect();
    p.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    p
}

fn assert_real_poles(a: &DMatrix<f64>, want: &[f64], rel: f64, what: &str) {
    let got = poles(a);
    let mut want = want.to_vec();
    want.sort_by(|x, y| x.total_cmp(y));
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert!(
            rel_close(g.0, *w, rel) && g.1.abs() <= 1e-6 * w.abs(),
            "{what}: pole {:?} vs {w} (all: {got:?})",
            g
        );
    }
}

/// `Φ = e^{A h}`, `Γ = ∫ e^{A s} ds B`, `Γf` likewise for the force input.
fn zoh(model: &LinearModel, h: f64) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let n = model.states();
    let (m, f) = (model.b.ncols(), model.b_force.ncols());
    let mut aug = DMatrix::zeros(n + m + f, n + m + f);
    aug.view_mut((0, 0), (n, n)).copy_from(&model.a);
    aug.view_mut((0, n), (n, m)).copy_from(&model.b);
    aug.view_mut((0, n + m), (n, f)).copy_from(&model.b_force);
    let e = (aug * h).exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
        e.view((0, n + m), (n, f)).into_owned(),
    )
}

// ---------------------------------------------------------------------------
// 1. The linear model against Table 3.2 and numpy.

#[test]
fn table_3_2_follows_from_table_3_1() {
    let p = rig().params();
    let v = vertical_block(&p);
    let h = horizontal_block(&p);
    // (matrix, name, stiffness, current gain, stiffness coupling, current
    // coupling), each as printed (mantissa, exponent).
    for (m, name, stiff, gain, stiff_x, gain_x) in [
        (&v, "Av", (5.937, 4), (-6.225, 1), (-2.933, 2), (3.076, -1)),
        (&h, "Ah", (2.314, 4), (-4.105, 1), (-1.143, 2), (2.028, -1)),
    ] {
        // Rows 3 and 4 are the gap accelerations, symmetric between ends.
        for (r, own, other) in [(2, 0, 1), (3, 1, 0)] {
            for (col, (mant, exp), what) in [
                (own, stiff, "stiffness"),
                (4 + own, gain, "current gain"),
                (other, stiff_x, "stiffness coupling"),
                (4 + other, gain_x, "current coupling"),
            ] {
                assert_printed(
                    m.a[(r, col)],
                    mant,
                    exp,
                    &format!("{name}({r},{col}) {what}"),
                );
            }
            assert_eq!(m.a[(r, 2)], 0.0);
            assert_eq!(m.a[(r, 3)], 0.0);
        }
        // Corrected: Table 3.2 prints −3.754e−1; −R/L = −37.54.
        for r in [4, 5] {
            assert_printed(m.a[(r, r)], -3.754, 1, &format!("{name} −R/L"));
            assert_eq!(m.a[(r, 9 - r)], 0.0);
            assert_eq!(m.a.row(r).iter().filter(|x| **x != 0.0).count(), 1);
        }
        for r in [0, 1] {
            assert_eq!(m.a[(r, r + 2)], 1.0);
            assert_eq!(m.a.row(r).sum(), 1.0);
        }
        assert_printed(m.b[(4, 0)], 3.509, 0, &format!("{name} B"));
        assert_printed(m.b[(5, 1)], 3.509, 0, &format!("{name} B"));
        assert_eq!(m.b.iter().filter(|x| **x != 0.0).count(), 2);
        assert_eq!(m.c[(0, 0)], 1.0);
        assert_eq!(m.c[(1, 1)], 1.0);
        assert_eq!(m.c.sum(), 2.0);
    }
    // Ap: Jx ll / (Jy (ll + lr)) = 2.898e−2 (Table 3.2 prints 3.034e−2).
    let ap = maglev::rigs::bearing::gyroscopic_block(&p);
    for (r, c, sign) in [(2, 2, -1.0), (2, 3, 1.0), (3, 2, 1.0), (3, 3, -1.0)] {
        assert_printed(ap[(r, c)], sign * 2.898, -2, "Ap");
    }
    assert_eq!(ap.iter().filter(|x| **x != 0.0).count(), 4);
}

#[test]
fn linear_model_equals_the_appendix_a_route() {
    // numpy, eq. (A.27) route (module doc), p = 0: rows of ġ_l1 and ġ_l3
    // against (g_l1, g_r1, i_l1, i_r1) resp. (g_l3, g_r3, i_l3, i_r3).
    let v_row = [
        5.936461317931e4,
        -2.933247555008e2,
        -6.225102737152e1,
        3.075867323227e-1,
    ];
    let h_row = [
        2.313589884756e4,
        -1.143161137470e2,
        -4.104756247148e1,
        2.028189114866e-1,
    ];
    let ap = 2.897678417e-2; // numpy, (A.27)'s C1 A2 C1⁻¹ / p
    let p = rig().params();
    for spin in [0.0, P_10K, -2.0 * P_10K] {
        let m = linear_model(&p, spin);
        // Assemble the numpy matrix in the thesis's order and compare all 144 entries.
        let mut want = DMatrix::<f64>::zeros(12, 12);
        for (o, row) in [(0, v_row), (6, h_row)] {
            want[(o, o + 2)] = 1.0;
            want[(o + 1, o + 3)] = 1.0;
            for (r, [own, other]) in [(o + 2, [0, 1]), (o + 3, [1, 0])] {
                want[(r, o + own)] = row[0];
                want[(r, o + other)] = row[1];
                want[(r, o + 4 + own)] = row[2];
                want[(r, o + 4 + other)] = row[3];
            }
            want[(o + 4, o + 4)] = -10.7 / 0.285;
            want[(o + 5, o + 5)] = -10.7 / 0.285;
        }
        for (r, c, s) in [(2, 8, -1.0), (2, 9, 1.0), (3, 8, 1.0), (3, 9, -1.0)] {
            want[(r, c)] = s * ap * spin;
            want[(r + 6, c - 6)] = -s * ap * spin;
        }
        for i in 0..12 {
            for j in 0..12 {
                let (g, w) = (m.a[(i, j)], want[(i, j)]);
                assert!(
                    (g - w).abs() <= 1e-9 * w.abs().max(1e-6),
                    "A({i},{j}) at p = {spin}: {g} vs numpy {w}"
                );
            }
        }
        assert_eq!(m.b.nrows(), 12);
        assert_eq!(m.d, DMatrix::zeros(4, 4));
        for (k, i) in [4, 5, 10, 11].into_iter().enumerate() {
            assert!((m.b[(i, k)] - 1.0 / 0.285).abs() < 1e-12);
        }
        assert!((m.b.sum() - 4.0 / 0.285).abs() < 1e-12);
    }
}

#[test]
fn open_loop_poles_at_10000_rpm_match_table_4_1() {
    let a = linear_model(&rig().params(), P_10K).a;
    // numpy eigvals at p = 1047.2.
    let numpy = [
        243.0458566275,
        230.4486600545,
        161.6119304758,
        151.7286483622,
    ];
    let mut all: Vec<f64> = numpy.iter().flat_map(|&x| [x, -x]).collect();
    all.extend([-37.5438596491; 4]);
    assert_real_poles(&a, &all, 1e-9, "numpy");
    // Table 4.1 (printed to 5 digits; within 1 %, in fact within 5e-5).
    let mut table: Vec<f64> = [243.05, 230.45, 161.61, 151.73]
        .iter()
        .flat_map(|&x| [x, -x])
        .collect();
    table.extend([-37.544; 4]);
    assert_real_poles(&a, &table, 0.01, "Table 4.1");
    assert_real_poles(&a, &table, 5e-5, "Table 4.1, 5 digits");
}

#[test]
fn open_loop_poles_at_rest_and_at_20000_rpm() {
    let p = rig().params();
    // numpy eigvals at p = 0: ±244.2497, ±243.0459, ±152.4802, ±151.7286.
    let mut rest: Vec<f64> = [
        244.2497450046,
        243.0458566275,
        152.480211704,
        151.7286483622,
    ]
    .iter()
    .flat_map(|&x| [x, -x])
    .collect();
    rest.extend([-37.5438596491; 4]);
    assert_real_poles(&linear_model(&p, 0.0).a, &rest, 1e-9, "0 rpm");
    // docs/rigs.md: ±244.3, ±243.1, ±152.5, ±151.7.
    for (got, want) in [244.3, 243.1, 152.5, 151.7]
        .iter()
        .zip(rest.iter().step_by(2))
    {
        assert!(rel_close(*want, *got, 5e-4));
    }
    // Each block alone has its own plane's poles (no coupling at rest).
    assert_real_poles(
        &vertical_block(&p).a,
        &[
            244.2497450046,
            -244.2497450046,
            243.0458566275,
            -243.0458566275,
            -37.5438596491,
            -37.5438596491,
        ],
        1e-9,
        "Av",
    );
    assert_real_poles(
        &horizontal_block(&p).a,
        &[
            152.480211704,
            -152.480211704,
            151.7286483622,
            -151.7286483622,
            -37.5438596491,
            -37.5438596491,
        ],
        1e-9,
        "Ah",
    );
    // numpy at 20000 rpm (p = 2094.4): two modes merge into ±188.853 ± 39.721j.
    let got = poles(&linear_model(&p, 2.0 * P_10K).a);
    let complex: Vec<_> = got.iter().filter(|z| z.1.abs() > 1.0).collect();
    assert_eq!(complex.len(), 4, "{got:?}");
    for z in complex {
        assert!(rel_close(z.0.abs(), 188.85315124296, 1e-9), "{z:?}");
        assert!(rel_close(z.1.abs(), 39.72077658556, 1e-8), "{z:?}");
    }
}

// ---------------------------------------------------------------------------
// 2. The nonlinear simulation.

#[test]
fn nonlinear_model_linearises_to_the_linear_model() {
    let sim = quiet_sim();
    let params = rig().params();
    // Central differences; steps small against W, I and the rates that
    // occur, large against rounding.
    let dx = [1e-8, 1e-8, 1e-6, 1e-6, 1e-5, 1e-5];
    let du = 1e-3;
    for spin in [0.0, rpm_to_rad_s(10000.0)] {
        let lin = linear_model(&params, spin);
        let f = |x: &[f64; 12], u: &[f64; 4]| sim.linear_coordinate_rates(x, u, spin);
        let mut worst = 0.0f64;
        for j in 0..16 {
            let (mut xp, mut xm) = ([0.0; 12], [0.0; 12]);
            let (mut up, mut um) = ([0.0; 4], [0.0; 4]);
            let step = if j < 12 { dx[j % 6] } else { du };
            if j < 12 {
                xp[j] = step;
                xm[j] = -step;
            } else {
                up[j - 12] = step;
                um[j - 12] = -step;
            }
            let (fp, fm) = (f(&xp, &up), f(&xm, &um));
            for i in 0..12 {
                let jac = (fp[i] - fm[i]) / (2.0 * step);
                let want = if j < 12 {
                    lin.a[(i, j)]
                } else {
                    lin.b[(i, j - 12)]
                };
                if want == 0.0 {
                    // Zero in the model: negligible against the row's entries.
                    let row_scale = lin.a.row(i).amax().max(lin.b.row(i).amax());
                    assert!(
                        jac.abs() <= 1e-6 * row_scale,
                        "p = {spin}: J({i},{j}) = {jac}, model 0"
                    );
                } else {
                    let rel = ((jac - want) / want).abs();
                    worst = worst.max(rel);
                    assert!(rel <= 0.005, "p = {spin}: J({i},{j}) = {jac} vs {want}");
                }
            }
        }
        println!("p = {spin}: worst relative Jacobian difference {worst:.2e}");
        // The match is in fact far tighter than 0.5 %: same physics.
        assert!(worst < 1e-5, "worst relative difference {worst}");
    }
}

#[test]
fn operating_point_is_an_equilibrium() {
    let mut sim = quiet_sim();
    let rates = sim.linear_coordinate_rates(&[0.0; 12], &[0.0; 4], rpm_to_rad_s(10000.0));
    assert!(rates.iter().all(|r| r.abs() < 1e-12), "{rates:?}");
    // Table 3.1's forces carry 2 (90.9 − 22.0) = 137.8 N; m g = 136.31 N:
    // trim 68.9 − 13.9 · 9.80665 / 2 = 0.7438 N per end.
    for t in sim.trim_force_n() {
        assert!((t - 0.743_78).abs() < 1e-4, "{t}");
    }
    // An unstable equilibrium held exactly: one second without input.
    for _ in 0..5000 {
        sim.advance([0.0; 4], 2e-4);
    }
    assert!((sim.time_s() - 1.0).abs() < 1e-12);
    assert_eq!(sim.gaps(), [0.0; 4]);
    assert_eq!(sim.current_deviations(), [0.0; 4]);
    // And the steady currents are Table 3.1's.
    let c = sim.currents();
    assert_eq!(
        [c[0], c[1], c[4], c[2], c[6]],
        [0.63, 0.63, 0.31, 0.31, 0.31]
    );
}

#[test]
fn a_step_force_acts_where_and_when_the_rig_file_says() {
    // The built-in rig: its step downward at the left end from 0.5 s.
    let f = rig().disturbance[0].down_n;
    assert_eq!(f, 30.0);
    let mut sim = BearingSim::new(&rig());
    sim.set_spin_rad_s(0.0);
    for _ in 0..2500 {
        sim.advance([0.0; 4], 2e-4);
    }
    assert_eq!(sim.gaps(), [0.0; 4], "nothing before 0.5 s");
    let t = 2e-4;
    sim.advance([0.0; 4], t);
    // g̈ = G f: f (1/m + ll²/Jy) at the left, f (1/m − ll lr/Jy) at
    // the right; g = a t²/2 (cosh correction (λt)²/12 < 0.03 %).
    let (m, jy, l) = (13.9, 0.2326, 0.13);
    let g = sim.gaps();
    let want_l = 0.5 * f * (1.0 / m + l * l / jy) * t * t;
    let want_r = 0.5 * f * (1.0 / m - l * l / jy) * t * t;
    assert!(rel_close(g[0], want_l, 1e-3), "{} vs {want_l}", g[0]);
    assert!(rel_close(g[1], want_r, 1e-2), "{} vs {want_r}", g[1]);
    assert_eq!([g[2], g[3]], [0.0, 0.0], "no horizontal motion at rest");
    // A lateral push at the right end moves magnet 3's gap there shut.
    let mut sim = quiet_sim();
    sim.set_spin_rad_s(0.0);
    sim.set_external_force(EndForces {
        right_lateral: 10.0,
        ..EndForces::default()
    });
    sim.advance([0.0; 4], t);
    let g = sim.gaps();
    assert!(rel_close(
        g[3],
        -0.5 * 10.0 * (1.0 / m + l * l / jy) * t * t,
        1e-3
    ));
    assert_eq!([g[0], g[1]], [0.0, 0.0]);
}

#[test]
fn open_loop_it_drifts_onto_a_stop_and_stays_there() {
    let mut sim = quiet_sim();
    let c = sim.clearance_m();
    let mut x = [0.0; 12];
    x[0] = 1e-6; // the left end 1 µm low
    sim.set_linear_state(&x);
    let mut first_contact = None;
    let mut peak = 0.0f64;
    for k in 0..2500 {
        sim.advance([0.0; 4], 2e-4);
        let g = sim.gaps();
        for v in g {
            peak = peak.max(v.abs());
        }
        if first_contact.is_none() && g[0] == c {
            first_contact = Some(k);
        }
    }
    // No penetration, ever: the stops hold exactly at the clearance.
    assert!(peak <= c, "peak {peak} > clearance {c}");
    // ln(c / 1 µm) / 244 s⁻¹ = 23 ms to reach the stop (the growth is
    // slower at first, the other mode starting from zero).
    let k = first_contact.expect("never reached the lower stop");
    let t = (k + 1) as f64 * 2e-4;
    println!("left end on its stop after {t} s");
    assert!((0.015..0.040).contains(&t), "reached the stop at {t} s");
    // Half a second later the rotor lies on its stops, at rest.
    let g = sim.gaps();
    assert_eq!(g[0], c, "left end on its lower stop");
    for (a, v) in g.iter().enumerate() {
        assert_eq!(v.abs(), c, "axis {a} not on a stop: {g:?}");
    }
    assert_eq!(sim.gap_rates(), [0.0; 4]);
    assert_eq!(sim.held(), [true; 4]);
    assert!(sim.touchdowns() >= 4);
}

#[test]
fn small_open_loop_response_follows_the_linear_model() {
    // numpy: y(5 ms), y(10 ms) at 10000 rpm from x0 (g_l1 = 0.2 µm,
    // g_r3 = −0.1 µm) with constant u = [20, −10, 5, 10] mV.
    let numpy_5ms = [
        2.712516789393e-7,
        4.892771428801e-8,
        -1.164127185538e-8,
        -1.625701950383e-7,
    ];
    let numpy_10ms = [
        2.203031673238e-7,
        4.779965572264e-7,
        -1.376615296331e-7,
        -4.693524064811e-7,
    ];
    let run = |scale: f64| -> (f64, f64) {
        let mut sim = quiet_sim();
        let lin = linear_model(sim.params(), rpm_to_rad_s(10000.0));
        let mut x0 = [0.0; 12];
        x0[0] = 2e-7 * scale;
        x0[7] = -1e-7 * scale;
        let u = [0.02 * scale, -0.01 * scale, 0.005 * scale, 0.01 * scale];
        sim.set_linear_state(&x0);
        let (phi, gam, _) = zoh(&lin, 2e-4);
        let mut x = DVector::from_row_slice(&x0);
        let ud = DVector::from_row_slice(&u);
        let (mut err, mut peak) = (0.0f64, 0.0f64);
        for k in 1..=50 {
            sim.advance(u, 2e-4);
            x = &phi * &x + &gam * &ud;
            let y = &lin.c * &x;
            let g = sim.gaps();
            for a in 0..4 {
                err = err.max((g[a] - y[a]).abs());
                peak = peak.max(y[a].abs());
            }
            let check = match k {
                25 => Some(numpy_5ms),
                50 => Some(numpy_10ms),
                _ => None,
            };
            if let Some(want) = check {
                for a in 0..4 {
                    let w = want[a] * scale;
                    assert!(
                        (y[a] - w).abs() <= 1e-6 * peak,
                        "linear y[{a}] at step {k}: {} vs numpy {w}",
                        y[a]
                    );
                }
            }
        }
        (err, peak)
    };
    let (err, peak) = run(1.0);
    println!("open loop: error {err:.3e} m, peak {peak:.3e} m");
    // Tolerance: the first term dropped by the linearisation of k (i/g)²
    // is about (3/2) g'/W relative to the linear one (and i'/(2I), smaller
    // here); with |g'| ≤ peak it stays below 3 peak / W of the response.
    // RK4 at 10 µs is exact to 1e-10 on poles of 250 s⁻¹.
    let w = 0.55e-3;
    let tol = 3.0 * peak / w;
    assert!(peak > 4e-7, "the response did grow: {peak}");
    assert!(err <= tol * peak, "error {err} vs peak {peak} (tol {tol})");
    // The difference is the nonlinearity: halving the amplitude quarters
    // the relative error (second order), about.
    let (err2, peak2) = run(0.5);
    let ratio = (err / peak) / (err2 / peak2);
    assert!((1.7..2.3).contains(&ratio), "relative error ratio {ratio}");
}

#[test]
fn gyroscopic_coupling_needs_spin() {
    for (rpm, coupled) in [(0.0, false), (10000.0, true)] {
        let mut sim = quiet_sim();
        sim.set_spin_rad_s(rpm_to_rad_s(rpm));
        let mut x = [0.0; 12];
        x[0] = 1e-7;
        x[1] = -1e-7; // a tilt: θ̇ builds up, the spin turns it into ψ̈
        sim.set_linear_state(&x);
        for _ in 0..25 {
            sim.advance([0.0; 4], 2e-4);
        }
        let g = sim.gaps();
        if coupled {
            assert!(g[2].abs() > 1e-3 * g[0].abs(), "{g:?}");
            assert!(
                (g[2] + g[3]).abs() < 1e-3 * g[2].abs(),
                "a tilt, not a shift: {g:?}"
            );
        } else {
            assert_eq!([g[2], g[3]], [0.0, 0.0]);
        }
    }
}

#[test]
fn spin_profile_is_followed() {
    let text = BUILT_IN_TEXT.replace(
        "rpm = 10000.0 ",
        "profile = [[0.0, 10000.0], [0.01, 20000.0]] ",
    );
    assert_ne!(text, BUILT_IN_TEXT);
    let rig = BearingRig::parse(&text, "t").unwrap();
    let mut sim = BearingSim::new(&rig);
    assert!(rel_close(sim.spin_rad_s(), rpm_to_rad_s(10000.0), 1e-12));
    for _ in 0..25 {
        sim.advance([0.0; 4], 2e-4);
    }
    assert!(rel_close(sim.spin_rad_s(), rpm_to_rad_s(15000.0), 1e-9));
    for _ in 0..100 {
        sim.advance([0.0; 4], 2e-4);
    }
    assert!(rel_close(sim.spin_rad_s(), rpm_to_rad_s(20000.0), 1e-12));
}

// ---------------------------------------------------------------------------
// Rig file checks.

fn refused(from: &str, to: &str) -> String {
    let text = BUILT_IN_TEXT.replace(from, to);
    assert_ne!(text, BUILT_IN_TEXT, "replacement {from} not found");
    match BearingRig::parse(&text, "test.toml") {
        Ok(_) => panic!("{to} was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_rig_files_are_refused_naming_the_field() {
    for (from, to, field) in [
        ("mass_kg = 13.9", "mass_kg = 13.9\nmas_kg = 1.0", "mas_kg"),
        ("mass_kg = 13.9", "mass_kg = -13.9", "rotor.mass_kg"),
        ("mass_kg = 13.9", "mass_kg = nan", "rotor.mass_kg"),
        ("inductance_h = 0.285", "", "inductance_h"),
        (
            "transverse_inertia_kg_m2 = 2.326e-1",
            "transverse_inertia_kg_m2 = inf",
            "rotor.transverse_inertia_kg_m2",
        ),
        (
            "polar_inertia_kg_m2 = 1.348e-2",
            "polar_inertia_kg_m2 = 0.5",
            "rotor.polar_inertia_kg_m2",
        ),
        (
            "upper_current_a = [0.63, 0.63]",
            "upper_current_a = [0.63, -0.63]",
            "magnets.upper_current_a",
        ),
        (
            "upper_force_n = [90.9, 90.9]",
            "upper_force_n = [90.9, 95.0]",
            "magnets.upper_force_n",
        ),
        (
            "clearance_m = 0.25e-3",
            "clearance_m = 0.6e-3",
            "touchdown.clearance_m",
        ),
        ("supply_v = 100.0", "supply_v = 5.0", "amplifier.supply_v"),
        (
            "internal_step_s = 1e-5",
            "internal_step_s = 3e-5",
            "simulation.internal_step_s",
        ),
        (
            "internal_step_s = 1e-5",
            "internal_step_s = 1e-3",
            "simulation.internal_step_s",
        ),
        ("rpm = 10000.0 ", "rpm = nan ", "spin.rpm"),
        (
            "rpm = 10000.0 ",
            "rpm = 1.0\nprofile = [[0.0, 1.0]] ",
            "spin",
        ),
        (
            "rpm = 10000.0 ",
            "profile = [[1.0, 1.0], [0.5, 2.0]] ",
            "spin.profile",
        ),
        ("at_s = 0.5", "at_s = -1.0", "disturbance.at_s"),
        ("end = \"left\"", "end = \"middle\"", "middle"),
        ("kind = \"bearing\"", "kind = \"suspension\"", "suspension"),
    ] {
        let e = refused(from, to);
        assert!(e.contains(field), "{field}: {e}");
        assert!(e.contains("test.toml"), "{e}");
    }
    // The built-in file itself is valid, with the corrected Jy.
    let r = rig();
    assert_eq!(r.rotor.transverse_inertia_kg_m2, 0.2326);
    assert_eq!(r.steps_per_period(), 20);
    assert_eq!(r.disturbance.len(), 1);
}

#[test]
fn refusals_say_what_to_do() {
    let e = refused("clearance_m = 0.25e-3", "clearance_m = 0.6e-3");
    assert!(e.contains("must be below magnets.nominal_gap_m"), "{e}");
    let e = refused(
        "upper_force_n = [90.9, 90.9]",
        "upper_force_n = [90.9, 95.0]",
    );
    assert!(e.contains("right end") && e.contains("within 2 %"), "{e}");
}

// ---------------------------------------------------------------------------
// 3. Closed loop.

/// A test controller (not the thesis's): per axis k ((1 + s/z)/(1 + s/p))²,
/// vertical k = 8e4 V/m, z = 180, p = 2500 rad/s; horizontal 2e4, 90, 2500;
/// as two first-order sections (states in metres), discretised by numpy /
/// scipy `cont2discrete(..., 2e-4, 'bilinear')`. Positive feedback: a
/// falling rotor (g_l1 up) raises the upper coil's voltage.
fn lead_controller(sign: f64) -> DiscreteController {
    let blocks = [
        (
            [[0.6, 0.0], [-4.124444444444, 0.6]],
            [0.4, 4.524444444444],
            [-9330409.87654321, -824888.8888888889],
            10235298.7654321,
        ),
        (
            [[0.6, 0.0], [-8.568888888889, 0.6]],
            [0.4, 8.968888888889],
            [-9606676.543209877, -428444.4444444445],
            10055120.98765432,
        ),
    ];
    let mut ac = DMatrix::zeros(8, 8);
    let mut bc = DMatrix::zeros(8, 4);
    let mut cc = DMatrix::zeros(4, 8);
    let mut dc = DMatrix::zeros(4, 4);
    for ax in 0..4 {
        let (a, b, c, d) = blocks[ax / 2];
        let o = 2 * ax;
        for i in 0..2 {
            for j in 0..2 {
                ac[(o + i, o + j)] = a[i][j];
            }
            bc[(o + i, ax)] = b[i];
            cc[(ax, o + i)] = sign * c[i];
        }
        dc[(ax, ax)] = sign * d;
    }
    DiscreteController::new(ac, bc, cc, dc).unwrap()
}

/// The linear discrete closed loop (ZOH plant, same controller) under a
/// downward step `force` at the left end from t = 0: gaps per period.
fn linear_closed_loop(spin: f64, force: f64, timing: Timing, periods: usize) -> Vec<[f64; 4]> {
    let lin = linear_model(&rig().params(), spin);
    let (phi, gam, gf) = zoh(&lin, 2e-4);
    let k = lead_controller(1.0);
    let mut runner = ControllerRunner::new(&k);
    let mut x = DVector::zeros(12);
    let mut pending = [0.0; 4];
    let f = DVector::from_row_slice(&[force, 0.0, 0.0, 0.0]);
    let mut out = Vec::with_capacity(periods);
    for _ in 0..periods {
        let y = &lin.c * &x;
        let y = [y[0], y[1], y[2], y[3]];
        let u = runner.step(y);
        let applied = match timing {
            Timing::Immediate => u,
            Timing::OneStepDelay => std::mem::replace(&mut pending, u),
        };
        out.push(y);
        x = &phi * &x + &gam * DVector::from_row_slice(&applied) + &gf * &f;
    }
    out
}

#[test]
fn linear_closed_loop_reproduces_numpy() {
    // numpy: the same loop, 100 N from t = 0; g_l1 and g_l3 at periods
    // 25, 50, 100, 200, 1499.
    let cases = [
        (
            1.0,
            Timing::Immediate,
            [
                9.728512112244e-5,
                1.056609452259e-4,
                3.621987477031e-5,
                3.565786684873e-5,
                3.561002698121e-5,
            ],
            [
                4.852930026661e-6,
                7.877848667084e-6,
                -3.015652505145e-6,
                -5.934021028656e-7,
                0.0,
            ],
        ),
        (
            1.0,
            Timing::OneStepDelay,
            [
                1.059659167113e-4,
                1.045239646828e-4,
                3.577946265460e-5,
                3.561120415178e-5,
                3.561002698130e-5,
            ],
            [
                5.482444492514e-6,
                8.409176098101e-6,
                -3.624918219901e-6,
                -4.984602481534e-7,
                0.0,
            ],
        ),
        (
            2.0,
            Timing::Immediate,
            [
                9.627266266694e-5,
                1.043670698838e-4,
                3.814009800858e-5,
                3.539927680159e-5,
                3.561002698033e-5,
            ],
            [
                9.570126961481e-6,
                1.523656748989e-5,
                -5.111807659066e-6,
                -1.293790563478e-6,
                0.0,
            ],
        ),
    ];
    for (mult, timing, gl1, gl3) in cases {
        let y = linear_closed_loop(mult * rpm_to_rad_s(10000.0), 100.0, timing, 1500);
        for (n, k) in [25, 50, 100, 200, 1499].into_iter().enumerate() {
            assert!(
                (y[k][0] - gl1[n]).abs() <= 1e-7 * 1.2e-4,
                "{timing:?} x{mult}: g_l1[{k}] {} vs numpy {}",
                y[k][0],
                gl1[n]
            );
            assert!(
                (y[k][2] - gl3[n]).abs() <= 1e-7 * 1.2e-4,
                "{timing:?} x{mult}: g_l3[{k}] {} vs numpy {}",
                y[k][2],
                gl3[n]
            );
        }
    }
}

#[test]
fn lock_step_matches_the_linear_closed_loop_at_small_force() {
    let periods = 500;
    let run = |force: f64| -> (f64, f64) {
        let mut sim = quiet_sim();
        sim.set_external_force(EndForces {
            left_down: force,
            ..EndForces::default()
        });
        let tr = run_closed_loop(&mut sim, &lead_controller(1.0), periods, Timing::Immediate);
        assert_eq!(tr.t_s.len(), periods);
        let lin = linear_closed_loop(rpm_to_rad_s(10000.0), force, Timing::Immediate, periods);
        let (mut err, mut peak) = (0.0f64, 0.0f64);
        for (g, y) in tr.gaps.iter().zip(&lin) {
            for a in 0..4 {
                err = err.max((g[a] - y[a]).abs());
                peak = peak.max(y[a].abs());
            }
        }
        (err, peak)
    };
    let (err, peak) = run(5.0);
    println!("closed loop 5 N: error {err:.3e} m, peak {peak:.3e} m");
    // 5 N: peak 5.9 µm = 1.1 % of W. Same bound as the open-loop test,
    // 3 peak / W of the response (the sampled loop itself is exact: the
    // simulation holds u over each period as the ZOH model does).
    let tol = 3.0 * peak / 0.55e-3;
    assert!(peak > 5e-6 && peak < 7e-6, "{peak}");
    assert!(err <= tol * peak, "error {err} vs peak {peak}, tol {tol}");
    // Second order in the force.
    let (err2, peak2) = run(2.5);
    let ratio = (err / peak) / (err2 / peak2);
    assert!((1.7..2.3).contains(&ratio), "{ratio}");
}

#[test]
fn with_linearised_magnets_lock_step_equals_the_linear_loop() {
    // The thesis's own simulations are linear; the rig option reproduces
    // them exactly (to RK4 rounding). 20 N swings the lower coil by 0.09 A
    // of its 0.31 A, so the nonlinear run differs by the force law alone.
    let text = BUILT_IN_TEXT.replace("magnets = \"nonlinear\"", "magnets = \"linearised\"");
    assert_ne!(text, BUILT_IN_TEXT);
    let linearised = BearingRig::parse(&text, "t").unwrap();
    for timing in [Timing::Immediate, Timing::OneStepDelay] {
        let lin = linear_closed_loop(rpm_to_rad_s(10000.0), 20.0, timing, 1500);
        let mut relative = vec![];
        for rig in [&linearised, &rig()] {
            let mut sim = BearingSim::new(rig);
            sim.clear_disturbances();
            sim.set_external_force(EndForces {
                left_down: 20.0,
                ..EndForces::default()
            });
            let tr = run_closed_loop(&mut sim, &lead_controller(1.0), 1500, timing);
            let (mut err, mut peak) = (0.0f64, 0.0f64);
            for (g, y) in tr.gaps.iter().zip(&lin) {
                for a in 0..4 {
                    err = err.max((g[a] - y[a]).abs());
                    peak = peak.max(y[a].abs());
                }
            }
            relative.push(err / peak);
        }
        println!(
            "{timing:?}: relative difference linearised {:.2e}, nonlinear {:.2e}",
            relative[0], relative[1]
        );
        assert!(relative[0] < 1e-6, "{timing:?}: {relative:?}");
        // And the option matters: the physics differs by percents at 20 N.
        assert!(relative[1] > 1e-2, "{timing:?}: {relative:?}");
    }
}

#[test]
fn the_thesis_100_n_step_is_held_by_the_test_controller() {
    let c = rig().touchdown.clearance_m;
    // Static deflection of the left end under 100 N, from the force balance
    // alone: the controller's DC gain K(0) = 8e4 V/m sets the current
    // i' = K(0) g / R; Table 3.1's magnets f = F (i/I)² (W/g)² must then
    // carry the static load (90.9 − 22.0 N) plus 100 N. Bisection.
    let (w, r) = (0.55e-3, 10.7);
    let net = |g: f64| {
        let di = 8e4 * g / r;
        let up = 90.9 * ((0.63 + di) / 0.63).powi(2) * (w / (w + g)).powi(2);
        let low = 22.0 * ((0.31 - di) / 0.31).powi(2) * (w / (w - g)).powi(2);
        up - low - (90.9 - 22.0) - 100.0
    };
    let (mut lo, mut hi) = (0.0, 0.31 * r / 8e4);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if net(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let static_deflection = 0.5 * (lo + hi);
    assert!(
        rel_close(static_deflection, 3.87e-5, 0.01),
        "{static_deflection}"
    );
    let mut horizontal = vec![];
    for (rpm, timing) in [
        (10000.0, Timing::Immediate),
        (20000.0, Timing::Immediate),
        (10000.0, Timing::OneStepDelay),
    ] {
        let mut sim = quiet_sim();
        sim.set_spin_rad_s(rpm_to_rad_s(rpm));
        sim.set_external_force(EndForces {
            left_down: 100.0,
            ..EndForces::default()
        });
        let tr = run_closed_loop(&mut sim, &lead_controller(1.0), 1500, timing);
        let peak = tr.peak_gaps();
        println!(
            "{rpm} rpm {timing:?}: peaks {peak:?}, final {:?}",
            tr.gaps[1499]
        );
        assert_eq!(tr.touchdowns, 0, "{rpm} rpm {timing:?}: touched down");
        assert!(peak.iter().all(|&p| p < c), "{peak:?}");
        // The linear loop peaks at 118 µm (126 µm with the delay); the
        // lower coil's current runs out (0.31 A bias, 0.45 A swing), so
        // the nonlinear peak is higher, but bounded.
        assert!(peak[0] > 1.1e-4 && peak[0] < 2.0e-4, "{peak:?}");
        // Settled after 0.3 s at the static deflection of the nonlinear
        // magnets (the linear loop's is 35.61 µm).
        let last = tr.gaps[1499];
        assert!(
            rel_close(last[0], static_deflection, 2e-3),
            "{last:?} vs {static_deflection}"
        );
        assert!(last[2].abs() < 1e-8 && last[3].abs() < 1e-8, "{last:?}");
        horizontal.push(peak[2]);
    }
    // The cross-coupled (horizontal) response grows with spin: linear
    // 8.4 µm at 10000 rpm, 16.3 µm at 20000 rpm.
    assert!(
        horizontal[0] > 5e-6 && horizontal[1] > 1.6 * horizontal[0],
        "{horizontal:?}"
    );
}

#[test]
fn negative_feedback_of_the_same_controller_fails() {
    // The sign convention matters: u = −K y lets the rotor fall.
    let mut sim = quiet_sim();
    let mut x = [0.0; 12];
    x[0] = 1e-6;
    sim.set_linear_state(&x);
    let tr = run_closed_loop(&mut sim, &lead_controller(-1.0), 500, Timing::Immediate);
    assert!(tr.touchdowns > 0);
    assert!(tr.peak_gaps().iter().any(|&p| p == sim.clearance_m()));
}

#[test]
fn controllers_of_the_wrong_shape_or_with_nan_are_refused() {
    let ok = lead_controller(1.0);
    let e = DiscreteController::new(
        ok.ac.clone(),
        DMatrix::zeros(8, 3),
        ok.cc.clone(),
        ok.dc.clone(),
    )
    .unwrap_err();
    assert!(
        matches!(e, ControllerError::Shape { matrix: "Bc", .. }),
        "{e}"
    );
    assert!(
        e.to_string().contains("8x3") && e.to_string().contains("8x4"),
        "{e}"
    );
    let e = DiscreteController::new(
        DMatrix::zeros(8, 7),
        ok.bc.clone(),
        ok.cc.clone(),
        ok.dc.clone(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("Ac"), "{e}");
    let mut dc = ok.dc.clone();
    dc[(2, 1)] = f64::NAN;
    let e = DiscreteController::new(ok.ac.clone(), ok.bc.clone(), ok.cc.clone(), dc).unwrap_err();
    assert!(
        e.to_string().contains("Dc") && e.to_string().contains("(2, 1)"),
        "{e}"
    );
}

#[test]
fn the_hot_path_does_not_allocate() {
    let k = lead_controller(1.0);
    let mut sim = quiet_sim();
    let mut runner = ControllerRunner::new(&k);
    sim.set_external_force(EndForces {
        left_down: 100.0,
        ..EndForces::default()
    });
    let before = allocations();
    for _ in 0..200 {
        let u = runner.step(sim.gaps());
        sim.advance(u, 2e-4);
    }
    assert_eq!(allocations() - before, 0);
    assert!(sim.gaps()[0] > 1e-5, "the loop did run");
    // The whole helper allocates only its trace and runner, not per step.
    let count = |periods: usize| {
        let mut sim = quiet_sim();
        let before = allocations();
        run_closed_loop(&mut sim, &k, periods, Timing::OneStepDelay);
        allocations() - before
    };
    assert_eq!(count(10), count(1000));
}

#[test]
fn the_amplifier_limits_the_voltage_and_the_current_cannot_reverse() {
    let mut sim = quiet_sim();
    let command = [1000.0, 0.0, -1000.0, f64::NAN];
    sim.advance(command, 2e-4);
    let v = sim.coil_voltages();
    // Coil order l1 r1 l3 r3 l2 r2 l4 r4; supply ±100 V.
    assert_eq!([v[0], v[4]], [100.0, -100.0]);
    assert_eq!([v[2], v[6]], [-100.0, 100.0]);
    assert_eq!([v[1], v[5]], [10.7 * 0.63, 10.7 * 0.31], "bias held");
    assert_eq!(
        [v[3], v[7]],
        [10.7 * 0.31, 10.7 * 0.31],
        "NaN counts as 0 V"
    );
    // −100 V empties a 0.31 A coil in 0.29 H · 0.31 A / 103 V = 0.86 ms;
    // the diode then holds it at zero.
    for _ in 0..20 {
        sim.advance(command, 2e-4);
    }
    let c = sim.currents();
    assert_eq!([c[4], c[2]], [0.0, 0.0], "{c:?}");
    // +100 V raises l1 by about (100 − 6.7) V / 0.285 H · 4.2 ms = 1.4 A.
    assert!(c[0] > 1.5 && c[0] < 2.2, "{c:?}");
}

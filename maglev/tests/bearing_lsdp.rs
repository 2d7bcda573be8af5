//! `K_LSDP` on the bearing in lock-step, as the processes would run it: the
//! controller loaded from its file (Tustin at 5 kHz), one control period of
//! delay between a sample and the voltage it produces
//! ([`Timing::OneStepDelay`], as `maglev::rigs::reference` and the stack), and the
//! thesis's test, a 100 N downward step at the left end, at 10000 and
//! 20000 rpm.
//!
//! The thesis's own simulations (Figs. 5.1–5.8) are linear. With the real
//! magnets `f = k (i/g)²` and the rig's retainer bearings at 0.25 mm,
//! `K_LSDP` cannot hold 100 N: even its linear loop swings the left end by
//! 450 µm, 82 % of the magnetic gap W = 0.55 mm. So the thesis's criterion
//! is checked as the thesis ran it, with `magnets = "linearised"` and the
//! physical limit as the clearance (0.54 mm, the largest the rig file
//! allows below W; the pole faces are at W), and the nonlinear behaviour is
//! documented by its own test: the largest step it holds within the rig's
//! clearance, and what 100 N does.
//!
//! The lock-step run is then compared with the continuous-time linear
//! closed loop (continuous plant and continuous `K_LSDP`, exact matrix
//! exponential at the sample instants); see that test for the tolerance.

use maglev::lti::{four_block_positive, hinf_norm, LsdpDesign, StateSpace};
use maglev::rigs::bearing::controller_file;
use maglev::rigs::bearing::design::{self, plant};
use maglev::rigs::bearing::{
    k_lsdp, linear_model, rpm_to_rad_s, run_closed_loop, BearingRig, BearingSim, ClosedLoopTrace,
    DiscreteController, EndForces, Timing, BUILT_IN_TEXT,
};
use nalgebra::{DMatrix, DVector};
use std::sync::OnceLock;

/// W, the steady magnetic gap.
const W: f64 = 0.55e-3;
/// The largest clearance the rig file accepts below W, for the linearised runs.
const PHYSICAL_CLEARANCE: &str = "0.54e-3";

fn design_k() -> &'static LsdpDesign {
    static D: OnceLock<LsdpDesign> = OnceLock::new();
    D.get_or_init(|| k_lsdp(&BearingRig::built_in().unwrap()).unwrap())
}

/// The built-in rig with its control rate, magnet model and clearance replaced.
fn rig_with(rate_hz: f64, magnets: &str, clearance: &str) -> BearingRig {
    let text = BUILT_IN_TEXT
        .replace(
            "control_rate_hz = 5000.0",
            &format!("control_rate_hz = {rate_hz:.1}"),
        )
        .replace(
            "magnets = \"nonlinear\"",
            &format!("magnets = \"{magnets}\""),
        )
        .replace(
            "clearance_m = 0.25e-3",
            &format!("clearance_m = {clearance}"),
        );
    BearingRig::parse(&text, "test rig").unwrap()
}

/// `K_LSDP` as a controller process gets it: written to its file for `rig`
/// and loaded back (every check of the loader passed).
fn loaded_controller(rig: &BearingRig) -> DiscreteController {
    let file = controller_file::lsdp_file(design_k(), rig, None).unwrap();
    let k = controller_file::check(&file.to_toml(controller_file::HEADER), "K_LSDP", rig).unwrap();
    controller_file::discrete_controller(&k).unwrap()
}

/// A lock-step run from the levitated operating point with `force` N
/// downward at the left end from t = 0.
fn run(rig: &BearingRig, rpm: f64, force: f64, seconds: f64, timing: Timing) -> ClosedLoopTrace {
    let mut sim = BearingSim::new(rig);
    sim.clear_disturbances();
    sim.set_spin_rad_s(rpm_to_rad_s(rpm));
    sim.set_external_force(EndForces {
        left_down: force,
        ..EndForces::default()
    });
    let periods = (seconds * rig.simulation.control_rate_hz).round() as usize;
    run_closed_loop(&mut sim, &loaded_controller(rig), periods, timing)
}

fn um(v: [f64; 4]) -> [f64; 4] {
    v.map(|x| (x * 1e7).round() / 10.0)
}

#[test]
fn k_lsdp_holds_the_thesis_100_n_step_as_the_thesis_simulated_it() {
    let rig = rig_with(5000.0, "linearised", PHYSICAL_CLEARANCE);
    let supply_headroom = rig.amplifier.supply_v - 10.7 * 0.63;
    let mut horizontal = vec![];
    for rpm in [10000.0, 20000.0] {
        let tr = run(&rig, rpm, 100.0, 0.5, Timing::OneStepDelay);
        let peak = tr.peak_gaps();
        let last = *tr.gaps.last().unwrap();
        let vmax = tr
            .voltages
            .iter()
            .flat_map(|v| v.iter())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let report = format!(
            "{rpm} rpm: peak gap deviations g_l1, g_r1, g_l3, g_r3 = {:?} µm, after 0.5 s {:?} µm, \
             largest voltage deviation {vmax:.1} V, touchdowns {}",
            um(peak),
            um(last),
            tr.touchdowns
        );
        println!("{report}");
        // Levitated throughout: no end ever reached a stop, every gap
        // deviation inside the clearance (and so off the pole faces).
        assert_eq!(tr.touchdowns, 0, "{report}");
        let clearance = rig.touchdown.clearance_m;
        assert!(clearance < W);
        assert!(peak.iter().all(|&p| p < clearance), "{report}");
        // The thesis's picture: the left end swings by about 0.46 mm
        // (83 % of W), then returns; the integrator (0.01 Hz) removes the
        // rest slowly.
        assert!(peak[0] > 0.80 * W && peak[0] < 0.86 * W, "{report}");
        assert!(last.iter().all(|g| g.abs() < 2e-6), "{report}");
        // The amplifier never saturated: the run is the linear loop's.
        assert!(vmax < supply_headroom, "{report}");
        // The cross-coupled (horizontal) response: there, and smaller
        // than the vertical one; a tilt (g_l3 = −g_r3 for ll = lr).
        assert!(
            peak[2] > 1e-6 && peak[3] > 1e-6,
            "no cross-coupling: {report}"
        );
        assert!(peak[2] < peak[0] && peak[3] < peak[0], "{report}");
        horizontal.push(peak[2]);
    }
    // It grows with spin: 35 µm at 10000 rpm, 67 µm at 20000 rpm.
    assert!(
        horizontal[1] > 1.7 * horizontal[0],
        "horizontal peaks {horizontal:?} m at 10000 / 20000 rpm"
    );
}

/// Largest downward step at the left end (N, to 0.25 N) that `rig` holds
/// for 0.3 s without touching down.
fn largest_step_held(rig: &BearingRig, rpm: f64) -> f64 {
    let holds = |f: f64| run(rig, rpm, f, 0.3, Timing::OneStepDelay).touchdowns == 0;
    let (mut lo, mut hi) = (0.0, 100.0);
    assert!(!holds(hi));
    while hi - lo > 0.25 {
        let mid = 0.5 * (lo + hi);
        if holds(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[test]
fn with_the_real_magnets_k_lsdp_cannot_hold_100_n_within_the_clearance() {
    let real = rig_with(5000.0, "nonlinear", "0.25e-3");
    let linear = rig_with(5000.0, "linearised", PHYSICAL_CLEARANCE);
    let c = real.touchdown.clearance_m;
    for rpm in [10000.0, 20000.0] {
        // 100 N: the left end is thrown from one retainer bearing to the
        // other for as long as the load stays, over the whole 2 s window
        // (K_LSDP has nothing for the moment the rotor lands).
        let tr = run(&real, rpm, 100.0, 2.0, Timing::OneStepDelay);
        let g: Vec<f64> = tr.gaps.iter().map(|g| g[0]).collect();
        let at_stop = |k: usize| g[k].abs() >= c * (1.0 - 1e-9);
        let late = g.len() / 2..g.len();
        let stopped = late.clone().filter(|&k| at_stop(k)).count();
        let landings = late
            .clone()
            .skip(1)
            .filter(|&k| at_stop(k) && !at_stop(k - 1))
            .count();
        let both = late.clone().any(|k| g[k] >= c * (1.0 - 1e-9))
            && late.clone().any(|k| g[k] <= -c * (1.0 - 1e-9));
        let report = format!(
            "{rpm} rpm, 100 N, real magnets: {} touchdowns in 2 s; in the second second \
             {landings} landings, {:.0} % of the rows on a stop, both stops: {both}",
            tr.touchdowns,
            100.0 * stopped as f64 / late.len() as f64
        );
        println!("{report}");
        assert!(
            landings >= 5 && both,
            "not a cycle between the stops: {report}"
        );
        // Even with no retainer bearing short of the pole faces it fails.
        let free = rig_with(5000.0, "nonlinear", PHYSICAL_CLEARANCE);
        let tr = run(&free, rpm, 100.0, 0.3, Timing::OneStepDelay);
        assert!(
            tr.touchdowns > 0,
            "{rpm} rpm: held 100 N with the 0.54 mm stops"
        );
        assert_eq!(tr.peak_gaps()[0], 0.54e-3);
        // What it does hold: the linear loop's peak is proportional to the
        // force (4.6 µm/N), so the linearised rig would hold
        // clearance / (peak per N), 54 N; the real magnets hold less
        // (39 N): the lower coil's current cannot reverse (below), and the
        // force law is not linear over a swing of half the gap.
        let per_newton = run(&linear, rpm, 10.0, 0.3, Timing::OneStepDelay).peak_gaps()[0] / 10.0;
        let linear_limit = c / per_newton;
        let held = largest_step_held(&real, rpm);
        let tr = run(&real, rpm, held, 0.3, Timing::OneStepDelay);
        let report = format!(
            "{rpm} rpm: the real magnets hold {held:.2} N within the {:.2} mm clearance \
             (peak {:.1} µm); the linear loop would hold {linear_limit:.1} N ({:.3} µm/N)",
            c * 1e3,
            tr.peak_gaps()[0] * 1e6,
            per_newton * 1e6
        );
        println!("{report}");
        assert!(held > 25.0 && held < 0.9 * linear_limit, "{report}");
        assert!(linear_limit > 50.0 && linear_limit < 58.0, "{report}");
        assert_eq!(tr.touchdowns, 0, "{report}");
        // And a step the real rig cannot hold within the clearance but
        // recovers from: 50 N lands and lifts off again.
        let tr = run(&real, rpm, 50.0, 0.5, Timing::OneStepDelay);
        let last = *tr.gaps.last().unwrap();
        assert!(
            tr.touchdowns > 0 && last.iter().all(|g| g.abs() < 2e-6),
            "50 N at {rpm} rpm: {} touchdowns, after 0.5 s {:?} µm",
            tr.touchdowns,
            um(last)
        );
    }
    // Why: where the linear model lets the lower coil's current reverse,
    // its diode holds it at zero. Under 100 N the controller drives the
    // lower coil l2 of the left end empty within the first swing.
    let mut sim = BearingSim::new(&real);
    sim.clear_disturbances();
    sim.set_spin_rad_s(rpm_to_rad_s(10000.0));
    sim.set_external_force(EndForces {
        left_down: 100.0,
        ..EndForces::default()
    });
    let mut runner = maglev::rigs::bearing::ControllerRunner::new(&loaded_controller(&real));
    let (mut pending, mut lowest, mut emptied_at) = ([0.0; 4], f64::INFINITY, None);
    for k in 0..500 {
        let u = runner.step(sim.gaps());
        sim.advance(std::mem::replace(&mut pending, u), 2e-4);
        let i_l2 = sim.currents()[4];
        lowest = lowest.min(i_l2);
        if i_l2 == 0.0 && emptied_at.is_none() {
            emptied_at = Some(k);
        }
    }
    let k = emptied_at.unwrap_or_else(|| panic!("l2 never emptied (lowest {lowest} A)"));
    println!(
        "100 N, real magnets: coil l2 (0.31 A bias) empty after {:.1} ms",
        (k + 1) as f64 * 0.2
    );
    assert!(k < 100, "l2 emptied only after {k} periods");
}

/// The continuous linear closed loop (plant at `rpm`, continuous `k`,
/// `u = K y`) under `force` N downward at the left end from t = 0, sampled
/// every `ts` by the exact matrix exponential: the gaps at `t_k` and the
/// largest gap rate `max |ẏ|` over the run (m/s).
fn continuous_reference(
    rig: &BearingRig,
    rpm: f64,
    k: &StateSpace,
    force: f64,
    ts: f64,
    n: usize,
) -> (Vec<[f64; 4]>, f64) {
    let lm = linear_model(&rig.params(), rpm_to_rad_s(rpm));
    let (ak, bk, ck, dk) = (k.a(), k.b(), k.c(), k.d());
    let nk = ak.nrows();
    let nx = 12 + nk;
    // State [plant; controller; 1]: the constant force as a state.
    let mut a = DMatrix::zeros(nx + 1, nx + 1);
    a.view_mut((0, 0), (12, 12))
        .copy_from(&(&lm.a + &lm.b * dk * &lm.c));
    a.view_mut((0, 12), (12, nk)).copy_from(&(&lm.b * ck));
    a.view_mut((12, 0), (nk, 12)).copy_from(&(bk * &lm.c));
    a.view_mut((12, 12), (nk, nk)).copy_from(ak);
    for i in 0..12 {
        a[(i, nx)] = lm.b_force[(i, 0)] * force;
    }
    let step = (&a * ts).exp();
    let mut x = DVector::zeros(nx + 1);
    x[nx] = 1.0;
    let (mut out, mut rate) = (Vec::with_capacity(n), 0.0f64);
    // The gap rates are states: max |ẏ| on the sample grid, refined 10×.
    let fine = (&a * (ts / 10.0)).exp();
    for _ in 0..n {
        let y = &lm.c * x.rows(0, 12);
        out.push([y[0], y[1], y[2], y[3]]);
        let mut xf = x.clone();
        for _ in 0..10 {
            for i in [2, 3, 8, 9] {
                rate = rate.max(xf[i].abs());
            }
            xf = &fine * &xf;
        }
        x = &step * &x;
    }
    (out, rate)
}

/// Largest |lock-step − reference| over all axes and samples, m.
fn max_error(a: &[[f64; 4]], b: &[[f64; 4]]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| (0..4).map(move |i| (x[i] - y[i]).abs()))
        .fold(0.0, f64::max)
}

/// ‖T‖∞, T = (I − P K)⁻¹ P K, the complementary sensitivity at the plant's
/// output (positive feedback).
fn complementary_sensitivity_peak(rig: &BearingRig, rpm: f64, k: &StateSpace) -> f64 {
    let p = plant(&rig.params(), rpm).unwrap();
    let s = four_block_positive(&p, k)
        .unwrap()
        .select(&[0, 1, 2, 3], &[0, 1, 2, 3])
        .unwrap();
    let (a, b, c, d) = s.into_parts();
    let t = StateSpace::new(a, b, c, d - DMatrix::identity(4, 4)).unwrap();
    hinf_norm(&t).unwrap().norm
}

#[test]
fn lock_step_matches_the_continuous_linear_closed_loop_within_the_sampling_error() {
    // Tolerance. The sampled loop differs from the continuous one by (i)
    // the zero-order hold, which delays the voltage by T/2 on average,
    // (ii) the stack's one period of delay, T, and (iii) Tustin's frequency
    // warping, relative error (ωT)²/12 ≈ 2e-4 at the loop's crossover
    // (about 35 Hz), negligible. A loop delay τ = 1.5 T changes the applied
    // voltage by about −τ u̇; to first order in τ the gaps change by
    // δy ≈ −τ T(s) ẏ, T = (I − PK)⁻¹PK the complementary sensitivity. So
    // |δy| ≲ τ ‖T‖∞ max|ẏ| (the H∞ norm bounds the gain to a signal's peak
    // only roughly, hence "≲"; the measured error is 37–57 % of it; ‖T‖∞
    // is 4.5 at 10000 rpm, 5.9 at 20000 rpm). Two
    // checks that the difference is the sampling and nothing else: it is
    // first order in T (halving T halves it), and it scales with τ (the
    // same loop without the delay, τ = T/2, has a third of it).
    let d = design_k();
    let rig5 = rig_with(5000.0, "linearised", PHYSICAL_CLEARANCE);
    let rig10 = rig_with(10000.0, "linearised", PHYSICAL_CLEARANCE);
    for rpm in [10000.0, 20000.0] {
        let mut errors = vec![];
        for (rig, timing) in [
            (&rig5, Timing::OneStepDelay),
            (&rig10, Timing::OneStepDelay),
            (&rig5, Timing::Immediate),
        ] {
            let ts = rig.control_period_s();
            let n = (0.3 / ts).round() as usize;
            let (reference, rate) = continuous_reference(rig, rpm, &d.controller, 100.0, ts, n);
            let tr = run(rig, rpm, 100.0, 0.3, timing);
            assert_eq!(tr.gaps.len(), n);
            assert_eq!(tr.touchdowns, 0);
            let err = max_error(&tr.gaps, &reference);
            let tau = match timing {
                Timing::OneStepDelay => 1.5 * ts,
                Timing::Immediate => 0.5 * ts,
            };
            let m_t = complementary_sensitivity_peak(rig, rpm, &d.controller);
            let tol = tau * m_t * rate;
            let peak = reference.iter().map(|g| g[0].abs()).fold(0.0, f64::max);
            let report = format!(
                "{rpm} rpm, {:.0} Hz, {timing:?}: largest difference {:.2} µm ({:.1} % of the \
                 {:.1} µm peak); tolerance τ ‖T‖∞ max|ẏ| = {:.3e} s × {m_t:.3} × {rate:.4} m/s \
                 = {:.2} µm",
                1.0 / ts,
                err * 1e6,
                100.0 * err / peak,
                peak * 1e6,
                tau,
                tol * 1e6
            );
            println!("{report}");
            assert!(err <= tol, "{report}");
            // Not trivially small either: the estimate has the right scale.
            assert!(err >= 0.3 * tol, "{report}");
            errors.push(err);
        }
        let halving = errors[0] / errors[1];
        let delay = errors[0] / errors[2];
        println!(
            "{rpm} rpm: error ratio 5 kHz / 10 kHz {halving:.3}, with / without delay {delay:.3}"
        );
        assert!(
            (1.8..2.2).contains(&halving),
            "not first order in T: {halving}"
        );
        assert!(
            (2.7..3.3).contains(&delay),
            "does not scale with the delay: {delay}"
        );
    }
}

#[test]
fn the_sampled_loop_is_stable_at_both_spins_with_the_stacks_timing() {
    // The loop the lock-step runs above close, as eigenvalues: ZOH plant,
    // Tustin K_LSDP, one period of delay (the loader's check).
    let rig = BearingRig::built_in().unwrap();
    let k = loaded_controller(&rig);
    let mut radii = vec![];
    for rpm in [0.0, 10000.0, 20000.0] {
        let l = design::sampled_closed_loop(&rig.params(), rpm, &k, 2e-4, Timing::OneStepDelay)
            .unwrap();
        assert_eq!(l.eigenvalues.len(), 52);
        assert!(
            l.is_stable(),
            "{rpm} rpm: spectral radius {}",
            l.spectral_radius()
        );
        radii.push(l.spectral_radius());
    }
    println!("spectral radii at 0, 10000, 20000 rpm: {radii:?}");
    // Slowest mode: the integrator of c1/c2 (0.01 Hz) and the rotor's
    // least damped mode move towards the unit circle as the spin grows.
    assert!(radii[0] < radii[1] && radii[1] < radii[2], "{radii:?}");
}

/// `bearing::hadamard::disturbance_response` (what `supervisor design` reports
/// and plots: the closed loop discretised by `c2d_zoh`, the force as an
/// input) against [`continuous_reference`] (the force as a state, one
/// matrix exponential of the augmented system): the same response at every
/// sample of the first 0.1 s (the peak is near 20 ms), at both spins.
#[test]
fn the_reported_disturbance_response_is_the_continuous_linear_loop() {
    use maglev::rigs::bearing::hadamard::{disturbance_response, DISTURBANCE_STEP_S};
    let rig = BearingRig::built_in().unwrap();
    let k = &design_k().controller;
    for rpm in [10000.0, 20000.0] {
        let r = disturbance_response(&rig.params(), rpm, k, 100.0).unwrap();
        assert_eq!(r.step_s, DISTURBANCE_STEP_S);
        let n = 2000;
        let (reference, _) = continuous_reference(&rig, rpm, k, 100.0, DISTURBANCE_STEP_S, n + 1);
        // r.gaps_m[i] is at t = (i + 1) step, reference[i] at t = i step.
        let err = max_error(&r.gaps_m[..n], &reference[1..=n]);
        let peak = reference.iter().map(|g| g[0].abs()).fold(0.0, f64::max);
        assert!(peak > 300e-6, "{rpm}: peak {peak}");
        assert!(
            err < 1e-9 * peak,
            "{rpm}: differs by {err:e} (peak {peak:e})"
        );
    }
}

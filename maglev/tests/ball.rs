//! Rig 4, the levitated ball, against `oracles/ball/ball_ref.py` (SciPy's
//! `place_poles`, python-control's `acker` and `step_info`, `solve_ivp`):
//! the tutorial's gains, the gains at the tick, and the nonlinear rig under
//! them, lifting off and following a step.

use maglev::lti::linalg::C64;
use maglev::lti::{acker, acker_observer};
use maglev::rigs::ball::{BallDesign, BallRig};
use maglev::rigs::reference::InProcess;
use maglev::rigs::registry::AnyRig;
use maglev::rigs::{ControllerChoice, Drive, Rig};
use nalgebra::DMatrix;

fn close(what: &str, got: &[f64], want: &[f64], rtol: f64) {
    for (g, w) in got.iter().zip(want) {
        assert!(
            (g - w).abs() <= rtol * w.abs().max(1e-9),
            "{what}: {got:?} against {want:?}"
        );
    }
}

/// The tutorial's own printed model, rounded (980, -2.8): its gains for
/// its two sets of poles, and its observer.
#[test]
fn acker_gives_the_tutorials_gains_on_its_rounded_model() {
    let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 980.0, 0.0, -2.8, 0.0, 0.0, -100.0]);
    let b = DMatrix::from_column_slice(3, 1, &[0.0, 0.0, 100.0]);
    let c = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]);
    let poles = [
        C64::new(-20.0, 20.0),
        C64::new(-20.0, -20.0),
        C64::new(-100.0, 0.0),
    ];
    let k = acker(&a, &b, &poles).unwrap();
    close(
        "K",
        k.as_slice(),
        &[-775.7142857142856, -20.64285714285714, 0.4],
        1e-9,
    );
    let acl = &a - &b * &k;
    let nbar = -1.0 / (&c * acl.lu().solve(&b).unwrap())[(0, 0)];
    // The tutorial prints Nbar = -285.7143.
    assert!((nbar + 285.71428571428567).abs() < 1e-9, "{nbar}");
    let obs = [
        C64::new(-100.0, 0.0),
        C64::new(-101.0, 0.0),
        C64::new(-102.0, 0.0),
    ];
    let l = acker_observer(&a, &c, &obs).unwrap();
    close("L", &l.as_slice()[..2], &[203.0, 11282.0], 1e-9);
    assert!(l[2].abs() < 1e-6, "{l}");
    // Poles that are not a conjugate pair, an uncontrollable pair: refused.
    let bad = [
        C64::new(-20.0, 20.0),
        C64::new(-20.0, 0.0),
        C64::new(-100.0, 0.0),
    ];
    assert!(acker(&a, &b, &bad).is_err());
    let b0 = DMatrix::from_column_slice(3, 1, &[1.0, 0.0, 0.0]);
    let a0 = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 2.0, 3.0]));
    let e = acker(&a0, &b0, &poles).unwrap_err().to_string();
    assert!(e.contains("not controllable"), "{e}");
}

/// The built-in rig's design: the exact linearisation (A21 = g/h0 = 981)
/// and its gains, continuous and at the 1 kHz tick (ZOH, z = e^{sT}).
#[test]
fn the_built_in_design_matches_scipy() {
    let rig = BallRig::built_in().unwrap();
    let d = BallDesign::of(&rig).unwrap();
    assert!((d.i0 - 7.003570517957251).abs() < 1e-12, "{}", d.i0);
    close(
        "A row 2",
        &[d.a[(1, 0)], d.a[(1, 2)]],
        &[981.0, -2.8014282071829006],
        1e-12,
    );
    close(
        "K",
        d.k.as_slice(),
        &[-775.81856084242, -20.63590273410339, 0.4],
        1e-9,
    );
    assert!((d.nbar + 285.5686245854125).abs() < 1e-8, "{}", d.nbar);
    close("L", &d.l.as_slice()[..2], &[203.0, 11283.0], 1e-9);
    close(
        "Kd",
        d.kd.as_slice(),
        &[-770.4443869036742, -20.610049600923247, 0.40086625932019165],
        1e-8,
    );
    assert!((d.nbar_d + 279.89110523487665).abs() < 1e-7, "{}", d.nbar_d);
    close(
        "Ld",
        &d.ld.as_slice()[..2],
        &[0.19401849564429308, 10.390212039406546],
        1e-8,
    );
    use maglev::rigs::RigDesign;
    let report = rig.design_report().unwrap().json;
    let open: Vec<f64> = serde_json::from_value(report["open_loop_poles"].clone()).unwrap();
    close(
        "open-loop poles",
        &open,
        &[-100.0, -31.320919526731643, 31.32091952673165],
        1e-9,
    );
    let (feedback, observer) = d.closed_loop_poles();
    let mut re: Vec<f64> = feedback.iter().chain(&observer).map(|p| p.re).collect();
    re.sort_by(f64::total_cmp);
    close(
        "poles",
        &re,
        &[-102.0, -101.0, -100.0, -100.0, -20.0, -20.0],
        1e-8,
    );
}

/// The built-in rig without noise or quantisation (as the oracle), one
/// tick after another; the reference steps to `to` at `at_s`.
fn run(seconds: f64, to: f64, at_s: f64) -> Vec<(f64, f64)> {
    let values = [
        ("sensors.position_noise_m".to_string(), 0.0),
        ("sensors.current_noise_a".to_string(), 0.0),
        ("sensors.position_adc_bits".to_string(), 32.0),
        ("sensors.current_adc_bits".to_string(), 32.0),
    ];
    let AnyRig::Ball(rig) = AnyRig::load_with("ball", &values).unwrap() else {
        panic!("not a ball rig");
    };
    let mut sim = InProcess::new(rig.as_ref(), &ControllerChoice::default(), None).unwrap();
    let ticks = (seconds / rig.period_s()).round() as u64;
    (0..ticks)
        .map(|k| {
            let t = k as f64 * rig.period_s();
            let d = Drive {
                tick: k,
                t_sim_ns: k * rig.period_ns(),
                reference_m: if t >= at_s - 1e-12 { to } else { 0.010 },
                ..Drive::default()
            };
            (t, sim.tick(&d).state.gap_m)
        })
        .collect()
}

/// Overshoot (% of the move), peak time and 2 % settling after `t0`,
/// against the final value (the oracle's `figures`).
fn figures(run: &[(f64, f64)], t0: f64, from: f64) -> (f64, f64, f64, f64) {
    let after: Vec<(f64, f64)> = run
        .iter()
        .filter(|(t, _)| *t >= t0 - 1e-12)
        .map(|(t, h)| (t - t0, *h))
        .collect();
    let last = after.last().unwrap().1;
    let down = last < from;
    let beyond = |h: f64| if down { last - h } else { h - last };
    let (tp, hp) = after
        .iter()
        .copied()
        .max_by(|a, b| beyond(a.1).total_cmp(&beyond(b.1)))
        .unwrap();
    let band = 0.02 * (last - from).abs();
    let settle = after
        .iter()
        .rposition(|(_, h)| (h - last).abs() > band)
        .map_or(0.0, |i| after[i + 1].0);
    (
        last,
        beyond(hp).max(0.0) / (last - from).abs() * 100.0,
        tp,
        settle,
    )
}

#[test]
fn the_ball_lifts_off_its_support_as_the_oracle_does() {
    let r = run(1.0, 0.010, 0.0);
    let min = r.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    // Oracle: min h 9.927874917 mm, final 10.000 mm, settled (2 %) at 0.234 s.
    assert!((min - 0.009927874917184203).abs() < 0.2e-6, "{min}");
    let (last, _, _, settle) = figures(&r, 0.0, 0.012);
    assert!((last - 0.010).abs() < 0.05e-6, "{last}");
    assert!((settle - 0.234).abs() <= 0.0015, "{settle}");
}

/// The tutorial's step figure on the nonlinear rig: a 0.1 mm step keeps
/// to its linear response (overshoot 4.10 %, peak 0.169 s, settling
/// 0.222 s by `control.step_info`); the oracle's nonlinear rig gives
/// 4.31 %, 0.165 s, 0.218 s. A 1 mm step leaves the offset the linear
/// design has away from its operating point (oracle: 8.8843 mm for 9 mm).
#[test]
fn a_small_step_follows_the_tutorials_response_and_a_large_one_keeps_its_offset() {
    let r = run(1.5, 0.0099, 0.5);
    let (last, over, tp, settle) = figures(&r, 0.5, 0.010);
    assert!((last - 0.009899102917921617).abs() < 0.05e-6, "{last}");
    assert!((over - 4.308224381744511).abs() < 0.1, "{over}");
    assert!((tp - 0.165).abs() <= 0.0015, "{tp}");
    assert!((settle - 0.218).abs() <= 0.0015, "{settle}");
    // Within a few tenths of the tutorial's linear figures.
    assert!(
        (over - 4.10).abs() < 0.5 && (tp - 0.169).abs() < 0.01 && (settle - 0.222).abs() < 0.01
    );
    let r = run(1.5, 0.009, 0.5);
    let last = r.last().unwrap().1;
    assert!((last - 0.008884318346016773).abs() < 0.5e-6, "{last}");
}

#[test]
fn bad_ball_files_are_refused_naming_the_field() {
    for (path, v, says) in [
        ("ball.mass_kg", -1.0, "ball.mass_kg"),
        ("ball.support_m", 0.009, "ball.support_m"),
        ("ball.magnet_stop_m", 0.011, "ball.magnet_stop_m"),
        ("amplifier.max_output_v", 5.0, "R i0 = 7.0036 V"),
        ("ball.internal_step_s", 3e-4, "whole number"),
        ("sensors.position_range_m", 0.01, "sensors.position_range_m"),
        ("sensors.position_adc_bits", 0.0, "between 1 and 32"),
    ] {
        let e = AnyRig::load_with("ball", &[(path.to_string(), v)])
            .unwrap_err()
            .to_string();
        assert!(e.contains(says), "{path} = {v}: {e}");
    }
    let text = maglev::rigs::ball::BUILT_IN_TEXT;
    for (from, to, says) in [
        (
            "[-100.0, 0.0]]\nobserver",
            "[10.0, 0.0]]\nobserver",
            "negative real part",
        ),
        ("[-20.0, -20.0]", "[-20.0, -10.0]", "conjugate"),
        (
            "[[-100.0, 0.0], [-101.0, 0.0], [-102.0, 0.0]]",
            "[[-100.0, 0.0]]",
            "three poles",
        ),
        (
            "mass_kg = 0.05",
            "mass_kg = 0.05\ncolour = 1",
            "unknown field `colour`",
        ),
    ] {
        assert!(text.contains(from), "{from}");
        let e = AnyRig::parse(&text.replace(from, to), "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains(says), "{from} -> {to}: {e}");
    }
}

/// A tick far from the loop's time scale is refused by the rule that
/// names it, before any design is tried (the design's matrix exponential
/// of A·T is bounded too, `maglev::lti::discretize::c2d_zoh`).
#[test]
fn a_rate_outside_10_hz_to_100_khz_is_refused_by_name() {
    for rate in [1e-300, 1e-3, 0.5, 5.0, 2e5, 1e9] {
        let err = AnyRig::load_with("ball", &[("sensors.rate_hz".to_string(), rate)])
            .err()
            .unwrap_or_else(|| panic!("sensors.rate_hz = {rate} accepted"))
            .to_string();
        assert!(err.contains("sensors.rate_hz"), "{rate}: {err}");
    }
    assert!(AnyRig::load_with("ball", &[("sensors.rate_hz".to_string(), 2000.0)]).is_ok());
}

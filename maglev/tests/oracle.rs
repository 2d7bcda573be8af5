//! Independent-oracle numerics tests for Rig 1 (seed 000, eq. 3, 10, 17-19; docs/rigs.md).
//!
//! The reference literals below come from scipy 1.17.1 / numpy 2.4.6, not from
//! this crate: `solve_ivp` (DOP853, rtol = 1e-12, atol = [1e-17 m, 1e-15 m/s,
//! 1e-15 A], integrated exactly to each output time; Radau with the same
//! settings agrees to < 2e-16 m / 5e-16 m/s open loop and < 2e-15 m / 4e-14 m/s
//! closed loop) and `signal.step` of eq. (19) on a 1e-4 grid over 0..40
//! (normalised time). Regenerate with `python3 oracles/suspension/suspension_ref.py` (the
//! script, verbatim but for this comment):
//!
//!     # Independent oracle for maglev/tests/oracle.rs (Rig 1, seed 000 eq. 3, 5, 17-19; docs/rigs.md).
//!     import numpy as np; from scipy.integrate import solve_ivp; from scipy import signal
//!     M, X0, R, L00, L0, g = 5.10, 0.006, 35.6, 1.50, 1.15, 9.80665
//!     T0 = L0 / R; V0 = g * T0; I0 = float(np.sqrt(2 * M * g * X0 / L0)); E0 = R * I0
//!     H = g * T0**2 / (2 * X0); a = L00 / L0 + 1
//!     wn = (4 * H / a) ** (1 / 3) if H * a * a > 0.25 else 2 * np.sqrt(H)  # Table 1, positive amp
//!     K0 = a * wn * (wn**2 / (4 * H) + 2); Kv0 = a * wn**2 + 2 * H * (a - 1); Ki0 = 2 * a * wn - 1
//!     K, Kv, Ki = K0 * E0 / X0, Kv0 * E0 / V0, Ki0 * E0 / I0
//!     def eq3(t, s, e_of, f):
//!         x, v, i = s; e = e_of(s); k = L0 * X0
//!         return [v, g + f / M - k * i * i / (2 * M * x * x), (e - R * i + k * v * i / (x * x)) / (L00 + k / x)]
//!     def run(y0, ts, e_of, f, method, **kw):  # integrate exactly to each output time (no dense output)
//!         out, t, y = [], 0.0, np.array(y0, float)
//!         for te in ts:
//!             sol = solve_ivp(eq3, (t, te), y, method=method, rtol=1e-12, atol=[1e-17, 1e-15, 1e-15], args=(e_of, f), **kw)
//!             t, y = te, sol.y[:, -1]; out.append((te, *y))
//!         return out
//!     print(f"H={H!r} a={a!r} wn={wn!r} K0={K0!r} Kv0={Kv0!r} Ki0={Ki0!r} I0={I0!r}")
//!     # 1. open loop, e = 30 V, f = 3 N
//!     for m in ("DOP853", "Radau"):
//!         for r in run([6.5e-3, -0.02, 0.7], [0.005, 0.010, 0.020], lambda s: 30.0, 3.0, m):
//!             print("open", m, *(repr(float(q)) for q in r))
//!     # 2. closed loop, continuous unsaturated amplifier, xr: 6 -> 6.75 mm at t = 0
//!     xr = 6.75e-3; ctl = lambda s: K * (s[0] - xr) + Kv * s[1] + Ki * (I0 * xr / X0 - s[2]) + E0 * xr / X0
//!     for m in ("DOP853", "Radau"):
//!         for r in run([X0, 0.0, I0], [0.02, 0.05, 0.1, 0.2, 0.5], ctl, 0.0, m):
//!             print("closed", m, *(repr(float(q)) for q in r))
//!         pk = lambda t, s, *_: s[1]; pk.direction = -1  # v: + -> -, the gap's maximum
//!         sol = solve_ivp(eq3, (0, 0.5), [X0, 0.0, I0], method=m, rtol=1e-12, atol=[1e-17, 1e-15, 1e-15], args=(ctl, 0.0), events=pk)
//!         print("peak", m, "t", repr(float(sol.t_events[0][0])), "x", repr(float(sol.y_events[0][0][0])))
//!     # 3. linear closed loop (19), normalised time, step via signal.step on a fine grid
//!     T = np.linspace(0, 40, 400001)
//!     for name, sys in (("tf", signal.lti([wn**3], np.polymul([1, wn], [1, wn, wn**2]))),
//!                       ("ss", signal.StateSpace([[0, 2 * H, 0], [2, 0, -2], [K0 / a, (Kv0 + 2 * H) / a, -(1 + Ki0) / a]],
//!                                                [[0], [0], [(Ki0 + 1 - K0) / a]], [[1, 0, 0]], [[0]]))):
//!         t, y = signal.step(sys, T=T)
//!         out = np.nonzero(np.abs(y - y[-1]) > 0.02)[0][-1]  # last sample outside the 2 % band
//!         print("linear", name, "final", repr(float(y[-1])), "overshoot", repr(float(y.max() / y[-1] - 1)),
//!               "t_peak", repr(float(t[y.argmax()])), "settle_last_out", repr(float(t[out])), "settle*wn", repr(float(t[out] * wn)))
//!         print("linear", name, "y(t)", *(f"{t[k]:g}:{float(y[k])!r}" for k in (10000, 20000, 43190, 60000, 100000)))

use maglev::analysis::step_metrics;
use maglev::rigs::suspension::model::{rk4, Design, Magnet, State, StateFeedback};
use maglev::rigs::suspension::SuspensionRig;

fn rig() -> SuspensionRig {
    SuspensionRig::load("suspension").expect("built-in suspension rig")
}

/// Asserts every `(t, rust, oracle)` row agrees within `tol`; prints the worst.
fn check(what: &str, rows: &[(f64, f64, f64)], tol: f64) {
    let mut worst: f64 = 0.0;
    for &(t, got, want) in rows {
        let err = (got - want).abs();
        worst = worst.max(err);
        assert!(
            err <= tol,
            "{what} at t = {t}: rust {got:e}, oracle {want:e}, |diff| {err:e} > {tol:e}"
        );
    }
    eprintln!("{what}: worst |diff| {worst:e} (tol {tol:e})");
}

#[test]
fn design_parameters_match_the_oracle() {
    // Guards the premise of the other tests: the gains in the oracle are
    // the ones the crate computes.
    let d = Design::from_rig(&rig());
    for (name, got, want) in [
        ("H", d.base.h, 0.8527762846257836),
        ("a", d.base.a, 2.3043478260869565),
        ("wn", d.wn, 1.139678505106007),
        ("K0", d.k0, 6.252431371358119),
        ("Kv0", d.kv0, 5.217675352720963),
        ("Ki0", d.ki0, 4.252431371358119),
        ("I0", d.base.i0, 0.7224156216713358),
    ] {
        assert!(
            ((got - want) / want).abs() < 1e-13,
            "{name}: rust {got}, oracle {want}"
        );
    }
}

#[test]
fn open_loop_eq3_matches_solve_ivp() {
    // e = 30 V, f = 3 N from x = 6.5 mm, v = -0.02 m/s, i = 0.7 A.
    // Oracle: (t, x, v, i).
    const ORACLE: [(f64, f64, f64, f64); 3] = [
        (
            0.005,
            0.006430440906087643,
            -0.008091191139467283,
            0.7065338934026094,
        ),
        (
            0.010,
            0.006416775461250284,
            0.0024305187044202266,
            0.715034967607259,
        ),
        (
            0.020,
            0.006536038051051553,
            0.021092170846145356,
            0.736854809653286,
        ),
    ];
    let m = Magnet::from_rig(&rig());
    let (e, f) = (30.0, 3.0);
    let h: f64 = 1e-6;
    let mut s = State {
        x: 6.5e-3,
        v: -0.02,
        i: 0.7,
    };
    let (mut xs, mut vs, mut is) = (vec![], vec![], vec![]);
    let mut n = 0usize;
    for &(t, x, v, i) in &ORACLE {
        let steps = (t / h).round() as usize;
        while n < steps {
            s = rk4(&s, h, |q| m.derivative(q, e, f));
            n += 1;
        }
        xs.push((t, s.x, x));
        vs.push((t, s.v, v));
        is.push((t, s.i, i));
    }
    // RK4 at 1e-6 s against time constants of >= 1/57 s: truncation is
    // ~(57e-6)^4 relative, so only rounding over 2e4 steps remains.
    // Observed: 2e-17 m, 1e-15 m/s, 6e-15 A; oracle (DOP853 vs Radau)
    // 1e-17 m, 4e-16 m/s, 1e-16 A. The tolerances leave >= 100x margin
    // (FMA / libm differences) and still catch a 1e-9 relative change in
    // the voltage (shifts i by ~1e-12 A and x by ~1e-14 m in 20 ms).
    check("open loop x [m]", &xs, 1e-14);
    check("open loop v [m/s]", &vs, 1e-12);
    check("open loop i [A]", &is, 1e-12);
}

#[test]
fn continuous_closed_loop_step_matches_solve_ivp() {
    // Nonlinear plant, ideal sensors, unsaturated continuous amplifier:
    // e = StateFeedback::voltage at every RK4 stage; xr 6 -> 6.75 mm at t = 0.
    // Oracle: (t, x).
    const ORACLE: [(f64, f64); 5] = [
        (0.02, 0.00603031169257351),
        (0.05, 0.006260959037857426),
        (0.10, 0.006715466224465731),
        (0.20, 0.006772369496720741),
        (0.50, 0.006749716966069838),
    ];
    const PEAK_T: f64 = 0.14447959537512872;
    const PEAK_X: f64 = 0.006830335090205042;
    let rig = rig();
    let m = Magnet::from_rig(&rig);
    let d = Design::from_rig(&rig);
    let c = StateFeedback::from_design(&d);
    let xr = 6.75e-3;
    let h: f64 = 1e-5;
    let mut s = State {
        x: d.base.x0,
        v: 0.0,
        i: d.base.i0,
    };
    let steps = (0.5 / h).round() as usize;
    let mut xs = Vec::with_capacity(steps + 1);
    xs.push(s.x);
    for _ in 0..steps {
        s = rk4(&s, h, |q| {
            m.derivative(q, c.voltage(q.x, q.v, q.i, xr), 0.0)
        });
        xs.push(s.x);
    }
    let rows: Vec<(f64, f64, f64)> = ORACLE
        .iter()
        .map(|&(t, x)| (t, xs[(t / h).round() as usize], x))
        .collect();
    // Closed-loop poles ~35 rad/s: RK4 truncation at 1e-5 s is ~1e-14
    // relative. Observed 1e-15 m; oracle (DOP853 vs Radau) 1e-15 m.
    check("closed loop x [m]", &rows, 1e-12);

    // Peak: largest sample, refined by the parabola through its neighbours.
    let k = (1..steps)
        .max_by(|&a, &b| xs[a].total_cmp(&xs[b]))
        .expect("samples");
    let (y0, y1, y2) = (xs[k - 1], xs[k], xs[k + 1]);
    let den = y0 - 2.0 * y1 + y2;
    let off = 0.5 * (y0 - y2) / den;
    let peak_t = (k as f64 + off) * h;
    let peak_x = y1 - 0.25 * (y0 - y2) * off;
    // Observed 2e-16 m and 5e-10 s (the parabola's own error; the peak is
    // flat, so its time is the ill-conditioned figure).
    check("closed loop peak x [m]", &[(peak_t, peak_x, PEAK_X)], 1e-12);
    check("closed loop peak t [s]", &[(peak_t, peak_t, PEAK_T)], 1e-8);
}

#[test]
fn linear_closed_loop_eq19_matches_signal_step() {
    // scipy signal.step of wn³ / ((s + wn)(s² + wn s + wn²)), normalised time.
    const OVERSHOOT: f64 = 0.08146544146581047;
    // Last 1e-4 grid sample outside the 2 % band (= 6.637 / wn).
    const SETTLING: f64 = 5.8239;
    // (t after the step, y).
    const Y: [(f64, f64); 5] = [
        (1.0, 0.13513587729178675),
        (2.0, 0.5578571032669878),
        (4.319, 1.0814654413115548),
        (6.0, 1.012291090221251),
        (10.0, 1.0016550010117888),
    ];
    let d = Design::from_rig(&rig());
    let (h2, a) = (2.0 * d.base.h, d.base.a);
    let (k0, kv0, ki0) = (d.k0, d.kv0, d.ki0);
    // Linearised eq. (5) around x0 = i0 = 1 with the feedback of eq. (10)
    // in normalised deviations: x' = 2H v, v' = 2x − 2i,
    // a i' = e − i + 2H v, e = K0 (x − xr) + Kv0 v + Ki0 (xr − i) + xr.
    let lin = |s: &State, xr: f64| {
        let e = k0 * (s.x - xr) + kv0 * s.v + ki0 * (xr - s.i) + xr;
        State {
            x: h2 * s.v,
            v: 2.0 * (s.x - s.i),
            i: (e - s.i + h2 * s.v) / a,
        }
    };
    // Normalised time, dt = 1e-3: the step at t = 1 leaves 20 samples for
    // step_metrics' 0.02-wide initial window; t_end = 41 is 40 after the step.
    let dt = 1e-3;
    let (k_step, k_end) = (1000usize, 41_000usize);
    let mut s = State::default();
    let mut t = Vec::with_capacity(k_end + 1);
    let mut y = Vec::with_capacity(k_end + 1);
    for k in 0..=k_end {
        t.push(k as f64 * dt);
        y.push(s.x);
        let xr = if k >= k_step { 1.0 } else { 0.0 };
        s = rk4(&s, dt, |q| lin(q, xr));
    }
    let t_step = k_step as f64 * dt;
    let m = step_metrics(&t, &y, t_step, k_end as f64 * dt).expect("a step");
    eprintln!(
        "linear: overshoot {} (oracle {OVERSHOOT}), settling {} (oracle {SETTLING}), \
         settling·wn {}, final {}",
        m.overshoot,
        m.settling_time,
        m.settling_time * d.wn,
        m.final_value
    );
    assert!((m.final_value - 1.0).abs() < 1e-6, "{}", m.final_value);
    assert!(m.initial.abs() < 1e-15, "{}", m.initial);
    assert!(
        (m.overshoot - OVERSHOOT).abs() < 0.005,
        "overshoot {} vs oracle {OVERSHOOT}",
        m.overshoot
    );
    assert!(
        ((m.settling_time - SETTLING) / SETTLING).abs() < 0.02,
        "settling {} vs oracle {SETTLING}",
        m.settling_time
    );
    // The paper's figures: about 8 % and 6.6 / wn.
    assert!((m.overshoot - 0.08).abs() < 0.01, "{}", m.overshoot);
    assert!((m.settling_time * d.wn - 6.6).abs() < 0.1);
    // Pointwise: observed 4e-13 (scipy's tf and state-space forms differ by
    // 1e-12 themselves); 1e-10 still catches a 1e-8 change in a gain.
    let rows: Vec<(f64, f64, f64)> = Y
        .iter()
        .map(|&(tt, want)| (tt, y[k_step + (tt / dt).round() as usize], want))
        .collect();
    check("linear step y", &rows, 1e-10);
}

"""Reference values for maglev/tests/oracle.rs (rig 1, the DC-electromagnet
suspension of seed 000: eq. 3, 5, 10, 17-19, the apparatus of section 6).

What it computes (the body below is the script printed verbatim in the
header of maglev/tests/oracle.rs, which remains the record; only its first
comment line names docs/rigs.md instead of a file outside the repository):

- the design H, a, wn, K0, Kv0, Ki0, I0 from M, X0, R, L00, L0, g (Table 1,
  positive-only amplifier) (`design_parameters_match_the_oracle`);
- eq. (3) open loop, e = 30 V, f = 3 N, from (6.5 mm, -0.02 m/s, 0.7 A): the
  state at 5, 10, 20 ms;
- the closed loop with the continuous, unsaturated amplifier, reference
  6 -> 6.75 mm at t = 0, from rest at 6 mm: the state at 0.02, 0.05, 0.1,
  0.2, 0.5 s and the peak of the gap (10.7 % overshoot: the nonlinear plant);
- the linear closed loop (19) in normalised time by signal.step on a 1e-4
  grid over 0..40, as a transfer function and as a state space: final
  value, overshoot (8.1 %), peak time, the last sample outside the 2 % band
  and settling x wn (6.64), and y(t) at 1, 2, 4.319, 6, 10.

Each integration by solve_ivp (DOP853, rtol 1e-12, atol [1e-17 m,
1e-15 m/s, 1e-15 A], integrated exactly to each output time), repeated
with Radau as a cross-check.

Run from anywhere: python3 oracles/suspension/suspension_ref.py (about 10 s)
Dependencies: pip install numpy scipy control slycot (this script needs
numpy and scipy only; the test's numbers: scipy 1.17.1, numpy 2.4.6).
"""
# Independent oracle for maglev/tests/oracle.rs (Rig 1, seed 000 eq. 3, 5, 17-19; docs/rigs.md).
import numpy as np; from scipy.integrate import solve_ivp; from scipy import signal
M, X0, R, L00, L0, g = 5.10, 0.006, 35.6, 1.50, 1.15, 9.80665
T0 = L0 / R; V0 = g * T0; I0 = float(np.sqrt(2 * M * g * X0 / L0)); E0 = R * I0
H = g * T0**2 / (2 * X0); a = L00 / L0 + 1
wn = (4 * H / a) ** (1 / 3) if H * a * a > 0.25 else 2 * np.sqrt(H)  # Table 1, positive amp
K0 = a * wn * (wn**2 / (4 * H) + 2); Kv0 = a * wn**2 + 2 * H * (a - 1); Ki0 = 2 * a * wn - 1
K, Kv, Ki = K0 * E0 / X0, Kv0 * E0 / V0, Ki0 * E0 / I0
def eq3(t, s, e_of, f):
    x, v, i = s; e = e_of(s); k = L0 * X0
    return [v, g + f / M - k * i * i / (2 * M * x * x), (e - R * i + k * v * i / (x * x)) / (L00 + k / x)]
def run(y0, ts, e_of, f, method, **kw):  # integrate exactly to each output time (no dense output)
    out, t, y = [], 0.0, np.array(y0, float)
    for te in ts:
        sol = solve_ivp(eq3, (t, te), y, method=method, rtol=1e-12, atol=[1e-17, 1e-15, 1e-15], args=(e_of, f), **kw)
        t, y = te, sol.y[:, -1]; out.append((te, *y))
    return out
print(f"H={H!r} a={a!r} wn={wn!r} K0={K0!r} Kv0={Kv0!r} Ki0={Ki0!r} I0={I0!r}")
# 1. open loop, e = 30 V, f = 3 N
for m in ("DOP853", "Radau"):
    for r in run([6.5e-3, -0.02, 0.7], [0.005, 0.010, 0.020], lambda s: 30.0, 3.0, m):
        print("open", m, *(repr(float(q)) for q in r))
# 2. closed loop, continuous unsaturated amplifier, xr: 6 -> 6.75 mm at t = 0
xr = 6.75e-3; ctl = lambda s: K * (s[0] - xr) + Kv * s[1] + Ki * (I0 * xr / X0 - s[2]) + E0 * xr / X0
for m in ("DOP853", "Radau"):
    for r in run([X0, 0.0, I0], [0.02, 0.05, 0.1, 0.2, 0.5], ctl, 0.0, m):
        print("closed", m, *(repr(float(q)) for q in r))
    pk = lambda t, s, *_: s[1]; pk.direction = -1  # v: + -> -, the gap's maximum
    sol = solve_ivp(eq3, (0, 0.5), [X0, 0.0, I0], method=m, rtol=1e-12, atol=[1e-17, 1e-15, 1e-15], args=(ctl, 0.0), events=pk)
    print("peak", m, "t", repr(float(sol.t_events[0][0])), "x", repr(float(sol.y_events[0][0][0])))
# 3. linear closed loop (19), normalised time, step via signal.step on a fine grid
T = np.linspace(0, 40, 400001)
for name, sys in (("tf", signal.lti([wn**3], np.polymul([1, wn], [1, wn, wn**2]))),
                  ("ss", signal.StateSpace([[0, 2 * H, 0], [2, 0, -2], [K0 / a, (Kv0 + 2 * H) / a, -(1 + Ki0) / a]],
                                           [[0], [0], [(Ki0 + 1 - K0) / a]], [[1, 0, 0]], [[0]]))):
    t, y = signal.step(sys, T=T)
    out = np.nonzero(np.abs(y - y[-1]) > 0.02)[0][-1]  # last sample outside the 2 % band
    print("linear", name, "final", repr(float(y[-1])), "overshoot", repr(float(y.max() / y[-1] - 1)),
          "t_peak", repr(float(t[y.argmax()])), "settle_last_out", repr(float(t[out])), "settle*wn", repr(float(t[out] * wn)))
    print("linear", name, "y(t)", *(f"{t[k]:g}:{float(y[k])!r}" for k in (10000, 20000, 43190, 60000, 100000)))

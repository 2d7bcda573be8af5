"""Reference values for maglev/tests/bearing.rs (rig 3, the magnetic bearing
of seed 002): the 12-state linear model built independently of the Rust
code, its responses, and the test controller of the closed-loop tests.

What it computes, in the order it prints:

1. The linear model by the thesis's appendix-A route, eq. (A.25)-(A.27)
   (alpha = 0, lm = 0), in the rotor coordinates (ys, zs, theta, psi), then
   permuted into the thesis's state order xv = [g_l1 g_r1 gd_l1 gd_r1 i_l1
   i_r1], xh likewise (Table 3.1 with Jy = 2.326e-1 corrected). The Rust
   model is derived differently (directly in gap coordinates). Prints Av,
   Ah (rows of gd_l1 and gd_l3: `linear_model_equals_the_appendix_a_route`),
   the input gain 1/L, the gyroscopic block Ap = C1 A2 C1^-1 / p
   (2.897678417e-2; Table 3.2 prints 3.034e-2) and the eigenvalues at 0,
   10000 and 20000 rpm (`open_loop_poles_at_10000_rpm_match_table_4_1`,
   `open_loop_poles_at_rest_and_at_20000_rpm`).
2. The open-loop linear response y(5 ms), y(10 ms) at 10000 rpm from
   g_l1 = 0.2 um, g_r3 = -0.1 um with constant u = [20, -10, 5, 10] mV, by
   scipy.linalg.expm of the augmented [[A, B], [0, 0]]
   (`small_open_loop_response_follows_the_linear_model`).
3. The test controller (not the thesis's): per axis k ((1 + s/z)/(1 + s/p))^2,
   vertical k = 8e4 V/m, z = 180, p = 2500 rad/s; horizontal 2e4, 90, 2500;
   two first-order sections (states in metres), checked against the transfer
   function, discretised by scipy cont2discrete(..., 2e-4, 'bilinear')
   (`lead_controller` in the test).
4. The linear discrete closed loop (ZOH plant, that controller, positive
   feedback u = K y) under a 100 N downward step at the left end from t = 0,
   at 10000 and 20000 rpm, with the command applied at once ("immediate") or
   one period later ("delay"): g_l1 and g_l3 at periods 25, 50, 100, 200,
   1499 (`linear_closed_loop_reproduces_numpy`), the peaks of |g|, |u| and
   |i| and the final gaps (the comments of
   `the_thesis_100_n_step_is_held_by_the_test_controller`: linear peak
   118 um, 126 um with the delay; horizontal 8.4 um at 10000 rpm, 16.3 um at
   20000 rpm; static deflection 35.61 um).

Run from anywhere: python3 oracles/bearing/bearing_ref.py
Dependencies: pip install numpy scipy control slycot (this script needs
numpy and scipy only). The test's numbers were computed with numpy 2.4,
scipy 1.17.
"""
import numpy as np
import scipy.linalg as sl
import scipy.signal as sig

np.set_printoptions(precision=10, linewidth=200)

# ---------------------------------------------------------------------------
# 1. The model, appendix-A route.
m = 13.9; Jx = 1.348e-2; Jy = 2.326e-1; ll = 0.13; lr = 0.13; W = 0.55e-3; R = 10.7; L = 0.285
F = dict(l1=90.9, r1=90.9, l2=22.0, r2=22.0, l3=22.0, r3=22.0, l4=22.0, r4=22.0)
Icur = dict(l1=0.63, r1=0.63, l2=0.31, r2=0.31, l3=0.31, r3=0.31, l4=0.31, r4=0.31)


def model(p):
    A1 = np.zeros((4, 4))  # alpha = 0, lm = 0
    A2 = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, -p * Jx / Jy], [0, 0, p * Jx / Jy, 0]])
    B1 = np.array([[0, 0, 1 / m, 1 / m], [-1 / m, -1 / m, 0, 0], [ll / Jy, -lr / Jy, 0, 0], [0, 0, ll / Jy, -lr / Jy]])
    C1 = np.array([[0, 1, -ll, 0], [0, 1, lr, 0], [-1, 0, 0, -ll], [-1, 0, 0, lr]])
    C2 = -2 / W * np.diag([F['l1'] + F['l2'], F['r1'] + F['r2'], F['l3'] + F['l4'], F['r3'] + F['r4']])
    C3 = 2 * np.diag([F['l1'] / Icur['l1'] + F['l2'] / Icur['l2'], F['r1'] / Icur['r1'] + F['r2'] / Icur['r2'],
                      F['l3'] / Icur['l3'] + F['l4'] / Icur['l4'], F['r3'] / Icur['r3'] + F['r4'] / Icur['r4']])
    Ci = np.linalg.inv(C1)
    Z = np.zeros((4, 4)); E = np.eye(4)
    A = np.block([[Z, E, Z], [C1 @ (A1 + B1 @ C2 @ C1) @ Ci, C1 @ A2 @ Ci, C1 @ B1 @ C3], [Z, Z, -(R / L) * E]])
    # note: (A.27) prints C1 B1 C3 C1^-1 for the current block; the current vector i is
    # not transformed (i is already per magnet), so C1 B1 C3 is used (checked against Table 3.2).
    B = np.vstack([Z, Z, E / L])
    C = np.hstack([E, Z, Z])
    # reorder (A.27) state [g(4), gdot(4), i(4)] into thesis order xv=[g_l1 g_r1 gd_l1 gd_r1 i_l1 i_r1], xh likewise
    perm = [0, 1, 4, 5, 8, 9, 2, 3, 6, 7, 10, 11]
    A = A[np.ix_(perm, perm)]; B = B[perm, :]; C = C[:, perm]
    return A, B, C


print("# 1. model (appendix-A route)")
A0, B, C = model(0.0)
print("Av=\n", A0[:6, :6]); print("Ah=\n", A0[6:, 6:]); print("B col", B[4, 0])
A1_, _, _ = model(1.0)
print("Ap (upper-right block at p=1)=\n", A1_[:6, 6:] - A0[:6, 6:])
print("lower-left at p=1 =\n", A1_[6:, :6])
for rpm, p in [(0, 0.0), (10000, 1047.2), (20000, 2094.4)]:
    A, _, _ = model(p)
    ev = np.linalg.eigvals(A)
    print(rpm, p, np.sort_complex(ev))
# Table 3.2 prints the gyroscopic entries as 3.034e-2; from Table 3.1 they are
# Jx ll / (Jy (ll + lr)).
print("Ap entry from Table 3.1", repr(Jx * ll / (Jy * (ll + lr))), "printed 3.034e-2")

# ---------------------------------------------------------------------------
# 2. Open-loop linear response, x0 and constant u, by expm of the augmented matrix.
np.set_printoptions(precision=17, linewidth=160)
print("# 2. open-loop response")
P = 10000 * np.pi / 30
A, B, C = model(P)
x0 = np.zeros(12); x0[0] = 2e-7; x0[7] = -1e-7
u = np.array([0.02, -0.01, 0.005, 0.01])
for t in [0.005, 0.01]:
    M = sl.expm(np.block([[A, B], [np.zeros((4, 16))]]) * t)
    y = C @ (M[:12, :12] @ x0 + M[:12, 12:] @ u)
    print("open loop y(%g)=" % t, repr(y))

# ---------------------------------------------------------------------------
# 3. The lead^2 test controller.
print("# 3. test controller")
h = 2e-4


def lead2(k, z, p):
    # k * ((1+s/z)/(1+s/p))^2 as two first-order sections in series; states in metres
    r = p / z
    A_ = np.array([[-p, 0], [(1 - r) * p, -p]]); B_ = np.array([[p], [r * p]])
    C_ = np.array([[k * (1 - r) * r, k * (1 - r)]]); D_ = np.array([[k * r * r]])
    return A_, B_, C_, D_


# check the realisation against the transfer function
for (k, z, p) in [(8e4, 180, 2500), (2e4, 90, 2500)]:
    A_, B_, C_, D_ = lead2(k, z, p); s = 1j * 300
    print("realisation error at 300 rad/s", (k, z, p),
          abs((C_ @ np.linalg.solve(s * np.eye(2) - A_, B_) + D_)[0, 0] - k * ((1 + s / z) / (1 + s / p)) ** 2))
out = {}
for name, (k, z, p) in [("v", (8e4, 180, 2500)), ("h", (2e4, 90, 2500))]:
    Ad, Bd, Cd, Dd, _ = sig.cont2discrete(lead2(k, z, p), h, method='bilinear')
    out[name] = (Ad, Bd, Cd, Dd)
    print(name, "Ad", repr(Ad), "Bd", repr(Bd.ravel()), "Cd", repr(Cd.ravel()), "Dd", repr(Dd[0, 0]))
Ad = sl.block_diag(out['v'][0], out['v'][0], out['h'][0], out['h'][0])
Bd = sl.block_diag(out['v'][1], out['v'][1], out['h'][1], out['h'][1])
Cd = sl.block_diag(out['v'][2], out['v'][2], out['h'][2], out['h'][2])
Dd = sl.block_diag(out['v'][3], out['v'][3], out['h'][3], out['h'][3])

# ---------------------------------------------------------------------------
# 4. The linear discrete closed loop under 100 N at the left end.
print("# 4. closed loop, 100 N at the left end from t = 0")
Gll = 1 / m + ll ** 2 / Jy; Glr = 1 / m - ll * lr / Jy   # 1 N downward at the left end
for spin in [P, 2 * P]:
    A, B, C = model(spin); n = 12
    E = np.zeros((n, 1)); E[2, 0] = Gll; E[3, 0] = Glr
    M = sl.expm(np.block([[A, B, E], [np.zeros((5, 17))]]) * h)
    Phi = M[:n, :n]; Gam = M[:n, n:n + 4]; Gd = M[:n, n + 4:]
    for timing in ["immediate", "delay"]:
        x = np.zeros(n); xc = np.zeros(8); up = np.zeros(4); Fd = 100.0
        Y = []; U = []; I = []
        for kk in range(1500):
            y = C @ x; uu = Cd @ xc + Dd @ y; ua = uu if timing == "immediate" else up
            Y.append(y.copy()); U.append(ua.copy()); I.append(x[[4, 5, 10, 11]].copy())
            x = Phi @ x + Gam @ ua + Gd[:, 0] * Fd; xc = Ad @ xc + Bd @ y; up = uu
        Y = np.array(Y); U = np.array(U); I = np.array(I)
        print(spin, timing, "samples k=25,50,100,200,1499 g_l1", repr(Y[[25, 50, 100, 200, 1499], 0]),
              "g_l3", repr(Y[[25, 50, 100, 200, 1499], 2]), "peak", repr(np.abs(Y).max(axis=0)))
        print("   peak g_l1 %.6e at k=%d" % (Y[:, 0].max(), Y[:, 0].argmax()), "final g", repr(Y[-1]),
              "peak |u|", np.abs(U).max(axis=0), "peak |i|", np.abs(I).max(axis=0))

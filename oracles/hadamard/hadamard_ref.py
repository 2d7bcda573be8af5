"""Independent reference for issue 7: Hadamard-weighted H-infinity-Frobenius
loop shaping of the bearing (rig 3, thesis seed 002, sec. 2.3.1, 4.1-4.2,
app. C), for maglev/tests/hadamard.rs.

numpy/scipy only (LAPACK) plus python-control for the lead-lag
realisations: the plant of ../lti/bearing_model.py (Table 3.1, Jy
corrected), shaped as appendix B at 10000 rpm; the Kronecker plant G-bar
(288 states) built independently of the Rust code; the full-information
Riccati equation (2.22) by scipy.linalg.solve_continuous_are (indefinite R,
cross term); the central q, K_h = F_l(J, vec^-1 q) (1176 states) formed in
full; Lyapunov by scipy.linalg.solve_continuous_lyapunov, Hankel singular
values by the square-root method; H-infinity norms (the margin (2.28)) by a
400-point frequency grid refined by golden section. gamma = 1.01 gamma_opt
wherever the test compares.

Run from anywhere: python3 oracles/hadamard/hadamard_ref.py MODE [ARGS]
Dependencies: pip install numpy scipy control slycot (the test's numbers:
numpy 2.4, scipy 1.17). Each mode solves Riccati equations of order 288 and
Lyapunov equations of order up to 1176: minutes, not seconds.

Modes (the test constants they produced are named):

  gbar-check            G-bar's order and stability, W o vec(T11) reproduced
                        by G-bar (with u = 0) at 0.3, 30, 3000 rad/s for
                        alpha = 0, 10, 100; ||D11-bar||^2; the Hankel values
                        of G-bar (alpha = 0); gamma_min and eps_max of the
                        coupled LSDP problem.
  bisect [ALPHAS [FACS]] [--rtol R] [--kh]
                        gamma_opt by bisection on feasibility (X >= 0,
                        stabilising, residual < 1e-6; a failing scipy solve
                        counts as infeasible), then at each factor of
                        gamma_opt: the Riccati residual, q's stability, the
                        margin (2.28) of the affine closed loop
                        T11 + T12 Q T21, its weighted Frobenius norm and q's
                        Hankel values; --kh also forms K_h and takes the
                        margin of its four-block loop. Defaults: alpha 0,
                        factors 1.0001,1.001,1.01,1.05, rtol 1e-4.
  secant [ALPHAS [FACS]] [--probe-below]
                        gamma_opt by a secant on the escaping eigenvalue of
                        X (rtol 1e-7), then at each factor: the full-order
                        margin (affine), K_h (1176 states), its Hankel values
                        1-30, the reduced (24-state) K_h's margin and the
                        error bound 2 sum sigma_25... Defaults: alpha 0,
                        factors 1.01,1.02,1.05. --probe-below solves just
                        below gamma_opt (0.999, 0.99). Crashes for alpha =
                        10, 100 (the secant steps below gamma_opt into a
                        gamma where scipy refuses the Hamiltonian: "The
                        associated Hamiltonian pencil has eigenvalues too
                        close to the imaginary axis"); use bisect or bracket
                        there.
  sqrt-hsv              alpha = 0 at gamma = 1.01 x 11.122360761450306: q's
                        Hankel values (square-root method), K_h from q
                        reduced to 12, 20, 40 states (stability, Hankel
                        values), and the full 1176-state K_h's Hankel values.
  bracket ALPHA GAMMA_LOWER GAMMA_OPT [ALPHA GAMMA_LOWER GAMMA_OPT ...]
                        checks a bracket of the Rust design (HadamardDesign
                        gamma_lower, gamma_opt): feasible at gamma_opt, not
                        at gamma_lower (a failing scipy solve counts as
                        infeasible), and the full-order margin (affine) at
                        1.01 gamma_opt.
  consistency           alpha = 0, 1.01 x 11.122360761450306: K_h's
                        stability, and its four-block closed loop with Ps
                        against the affine closed loop at 1, 100, 3000 rad/s
                        (relative difference).

Recorded output (the runs whose numbers the test carries):

  secant 0 1.01,1.02,1.05:
    secant gamma 9.210154485080466, 11.426781121768618, 11.131066172675409,
    11.122326910557389, 11.122360764982524, 11.122360761450306
    -> gamma_opt 11.122360761450306 after 8 Riccati equations
    (hadamard.rs: gamma_opt 11.122360761).
    fac 1.01: residual 5.712093071930638e-11, margin full (affine) 0.14162337092851957
      (hadamard.rs: 0.14162337), q of order 288, K_h of order 1176, K_h
      abscissa -55.30857056354715; K_h HSV 1-12: 3.363072 3.29819 3.180681 3.110066
      1.749631 1.717925 1.596131 1.560794 0.269996 0.263723 0.161583
      0.154707; HSV 13-30: 9.571014e-02 9.379952e-02 5.501482e-02
      5.184588e-02 1.523074e-02 1.099470e-02 1.064772e-02 7.657986e-03
      6.381495e-03 4.796877e-03 3.790635e-03 3.537379e-03 4.378344e-04
      1.292403e-04 2.324446e-05 1.974426e-05 1.444847e-05 9.923511e-06
      (hadamard.rs PY_HSV_ALPHA0_9_18, sigma 13-18); reduced margin
      0.14162371973171264, bound 0.001551603778741801.
    fac 1.02: residual 4.8788864588986624e-11, margin full 0.1406662566637246, K_h
      abscissa -55.310406461606775; HSV 1-12: 3.268652 3.206061 3.134086 3.064383
      1.717038 1.686208 1.581741 1.546741 0.21832 0.213635 0.160929
      0.15381; HSV 13-30: 7.666699e-02 7.553350e-02 5.477186e-02
      5.157258e-02 1.498200e-02 7.599243e-03 7.011443e-03 6.895639e-03
      6.038900e-03 4.843726e-03 2.417126e-03 2.239901e-03 4.062492e-04
      1.225482e-04 2.048102e-05 1.150444e-05 1.023728e-05 8.138225e-06;
      reduced margin 0.14066622482276026, bound 0.0013480832054026596.
    fac 1.05: residual 8.26755044293412e-12, margin full 0.13788382117032857, K_h
      abscissa -55.31320990045427; HSV 1-12: 3.066247 3.017919 3.008004 2.950547
      1.646704 1.617536 1.544018 1.509973 0.158957 0.15192 0.128563
      0.126569; HSV 13-30: 5.405477e-02 5.073154e-02 4.419797e-02
      4.416247e-02 1.409685e-02 7.334589e-03 6.226741e-03 4.933439e-03
      2.737070e-03 2.630436e-03 1.010304e-03 9.001103e-04 3.336633e-04
      1.114387e-04 1.936330e-05 9.388643e-06 7.222088e-06 7.222088e-06;
      reduced margin 0.1378831627762783, bound 0.0010789163002043482.
  secant 10,100 ...: crashed in the secant (LinAlgError above).
  bisect 10,100 1.01 --rtol 1e-6 (2.5 min here; gamma_opt independent of
  the Rust bracket):
    alpha 10: gamma_opt 11.31075632572174, margin (affine, 1.01 gamma_opt)
      0.13919472748917444 at 1457.3 rad/s
    alpha 100: gamma_opt 11.394958019256592, margin 0.1339216250432369 at
      476.66 rad/s
  sqrt-hsv:
    q hsv (square-root) 5.406596e+00 1.389975e+00 8.923872e-02 1.245735e-02
      4.068620e-03 4.856614e-04 3.275285e-04 9.786353e-05 3.200309e-05
      1.512240e-05 1.605982e-06 4.641206e-07 8.480277e-08 8.675624e-09
      8.588853e-09 3.178423e-09
    q reduced to 12: K_h abscissa -54.14179983513786, HSV 3.363072 3.29819
      3.180682 3.110066 1.749631 1.717925 1.596131 1.560794 0.269997
      0.263723 0.161584 0.154707
    q reduced to 20: K_h abscissa -54.460596370654144, HSV as for 12
    q reduced to 40: K_h abscissa +2934.8518692122225 (unstable), HSV
      3.363072 3.29819 3.180682 3.110066 1.749631 1.717925 1.596131
      1.560794 0.269998 0.263723 0.161584 0.154707
    full K_h HSV 3.363071 3.29819 3.180732 3.110107 1.749632 1.717925
      1.596148 1.560804 0.270072 0.263806 0.161841 0.154906
      (hadamard.rs PY_HSV_ALPHA0, and sigma 9-12 of PY_HSV_ALPHA0_9_18).
  bracket 10 ... 100 ... (the Rust brackets of that run; the arguments were
  not recorded):
    alpha 10: feasible at gamma_opt True, at gamma_lower False, residual
      4.913610707116956e-11, margin full (affine, 1.01 gamma_opt)
      0.1391406737319178 at 1418.0755263605497 rad/s
    alpha 100: feasible at gamma_opt True, at gamma_lower False, residual
      6.837247895289068e-13, margin full (affine, 1.01 gamma_opt)
      0.13388624930050563 at 476.75585160890074 rad/s
"""
import sys, time
from pathlib import Path
import numpy as np, scipy.linalg as sl
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "lti"))
from bearing_model import plant, lead
import control as ct

np.set_printoptions(linewidth=200, precision=6)
P_RPM = 10000.0

def tf_ss(tf):
    s = ct.tf2ss(tf); return s.A, s.B, s.C, s.D

def series(G1, G2):  # G2*G1
    A1,B1,C1,D1 = G1; A2,B2,C2,D2 = G2
    A = np.block([[A1, np.zeros((A1.shape[0], A2.shape[0]))], [B2 @ C1, A2]])
    return A, np.vstack([B1, B2 @ D1]), np.hstack([D2 @ C1, C2]), D2 @ D1

def diag_ss(bl):
    return tuple(sl.block_diag(*[b[i] for b in bl]) for i in range(4))

c1 = lead(1800, [12, 30, 50], [0.01, 700, 1200]); c2 = lead(1200, [10, 17, 40], [0.01, 700, 1200])
def cpre():
    return diag_ss([tf_ss(c1)] * 2 + [tf_ss(c2)] * 2)

def shaped(rpm):
    P = plant(rpm * np.pi / 30)
    post = (np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((4, 0)), 1e4 * np.eye(4))
    return series(series(cpre(), P), post), P

def hinf_grid(evalf, w=None):
    if w is None: w = np.logspace(-4, 6, 3000)
    vals = np.array([evalf(x) for x in w]); i = int(np.argmax(vals))
    lo, hi = np.log(w[max(i - 1, 0)]), np.log(w[min(i + 1, len(w) - 1)])
    g = (np.sqrt(5) - 1) / 2
    x1 = hi - g * (hi - lo); x2 = lo + g * (hi - lo); f1 = evalf(np.exp(x1)); f2 = evalf(np.exp(x2))
    for _ in range(80):
        if f1 < f2: lo, x1, f1 = x1, x2, f2; x2 = lo + g * (hi - lo); f2 = evalf(np.exp(x2))
        else: hi, x2, f2 = x2, x1, f1; x1 = hi - g * (hi - lo); f1 = evalf(np.exp(x1))
    return max(f1, f2, vals[i]), np.exp(0.5 * (x1 + x2))

def fr(sys_, w):
    A, B, C, D = sys_
    return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D

def weight(alpha):
    W = np.ones((8, 8))
    for i in range(4):
        for j in range(4):
            if (i < 2) != (j < 2): W[4 + i, 4 + j] += alpha
    return W

def vec(M): return M.reshape(-1, order="F")

def setup(Ps):
    A, B, C, D = Ps; n = A.shape[0]
    B1 = np.hstack([np.zeros((n, 4)), B]); B2 = B
    C1 = np.vstack([np.zeros((4, n)), C]); C2 = C
    D11 = np.zeros((8, 8)); D11[4:, :4] = np.eye(4)
    D12 = np.vstack([np.eye(4), np.zeros((4, 4))]); D21 = np.hstack([np.eye(4), np.zeros((4, 4))])
    # F0, H0 from the normalised-coprime-factor Riccati equations (LQ)
    X = sl.solve_continuous_are(A, B, C.T @ C, np.eye(4))
    Z = sl.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(4))
    F0 = -B.T @ X; H0 = -Z @ C.T
    gmin = np.sqrt(1 + max(np.linalg.eigvals(X @ Z).real))
    return dict(A=A, B1=B1, B2=B2, C1=C1, C2=C2, D11=D11, D12=D12, D21=D21, F0=F0, H0=H0, n=n, gmin=gmin)

def gbar(g, W):
    A, B1, B2, C1, C2, D11, D12, D21, F0, H0 = (g[k] for k in "A B1 B2 C1 C2 D11 D12 D21 F0 H0".split())
    p1, m1 = D11.shape; p2 = C2.shape[0]; m2 = B2.shape[1]
    Wb = np.diag(vec(W))
    Ab = np.block([[np.kron((A + H0 @ C2).T, np.eye(p1)), np.kron(C2.T, C1 + D12 @ F0)],
                   [np.zeros((p2 * A.shape[0], p1 * A.shape[0])), np.kron(np.eye(p2), A + B2 @ F0)]])
    Bb1 = np.concatenate([vec(C1), vec(-H0)])[:, None]
    Bb2 = np.vstack([np.kron(C2.T, D12), np.kron(np.eye(p2), B2)])
    Cb1 = Wb @ np.hstack([np.kron((B1 + H0 @ D21).T, np.eye(p1)), np.kron(D21.T, C1 + D12 @ F0)])
    Db11 = Wb @ vec(D11)[:, None]; Db12 = Wb @ np.kron(D21.T, D12)
    return Ab, Bb1, Bb2, Cb1, Db11, Db12

def t11(g):
    A, B1, B2, C1, C2, D11, D12, D21, F0, H0 = (g[k] for k in "A B1 B2 C1 C2 D11 D12 D21 F0 H0".split())
    n = A.shape[0]
    Acl = np.block([[A + B2 @ F0, -B2 @ F0], [np.zeros((n, n)), A + H0 @ C2]])
    return Acl, np.vstack([B1, B1 + H0 @ D21]), np.hstack([C1 + D12 @ F0, -D12 @ F0]), D11

def fi_riccati(Gb, gamma):
    Ab, Bb1, Bb2, Cb1, Db11, Db12 = Gb
    Bb = np.hstack([Bb1, Bb2]); Db = np.hstack([Db11, Db12])
    R = Db.T @ Db; R[0, 0] -= gamma ** 2
    X = sl.solve_continuous_are(Ab, Bb, Cb1.T @ Cb1, R, s=Cb1.T @ Db)
    F = -np.linalg.solve(R, Bb.T @ X + Db.T @ Cb1)
    res = Ab.T @ X + X @ Ab + Cb1.T @ Cb1 - (X @ Bb + Cb1.T @ Db) @ np.linalg.solve(R, Bb.T @ X + Db.T @ Cb1)
    return X, F, R, np.linalg.norm(res) / np.linalg.norm(X @ Ab)

def fi_ok(Gb, gamma):
    try:
        X, F, R, res = fi_riccati(Gb, gamma)
    except Exception:
        return False
    ev = np.linalg.eigvalsh(0.5 * (X + X.T))
    Ab, Bb1, Bb2 = Gb[:3]
    acl = np.linalg.eigvals(Ab + np.hstack([Bb1, Bb2]) @ F).real.max()
    return ev.min() > -1e-8 * max(1, ev.max()) and acl < 0 and res < 1e-6

def central_q(Gb, gamma):
    Ab, Bb1, Bb2, Cb1, Db11, Db12 = Gb
    X, F, R, res = fi_riccati(Gb, gamma)
    F1 = F[:1]; F2 = F[1:]
    R22 = R[1:, 1:]; R21 = R[1:, :1]
    L = -np.linalg.solve(R22, R21)
    Ft = F2 - L @ F1
    q = (Ab + Bb2 @ Ft, Bb1 + Bb2 @ L, Ft, L)
    return q, X, res

def vec_inv_q(q, m2=4, p2=4):
    Aq, Bq, Cq, Dq = q; r = Aq.shape[0]
    AQ = np.kron(np.eye(p2), Aq); BQ = np.kron(np.eye(p2), Bq)
    CQ = np.hstack([Cq[j * m2:(j + 1) * m2, :] for j in range(p2)])
    DQ = Dq.reshape(m2, p2, order="F")
    return AQ, BQ, CQ, DQ

def lft_J(g, Q):
    A, B2, C2, F0, H0 = (g[k] for k in "A B2 C2 F0 H0".split())
    AQ, BQ, CQ, DQ = Q; n = A.shape[0]
    # J: xJ' = AJ xJ - H0 y + B2 r ; u = F0 xJ + r ; e = -C2 xJ + y ; r = Q e  (DQ not assumed zero)
    AJ = A + B2 @ F0 + H0 @ C2
    Ak = np.block([[AJ - B2 @ DQ @ C2, B2 @ CQ], [-BQ @ C2, AQ]])
    Bk = np.vstack([-H0 + B2 @ DQ, BQ])
    Ck = np.hstack([F0 - DQ @ C2, CQ]); Dk = DQ
    return Ak, Bk, Ck, Dk

def four_block(Ps, K):
    # [I;K](I-PK)^-1[I P], positive feedback, inputs [w1 (meas), w2 (plant in)] outputs [e; K e]... here ordered as thesis F_l(G,K): [u; y]
    A, B, C, D = Ps; Ak, Bk, Ck, Dk = K
    n, nk = A.shape[0], Ak.shape[0]
    # y = C x + d1 (D=0), u = Ck xk + Dk y, x' = A x + B (d2 + u), xk' = Ak xk + Bk y
    Acl = np.block([[A + B @ Dk @ C, B @ Ck], [Bk @ C, Ak]])
    Bcl = np.block([[B @ Dk, B], [Bk, np.zeros((nk, 4))]])
    Ccl = np.block([[Dk @ C, Ck], [C, np.zeros((4, nk))]])
    Dcl = np.block([[Dk, np.zeros((4, 4))], [np.eye(4), np.zeros((4, 4))]])
    return Acl, Bcl, Ccl, Dcl

def hsv(sys_):
    A, B, C, D = sys_
    P = sl.solve_continuous_lyapunov(A, -B @ B.T); Q = sl.solve_continuous_lyapunov(A.T, -C.T @ C)
    return np.sort(np.sqrt(np.abs(np.linalg.eigvals(P @ Q))))[::-1], P, Q

def bt(sys_, k):
    A, B, C, D = sys_
    s, P, Q = hsv(sys_)
    def fac(M):
        e, V = np.linalg.eigh(0.5 * (M + M.T)); return V * np.sqrt(np.maximum(e, 0))
    Lc, Lo = fac(P), fac(Q)
    U, S, Vt = np.linalg.svd(Lo.T @ Lc)
    Tl = (U[:, :k] / np.sqrt(S[:k])).T @ Lo.T; Tr = Lc @ Vt[:k].T / np.sqrt(S[:k])
    return (Tl @ A @ Tr, Tl @ B, C @ Tr, D), S

def affine_cl(g, Gb_w, alpha, gamma):
    """closed loop T = T11 + T12 Q T21 as a 64x1 vector system (unweighted)."""
    q, X, res = central_q(Gb_w, gamma)
    Gu = gbar(g, np.ones((8, 8)))
    Ab, Bb1, Bb2, Cb1, Db11, Db12 = Gu
    Aq, Bq, Ft, L = q
    Acl = Ab + Bb2 @ Ft; Bcl = Bb1 + Bb2 @ L; Ccl = Cb1 + Db12 @ Ft; Dcl = Db11 + Db12 @ L
    return (Acl, Bcl, Ccl, Dcl), q, X, res

def mat_fr(vsys, w, W=None):
    A, B, C, D = vsys
    v = (C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D)[:, 0]
    T = v.reshape(8, 8, order="F")
    return T if W is None else W * T

def gamma_opt(Gb, lo=2.0, hi=100.0, rtol=1e-5):
    while not fi_ok(Gb, hi): hi *= 2
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if fi_ok(Gb, mid): hi = mid
        else: lo = mid
    return hi

# ---------------------------------------------------------------------------
# Modes (see the module docstring).

GAMMA_OPT_ALPHA0 = 11.122360761450306   # `secant 0` (recorded above)


def margin_affine(cl):
    """Margin (2.28) of the affine closed loop T11 + T12 Q T21."""
    nrm, wpk = hinf_grid(lambda w: np.linalg.svd(mat_fr(cl, w), compute_uv=False)[0], np.logspace(-3, 5, 400))
    return 1 / nrm, wpk


def margin_K(Ps, K):
    """Margin of the four-block loop [I; K](I - Ps K)^-1 [I Ps] of a formed controller."""
    cl = four_block(Ps, K)
    assert np.linalg.eigvals(cl[0]).real.max() < 0
    nrm, wpk = hinf_grid(lambda w: np.linalg.svd(fr(cl, w), compute_uv=False)[0], np.logspace(-3, 5, 400))
    return 1 / nrm


def sqrt_hsv(sys_):
    """Hankel singular values by the square-root method."""
    A, B, C, D = sys_
    P_ = sl.solve_continuous_lyapunov(A, -B @ B.T); Q_ = sl.solve_continuous_lyapunov(A.T, -C.T @ C)
    def fac(M):
        e, V = np.linalg.eigh(0.5 * (M + M.T)); return V * np.sqrt(np.maximum(e, 0))
    return np.linalg.svd(fac(Q_).T @ fac(P_), compute_uv=False)


def mode_gbar_check(Ps, g):
    print("n", g["n"], "gmin LSDP coupled", g["gmin"], "epsmax", 1 / g["gmin"], flush=True)
    D11b = gbar(g, weight(0.0))[4]
    print("||D11bar||^2", (D11b.T @ D11b).item(), flush=True)
    T11 = t11(g)
    for alpha in [0.0, 10.0, 100.0]:
        W = weight(alpha); Gb = gbar(g, W)
        print("alpha", alpha, "Gbar states", Gb[0].shape, "stable", np.linalg.eigvals(Gb[0]).real.max(), flush=True)
        for w in [0.3, 30.0, 3000.0]:
            v1 = vec(W * fr(T11, w)); v2 = fr((Gb[0], Gb[1], Gb[3], Gb[4]), w)[:, 0]
            print("  T11 check w", w, np.abs(v1 - v2).max() / np.abs(v1).max(), flush=True)
    Gb = gbar(g, weight(0.0))
    sG, _, _ = hsv((Gb[0], np.hstack([Gb[1], Gb[2]]), Gb[3], np.hstack([Gb[4], Gb[5]])))
    print("Gbar hsv (alpha 0)", sG[:5], sG[[50, 100, 150, 200, 250, 287]], "n>1e-10", np.sum(sG > 1e-10 * sG[0]),
          "n>1e-13", np.sum(sG > 1e-13 * sG[0]), flush=True)


def mode_bisect(Ps, g, alphas, facs, rtol, with_kh):
    for alpha in alphas:
        W = weight(alpha); Gb = gbar(g, W)
        t0 = time.time(); go = gamma_opt(Gb, rtol=rtol)
        print("alpha", alpha, "gamma_opt (bisection)", go, "time", time.time() - t0, flush=True)
        for fac in facs:
            cl, q, X, res = affine_cl(g, Gb, alpha, go * fac)
            print(" fac", fac, "res", res, "q stable", np.linalg.eigvals(q[0]).real.max(),
                  "Xmin eig", np.linalg.eigvalsh(0.5 * (X + X.T)).min(), flush=True)
            mf, wpk = margin_affine(cl)
            fro, wf = hinf_grid(lambda w: np.linalg.norm(mat_fr(cl, w, W)), np.logspace(-3, 5, 400))
            sq, _, _ = hsv(q)
            print("  margin (affine)", mf, "at", wpk, "weighted F norm", fro, "at", wf,
                  "q hsv", sq[:6], "n>1e-10", np.sum(sq > 1e-10 * sq[0]), flush=True)
            if with_kh:
                Kh = lft_J(g, vec_inv_q(q))
                print("  Kh order", Kh[0].shape[0], "Kh stable", np.linalg.eigvals(Kh[0]).real.max(),
                      "margin from K_h", margin_K(Ps, Kh), flush=True)


def f_of(Gb, gamma):
    """1 / the eigenvalue of X of largest modulus: it escapes through infinity at gamma_opt."""
    X, F, R, res = fi_riccati(Gb, gamma)
    ev = np.linalg.eigvalsh(0.5 * (X + X.T))
    k = np.argmax(np.abs(ev))
    return 1.0 / ev[k], res


def gamma_secant(Gb, g0=2.0, gstart=100.0, rtol=1e-7):
    mu = lambda gm: 1 / (gm ** 2 - g0 ** 2)
    gm_of = lambda m: np.sqrt(g0 ** 2 + 1 / m)
    m1 = mu(gstart); f1 = f_of(Gb, gstart)[0]
    m2 = 2 * m1; f2 = f_of(Gb, gm_of(m2))[0]; n = 2
    for _ in range(30):
        m3 = m2 - f2 * (m2 - m1) / (f2 - f1)
        if m3 <= 0: m3 = 0.5 * m2
        f3, res = f_of(Gb, gm_of(m3)); n += 1
        print("   secant gamma", gm_of(m3), "f", f3, flush=True)
        m1, f1, m2, f2 = m2, f2, m3, f3
        if abs(m2 - m1) < rtol * m2: break
    return gm_of(m2), n


def mode_secant(Ps, g, alphas, facs, probe_below):
    for alpha in alphas:
        W = weight(alpha); Gb = gbar(g, W)
        go, n = gamma_secant(Gb)
        print("alpha", alpha, "gamma_opt", go, "evals", n, flush=True)
        if probe_below:
            for fac in [0.999, 0.99]:
                try:
                    X, F, R, res = fi_riccati(Gb, go * fac)
                    ev = np.linalg.eigvalsh(0.5 * (X + X.T))
                    acl = np.linalg.eigvals(Gb[0] + np.hstack([Gb[1], Gb[2]]) @ F).real.max()
                    print("  below fac", fac, "X eig min/max", ev.min(), ev.max(), "acl", acl, "res", res, flush=True)
                except Exception as e:
                    print("  below fac", fac, "riccati fails", e, flush=True)
        for fac in facs:
            cl, q, X, res = affine_cl(g, Gb, alpha, go * fac)
            mf, wpk = margin_affine(cl)
            Kh = lft_J(g, vec_inv_q(q))
            print(" fac", fac, "res", res, "margin full (affine)", mf, "at", wpk, "q order", q[0].shape[0],
                  "Kh order", Kh[0].shape[0], "Kh stable", np.linalg.eigvals(Kh[0]).real.max(), flush=True)
            sk, _, _ = hsv(Kh)
            print("   K_h HSV", sk[:12], flush=True)
            print("   HSV 13-30", sk[12:30], flush=True)
            Kr, _ = bt(Kh, 24)
            print("   reduced margin", margin_K(Ps, Kr), "bound", 2 * sk[24:].sum(), flush=True)


def mode_sqrt_hsv(Ps, g):
    Gb = gbar(g, weight(0.0))
    cl, q, X, res = affine_cl(g, Gb, 0.0, GAMMA_OPT_ALPHA0 * 1.01)
    sq = sqrt_hsv(q); print("q hsv sqrt-method", sq[:16], flush=True)
    for r in [12, 20, 40]:
        qr, _ = bt(q, r)
        Kh = lft_J(g, vec_inv_q(qr))
        print(r, "Kh_m stable", np.linalg.eigvals(Kh[0]).real.max(), "hsv", sqrt_hsv(Kh)[:12], flush=True)
    Kh = lft_J(g, vec_inv_q(q))
    print("full sqrt hsv", sqrt_hsv(Kh)[:12], flush=True)


def mode_bracket(g, args):
    if not args or len(args) % 3:
        sys.exit("bracket: ALPHA GAMMA_LOWER GAMMA_OPT [ALPHA GAMMA_LOWER GAMMA_OPT ...]")
    for k in range(0, len(args), 3):
        alpha, glo, gopt = args[k:k + 3]
        Gb = gbar(g, weight(alpha))
        ok_hi, ok_lo = fi_ok(Gb, gopt), fi_ok(Gb, glo)
        cl, q, X, res = affine_cl(g, Gb, alpha, 1.01 * gopt)
        mf, wpk = margin_affine(cl)
        print("alpha", alpha, "feasible at gamma_opt", ok_hi, "feasible at gamma_lower", ok_lo,
              "residual", res, "margin full (affine, 1.01 gamma_opt)", mf, "at", wpk, flush=True)


def mode_consistency(Ps, g):
    Gb = gbar(g, weight(0.0))
    cl, q, X, res = affine_cl(g, Gb, 0.0, GAMMA_OPT_ALPHA0 * 1.01)
    Kh = lft_J(g, vec_inv_q(q))
    print("Kh abscissa", np.linalg.eigvals(Kh[0]).real.max(), flush=True)
    c4 = four_block(Ps, Kh)
    ev = np.linalg.eigvals(c4[0]); print("cl abscissa", ev.real.max(), flush=True)
    for w in [1.0, 100.0, 3000.0]:
        T1 = fr(c4, w); T2 = mat_fr(cl, w)
        print(w, np.abs(T1 - T2).max() / np.abs(T2).max(), flush=True)


def main(argv):
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__); return
    mode, rest = argv[0], argv[1:]
    flags = {a for a in rest if a.startswith("--")}
    pos = [a for a in rest if not a.startswith("--")]
    rtol = 1e-4
    if "--rtol" in flags:
        i = rest.index("--rtol"); rtol = float(rest[i + 1]); pos.remove(rest[i + 1]); flags.discard("--rtol")
    floats = lambda s: [float(x) for x in s.split(",")]
    Ps, P = shaped(P_RPM); g = setup(Ps)
    if mode == "gbar-check":
        mode_gbar_check(Ps, g)
    elif mode == "bisect":
        mode_bisect(Ps, g, floats(pos[0]) if pos else [0.0],
                    floats(pos[1]) if len(pos) > 1 else [1.0001, 1.001, 1.01, 1.05], rtol, "--kh" in flags)
    elif mode == "secant":
        mode_secant(Ps, g, floats(pos[0]) if pos else [0.0],
                    floats(pos[1]) if len(pos) > 1 else [1.01, 1.02, 1.05], "--probe-below" in flags)
    elif mode == "sqrt-hsv":
        mode_sqrt_hsv(Ps, g)
    elif mode == "bracket":
        mode_bracket(g, [float(a) for a in pos])
    elif mode == "consistency":
        mode_consistency(Ps, g)
    else:
        sys.exit(f"unknown mode {mode!r}; run without arguments for the list")


if __name__ == "__main__":
    main(sys.argv[1:])

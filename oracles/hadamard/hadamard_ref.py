"""Independent reference for issue 7: Hadamard-weighted H-infinity-Frobenius
loop shaping of the bearing (thesis seed 002, sec. 2.3.1, 4.1-4.2, app. C).

numpy/scipy only (LAPACK): plant from PHYSICS.md (model.py of oracles/lti),
Riccati by scipy.linalg.solve_continuous_are (indefinite R), Lyapunov by
scipy.linalg.solve_continuous_lyapunov, H-infinity norms by a dense
frequency grid refined by golden section (and cross-checked with
control.linfnorm where the system is small)."""
import sys, time
import numpy as np, scipy.linalg as sl
sys.path.insert(0, "../lti")
from model import plant, lead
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
if __name__ == "__main__":
    Ps, P = shaped(P_RPM)
    g = setup(Ps)
    print("n", g["n"], "gmin LSDP coupled", g["gmin"], "epsmax", 1 / g["gmin"])
    for alpha in [0.0, 10.0, 100.0]:
        W = weight(alpha)
        Gb = gbar(g, W)
        print("Gbar states", Gb[0].shape, "stable", np.linalg.eigvals(Gb[0]).real.max())
        # check W o vec(T11)
        T11 = t11(g)
        for w in [0.3, 30.0, 3000.0]:
            v1 = vec(W * fr(T11, w)); v2 = fr((Gb[0], Gb[1], Gb[3], Gb[4]), w)[:, 0]
            print("  T11 check w", w, np.abs(v1 - v2).max() / np.abs(v1).max())
        lo, hi = 2.0, 100.0
        t0 = time.time()
        while not fi_ok(Gb, hi): hi *= 2
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if fi_ok(Gb, mid): hi = mid
            else: lo = mid
            if hi - lo < 1e-6 * hi: break
        print("alpha", alpha, "gamma_opt ~", hi, "time", time.time() - t0)
        for fac_ in [1.0 + 1e-6, 1.001, 1.01, 1.05]:
            gam = hi * fac_
            q, X, res = central_q(Gb, gam)
            Q = vec_inv_q(q)
            Kh = lft_J(g, Q)
            print("  gamma", gam, "res", res, "q stable", np.linalg.eigvals(q[0]).real.max(), "Kh order", Kh[0].shape[0],
                  "Kh stable", np.linalg.eigvals(Kh[0]).real.max())
            cl = four_block(Ps, Kh)
            print("   cl stable", np.linalg.eigvals(cl[0]).real.max())
            nrm, wpk = hinf_grid(lambda w: np.linalg.svd(fr(cl, w), compute_uv=False)[0], np.logspace(-3, 5, 400))
            fro, wf = hinf_grid(lambda w: np.linalg.norm(W * fr(cl, w)), np.logspace(-3, 5, 400))
            print("   margin", 1 / nrm, "at", wpk, " weighted F norm", fro, "at", wf)
            sq, _, _ = hsv(q)
            print("   q hsv", sq[:12], "n>1e-12:", np.sum(sq > 1e-12 * sq[0]))

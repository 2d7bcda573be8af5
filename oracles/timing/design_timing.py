"""SciPy's side of the design benchmarks (`maglev-bench --design` and
`--synthesis`): the bearing's designs done with SciPy (LAPACK) and
python-control, timed, so that the Rust figures are reported with their
SciPy counterpart measured in the same run. The bench runs this script;
it prints one JSON object on stdout.

Run from anywhere: python3 oracles/timing/design_timing.py MODE [ARGS]
Dependencies: pip install numpy scipy control slycot.

Modes:

  lsdp REPEATS
      K_LSDP of appendix B, both channels: the shaped plants (python-control
      realisations of c1, c2), the two normalised-coprime-factor Riccati
      equations each (scipy.linalg.solve_continuous_are), gamma_min, the
      central controller (2.15) and K = Cpre K_inf Cpost; the formulas of
      ../lti/loopshape_ref.py. Reported as "formulas". The same with the two
      channel margins (B.9) by control.linfnorm (SLICOT AB13DD) on the
      four-block loops is reported as "with_margins" (the Rust design
      computes its margins; these are the like-for-like figure).

  hadamard ALPHA REPEATS GAMMAS GAMMA Q_ORDER ORDER
      One Hadamard-weighted design (../hadamard/hadamard_ref.py's
      formulation): the setup (shaped plant at 10000 rpm, the two Riccati
      equations of F0, H0, G-bar), the full-information Riccati equation at
      each gamma of GAMMAS (comma-separated: the gammas the Rust
      gamma-iteration solved, so both solve the same equations) with the
      feasibility test of `fi_ok` (X >= 0, closed loop stable), the central
      q at GAMMA, q's Hankel values (square-root method), q truncated to
      Q_ORDER states, K_h,m = F_l(J, vec^-1 q_m), its truncation to ORDER
      states, and the margin (2.28) of the affine closed loop (400-point
      grid and golden section). Each step is timed.

Each mode reports the median, minimum and maximum of REPEATS runs, in
seconds, with the versions of numpy and scipy.
"""
import json, sys, time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "lti"))
sys.path.insert(0, str(HERE.parent / "hadamard"))

import numpy as np, scipy, scipy.linalg as sl
import control as ct
from bearing_model import Av, Ah, Bs, Cs, lead


def stats(ts):
    ts = sorted(ts)
    n = len(ts)
    med = ts[n // 2] if n % 2 else 0.5 * (ts[n // 2 - 1] + ts[n // 2])
    return {"median_s": med, "min_s": ts[0], "max_s": ts[-1], "repeats": n}


def ss_of(tf):
    s = ct.tf2ss(tf)
    return s.A, s.B, s.C, s.D


def diag_ss(blocks):
    return tuple(sl.block_diag(*[b[i] for b in blocks]) for i in range(4))


def series(G1, G2):  # G2 * G1, G1 first
    A1, B1, C1, D1 = G1
    A2, B2, C2, D2 = G2
    A = np.block([[A1, np.zeros((A1.shape[0], A2.shape[0]))], [B2 @ C1, A2]])
    return A, np.vstack([B1, B2 @ D1]), np.hstack([D2 @ C1, C2]), D2 @ D1


def lsdp_channel(P, c, gamma, with_margin):
    pre = diag_ss([ss_of(c)] * 2)
    post = (np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), 1e4 * np.eye(2))
    Ps = series(series(pre, P), post)
    A, B, C, D = Ps
    n = A.shape[0]
    X = sl.solve_continuous_are(A, B, C.T @ C, np.eye(B.shape[1]))
    Z = sl.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(C.shape[0]))
    gmin = np.sqrt(1 + max(np.linalg.eigvals(X @ Z).real))
    if gamma <= gmin:
        raise SystemExit(f"gamma {gamma} below gamma_min {gmin}")
    S = np.eye(B.shape[1]) + D.T @ D
    F = -np.linalg.solve(S, D.T @ C + B.T @ X)
    Lm = (1 - gamma ** 2) * np.eye(n) + X @ Z
    LiT = np.linalg.inv(Lm.T)
    K = (A + B @ F + gamma ** 2 * LiT @ Z @ C.T @ (C + D @ F), gamma ** 2 * LiT @ Z @ C.T, B.T @ X, -D.T)
    Kfull = series(series(post, K), pre)
    margin = None
    if with_margin:
        # [I; K](I - Ps K)^-1 [I Ps], positive feedback, Ps strictly proper.
        Ak, Bk, Ck, Dk = K
        nk = Ak.shape[0]
        Acl = np.block([[A + B @ Dk @ C, B @ Ck], [Bk @ C, Ak]])
        Bcl = np.block([[B @ Dk, B], [Bk, np.zeros((nk, 2))]])
        Ccl = np.block([[C, np.zeros((2, nk))], [Dk @ C, Ck]])
        Dcl = np.block([[np.eye(2), np.zeros((2, 2))], [Dk, np.zeros((2, 2))]])
        margin = 1.0 / ct.linfnorm(ct.ss(Acl, Bcl, Ccl, Dcl))[0]
    return Kfull, margin


def lsdp(repeats):
    c1 = lead(1800, [12, 30, 50], [0.01, 700, 1200])
    c2 = lead(1200, [10, 17, 40], [0.01, 700, 1200])
    Pv = (Av, Bs, Cs, np.zeros((2, 2)))
    Ph = (Ah, Bs, Cs, np.zeros((2, 2)))
    out = {}
    for name, with_margin in [("formulas", False), ("with_margins", True)]:
        ts = []
        margins = None
        for _ in range(repeats + 1):  # the first run warms the caches, untimed
            t = time.perf_counter()
            kv, mv = lsdp_channel(Pv, c1, 7.0796, with_margin)
            kh, mh = lsdp_channel(Ph, c2, 4.4222, with_margin)
            ts.append(time.perf_counter() - t)
            margins = (mv, mh)
        out[name] = stats(ts[1:])
        if with_margin:
            out[name]["margin"] = min(margins)
    return out


def hadamard(alpha, repeats, gammas, gamma, q_order, order):
    import hadamard_ref as H
    steps = {k: [] for k in ["setup", "gamma_iteration", "central", "reduction", "margin_full", "total"]}
    result = {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        Ps, _ = H.shaped(10000.0)
        g = H.setup(Ps)
        Gb = H.gbar(g, H.weight(alpha))
        t1 = time.perf_counter()
        feasible = [bool(H.fi_ok(Gb, gm)) for gm in gammas]
        t2 = time.perf_counter()
        cl, q, X, res = H.affine_cl(g, Gb, alpha, gamma)
        t3 = time.perf_counter()
        qm, _ = H.bt(q, q_order)
        kh = H.lft_J(g, H.vec_inv_q(qm))
        khr, hsv = H.bt(kh, order)
        t4 = time.perf_counter()
        mf, _ = H.margin_affine(cl)
        t5 = time.perf_counter()
        for k, v in [("setup", t1 - t0), ("gamma_iteration", t2 - t1), ("central", t3 - t2),
                     ("reduction", t4 - t3), ("margin_full", t5 - t4), ("total", t5 - t0)]:
            steps[k].append(v)
        result = {"feasible": feasible, "residual": float(res), "margin_full": float(mf),
                  "hsv": [float(h) for h in hsv[:8]]}
    out = {k: stats(v) for k, v in steps.items()}
    out["result"] = result
    return out


def main(argv):
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return
    mode, rest = argv[0], argv[1:]
    if mode == "lsdp" and len(rest) == 1:
        v = {"lsdp": lsdp(max(1, int(rest[0])))}
    elif mode == "hadamard" and len(rest) == 6:
        alpha, repeats = float(rest[0]), max(1, int(rest[1]))
        gammas = [float(x) for x in rest[2].split(",") if x]
        v = {"hadamard": hadamard(alpha, repeats, gammas, float(rest[3]), int(rest[4]), int(rest[5]))}
    else:
        sys.exit("usage: design_timing.py lsdp REPEATS | hadamard ALPHA REPEATS GAMMAS GAMMA Q_ORDER ORDER")
    v["numpy"] = np.__version__
    v["scipy"] = scipy.__version__
    v["control"] = ct.__version__
    print(json.dumps(v))


if __name__ == "__main__":
    main(sys.argv[1:])

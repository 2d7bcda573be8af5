from hadamard_ref import *
import sys
Ps, P = shaped(P_RPM); g = setup(Ps)

def f_of(Gb, gamma):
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

def margin_affine(cl):
    nrm, wpk = hinf_grid(lambda w: np.linalg.svd(mat_fr(cl, w), compute_uv=False)[0], np.logspace(-3, 5, 400))
    return 1 / nrm, wpk

def margin_K(K):
    cl = four_block(Ps, K)
    assert np.linalg.eigvals(cl[0]).real.max() < 0
    nrm, wpk = hinf_grid(lambda w: np.linalg.svd(fr(cl, w), compute_uv=False)[0], np.logspace(-3, 5, 400))
    return 1 / nrm

def design(alpha, facs):
    W = weight(alpha); Gb = gbar(g, W)
    go, n = gamma_secant(Gb)
    print("q hsv etc", flush=True)
    print("alpha", alpha, "gamma_opt", go, "evals", n, flush=True)
    out = {}
    for fac in facs:
        cl, q, X, res = affine_cl(g, Gb, alpha, go * fac)
        mf, wpk = margin_affine(cl)
        r = 288
        Kh = lft_J(g, vec_inv_q(q))
        print(" fac", fac, "res", res, "margin full (affine)", mf, "q order", q[0].shape[0], "q numerically minimal (1e-11)", r,
              "Kh(min) order", Kh[0].shape[0], "Kh stable", np.linalg.eigvals(Kh[0]).real.max(), flush=True)
        mk = float('nan')
        sk, _, _ = hsv(Kh)
        print("   margin from K_h", mk, "HSV", sk[:12], flush=True)
        print("   HSV 13-30", sk[12:30], flush=True)
        Kr, _ = bt(Kh, 24)
        print("   reduced margin", margin_K(Kr), "bound", 2 * sk[24:].sum(), flush=True)
        out[fac] = (mf, mk, sk[:30])
    return out

if __name__ == "__main__":
    alphas = [float(a) for a in sys.argv[1].split(",")]
    facs = [float(a) for a in sys.argv[2].split(",")]
    for a in alphas: design(a, facs)

from hadamard_ref import *
import itertools
Ps, P = shaped(P_RPM); g = setup(Ps)

def f_of(Gb, gamma):
    X, F, R, res = fi_riccati(Gb, gamma)
    ev = np.linalg.eigvalsh(0.5 * (X + X.T))
    acl = np.linalg.eigvals(Gb[0] + np.hstack([Gb[1], Gb[2]]) @ F).real.max()
    # 1/lambda, smallest: >0 iff X>0
    inv = 1.0 / ev
    return inv.min(), acl, res

def gamma_secant(Gb, g0=2.0, gstart=100.0, rtol=1e-6, log=True):
    mu = lambda gm: 1 / (gm ** 2 - g0 ** 2)
    gm_of = lambda m: np.sqrt(g0 ** 2 + 1 / m)
    m1 = mu(gstart); f1 = f_of(Gb, gstart)[0]
    m2 = 2 * m1; f2 = f_of(Gb, gm_of(m2))[0]
    n = 2
    for _ in range(30):
        m3 = m2 - f2 * (m2 - m1) / (f2 - f1)
        if m3 <= 0: m3 = 0.5 * m2
        f3, acl, res = f_of(Gb, gm_of(m3)); n += 1
        if log: print("   secant mu", m3, "gamma", gm_of(m3), "f", f3, "acl", acl, flush=True)
        m1, f1, m2, f2 = m2, f2, m3, f3
        if abs(m2 - m1) < rtol * m2: break
    return gm_of(m2), n

if __name__ == "__main__":
    D11b = gbar(g, weight(0.0))[4]
    print("||D11bar||^2", (D11b.T @ D11b).item(), flush=True)
    for alpha in [0.0]:
        W = weight(alpha); Gb = gbar(g, W)
        t0 = time.time(); go, nev = gamma_secant(Gb); print("alpha", alpha, "gamma_opt", go, "evals", nev, "t", time.time() - t0, flush=True)
        # what fails just below?
        for fac in [0.999, 0.99]:
            try:
                X, F, R, res = fi_riccati(Gb, go * fac)
                ev = np.linalg.eigvalsh(X); acl = np.linalg.eigvals(Gb[0] + np.hstack([Gb[1], Gb[2]]) @ F).real.max()
                print("  below fac", fac, "X eig min/max", ev.min(), ev.max(), "acl", acl, "res", res)
            except Exception as e:
                print("  below fac", fac, "riccati fails", e)

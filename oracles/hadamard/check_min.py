"""HSVs of K_h from the numerically minimal q (square-root BT to order r) vs the full 1176-state K_h."""
from hadamard_ref import *
Ps, P = shaped(P_RPM); g = setup(Ps)
W = weight(0.0); Gb = gbar(g, W)
go = 11.122360761450306
cl, q, X, res = affine_cl(g, Gb, 0.0, go * 1.01)
def sqrt_hsv(sys_):
    A, B, C, D = sys_
    P_ = sl.solve_continuous_lyapunov(A, -B @ B.T); Q_ = sl.solve_continuous_lyapunov(A.T, -C.T @ C)
    def fac(M):
        e, V = np.linalg.eigh(0.5 * (M + M.T)); return V * np.sqrt(np.maximum(e, 0))
    return np.linalg.svd(fac(Q_).T @ fac(P_), compute_uv=False)
sq = sqrt_hsv(q); print("q hsv sqrt-method", sq[:16], flush=True)
for r in [12, 20, 40]:
    qr, _ = bt(q, r)
    Kh = lft_J(g, vec_inv_q(qr))
    print(r, "Kh_m stable", np.linalg.eigvals(Kh[0]).real.max(), "hsv", sqrt_hsv(Kh)[:12], flush=True)
Kh = lft_J(g, vec_inv_q(q))
print("full sqrt hsv", sqrt_hsv(Kh)[:12], flush=True)

from hadamard_ref import *
Ps, P = shaped(P_RPM); g = setup(Ps)
W = weight(0.0); Gb = gbar(g, W)
go = 11.122360761450306
cl, q, X, res = affine_cl(g, Gb, 0.0, go * 1.01)
Q = vec_inv_q(q); Kh = lft_J(g, Q)
print("Kh abscissa", np.linalg.eigvals(Kh[0]).real.max(), flush=True)
c4 = four_block(Ps, Kh)
ev = np.linalg.eigvals(c4[0]); print("cl abscissa", ev.real.max(), flush=True)
for w in [1.0, 100.0, 3000.0]:
    T1 = fr(c4, w); T2 = mat_fr(cl, w)
    print(w, np.abs(T1 - T2).max() / np.abs(T2).max())

"""Independent check of the Rust α = 10, 100 designs (issue 7).

stage3.py's plain secant stepped below γopt into a γ where scipy's
solve_continuous_are refuses the Hamiltonian (eigenvalues near the axis)
and crashed. Here the Rust bracket [γ_lower, γopt] is checked directly
(X ⪰ 0 stabilising at γopt, not at γ_lower; a failing scipy solve counts as
infeasible), and the full-order margin (2.28) of the affine closed loop is
recomputed at γ = 1.01 γopt.

usage: python stage4.py alpha gamma_lower gamma_opt [alpha gamma_lower gamma_opt ...]
"""
from hadamard_ref import *
import sys

Ps, P = shaped(P_RPM); g = setup(Ps)

def margin_affine(cl):
    nrm, wpk = hinf_grid(lambda w: np.linalg.svd(mat_fr(cl, w), compute_uv=False)[0], np.logspace(-3, 5, 400))
    return 1 / nrm, wpk

args = [float(a) for a in sys.argv[1:]]
for k in range(0, len(args), 3):
    alpha, glo, gopt = args[k:k + 3]
    Gb = gbar(g, weight(alpha))
    ok_hi, ok_lo = fi_ok(Gb, gopt), fi_ok(Gb, glo)
    cl, q, X, res = affine_cl(g, Gb, alpha, 1.01 * gopt)
    mf, wpk = margin_affine(cl)
    print("alpha", alpha, "feasible at gamma_opt", ok_hi, "feasible at gamma_lower", ok_lo,
          "residual", res, "margin full (affine, 1.01 gamma_opt)", mf, "at", wpk, flush=True)

from ref_loopshape import *
import sys
Kj=diag_ss([res["v"][2],res["h"][2]])
def S_ss(P,K):  # (I - P K)^{-1}, positive feedback: w1 -> e block of fourblock
    AA,BB,CC,DD=fourblock(P,K); ny=P[2].shape[0]
    return AA,BB[:,:ny],CC[:ny,:],DD[:ny,:ny]
for p in [0.0, 1047.1975511965977]:
    A,B,C,D=S_ss(plant(p),Kj)
    pk=[ct.linfnorm(ct.ss(A,B[:,[i]],C[[i],:],D[[i],[i]]),1e-12) for i in range(4)]
    print("p",p,"S_ii peaks", [repr(float(x[0])) for x in pk], "freq Hz", [float(x[1])/2/np.pi for x in pk])
    AA,BB,CC,DD=fourblock(plant(p),Kj); ny=4
    T=ct.ss(AA,BB[:,ny:],CC[:ny,:],DD[:ny,ny:])  # (I-PK)^{-1} P
    for f in [1.0,10.0,100.0]:
        G=T(2j*np.pi*f); L=G*np.linalg.inv(G).T
        print("   RGA number at",f,"Hz:",repr(np.abs(L-np.eye(4)).sum()))
# D != 0, unstable plant: gamma_min and check formula (2.15)
rng=np.random.default_rng(7)
A=np.round(rng.standard_normal((5,5)),6); B=np.round(rng.standard_normal((5,2)),6); C=np.round(rng.standard_normal((3,5)),6); D=np.round(0.5*rng.standard_normal((3,2)),6)
print("eig A", np.linalg.eigvals(A))
S=np.eye(2)+D.T@D; R=np.eye(3)+D@D.T
At=A-B@np.linalg.solve(S,D.T@C)
X=sl.solve_continuous_are(At,B,C.T@np.linalg.solve(R,C),S)
Z=sl.solve_continuous_are(At.T,C.T,B@np.linalg.solve(S,B.T),R)
gmin=np.sqrt(1+max(np.linalg.eigvals(X@Z).real)); print("Dplant gmin", repr(gmin))
for nm,M in [("AD",A),("BD",B),("CD",C),("DD",D)]:
    print(f"fn {nm.lower()}() -> DMatrix<f64> {{ m({M.shape[0]}, {M.shape[1]}, &[" + ", ".join(repr(float(v)) for v in M.flatten()) + "]) }}")
g=1.2*gmin
F=-np.linalg.solve(S,D.T@C+B.T@X); Lm=(1-g**2)*np.eye(5)+X@Z; LiT=np.linalg.inv(Lm.T)
K=(A+B@F+g**2*LiT@Z@C.T@(C+D@F), g**2*LiT@Z@C.T, B.T@X, -D.T)
print("Dplant margin with central K at 1.2 gmin", repr(margin((A,B,C,D),K)), "1/gamma", 1/g)

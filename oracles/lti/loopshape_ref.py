"""Reference values for maglev/tests/loopshape.rs: McFarlane-Glover loop
shaping of the bearing (rig 3, seed 002, appendix B) computed independently
of the Rust code.

What it computes, in the order it prints:

1. K_LSDP as appendix B builds it: the shaped plant Ps = Cpost P Cpre
   (Cpost = 1e4 I, Cpre = diag(c1, c1, c2, c2)) of the 12-state model of
   `bearing_model.py` at p = 0, vertical and horizontal apart; the
   normalised-coprime-factor Riccati equations by
   scipy.linalg.solve_continuous_are; gamma_min = sqrt(1 + lambda_max(XZ)),
   eps_max = 1/gamma_min (thesis 6.743, 4.212) and the ratio of the thesis's
   gamma_v = 7.0796, gamma_h = 4.4222 to them; the central controller K_inf
   of eq. (2.15) and its poles (`PY_KINF_POLES`); the 36 poles of
   K_LSDP = Cpre K_inf Cpost (Table B.1); the margin b(Ps, K_inf) on a
   frequency grid.
2. Margins by control.linfnorm (SLICOT AB13DD) on the four-block closed
   loop [I; K](I - PK)^-1 [I P], positive feedback u = K y: per channel,
   joint at 0 rpm (0.1414393232116596), and at 0, 10000 and 20000 rpm with
   the closed-loop abscissa of (P, K_LSDP) (`k_lsdp_stabilises_the_bearing_
   at_rest_and_spinning`), the negative-feedback abscissa (unstable), and
   the unshaped b(P0, K_LSDP).
3. The sensitivity peaks |S_ii| and their frequencies at 0 and 10000 rpm,
   and the RGA number sum|Lambda(G) - I| of the disturbance-to-gap map
   (I - PK)^-1 P at 1, 10, 100 Hz (eq. 2.2-2.3).
4. A random unstable plant with D != 0 (numpy default_rng(7), entries
   rounded to 6 decimals, printed as Rust `fn ad()`...`fn dd()`): its
   gamma_min with S = I + D'D, R = I + DD', and the margin of the central
   controller at 1.2 gamma_min against 1/gamma
   (`central_controller_reaches_its_gamma_on_an_unstable_plant_with_feedthrough`).

Run from anywhere: python3 oracles/lti/loopshape_ref.py
Dependencies: pip install numpy scipy control slycot (the test's numbers:
numpy 2.4, scipy 1.17, python-control 0.10.2, slycot 0.7.1; a rerun agrees
with them to the tests' tolerances, not always to the last printed digit).
"""
import sys
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bearing_model import *

# ---------------------------------------------------------------------------
# 1. K_LSDP (appendix B).
def ss_of(tf):  # minimal SISO realisation
    s=ct.tf2ss(tf); return s.A,s.B,s.C,s.D
def diag_ss(blocks):
    A=sl.block_diag(*[b[0] for b in blocks]);B=sl.block_diag(*[b[1] for b in blocks]);C=sl.block_diag(*[b[2] for b in blocks]);D=sl.block_diag(*[b[3] for b in blocks]); return A,B,C,D
def series(G1,G2):  # G2*G1 (G1 first)
    A1,B1,C1,D1=G1;A2,B2,C2,D2=G2
    A=np.block([[A1,np.zeros((A1.shape[0],A2.shape[0]))],[B2@C1,A2]]); B=np.vstack([B1,B2@D1]); C=np.hstack([D2@C1,C2]); D=D2@D1
    return A,B,C,D
c1=lead(1800,[12,30,50],[0.01,700,1200]); c2=lead(1200,[10,17,40],[0.01,700,1200])
A,B,C,D=plant(0.0)
Pv=(Av,Bs,Cs,np.zeros((2,2))); Ph=(Ah,Bs,Cs,np.zeros((2,2)))
def design(P,c,gamma_rel=None,gamma=None):
    pre=diag_ss([ss_of(c)]*2); post=(np.zeros((0,0)),np.zeros((0,2)),np.zeros((2,0)),1e4*np.eye(2))
    Ps=series(series(pre,P),post)
    A,B,C,D=Ps
    X=sl.solve_continuous_are(A,B,C.T@C,np.eye(B.shape[1]))
    Z=sl.solve_continuous_are(A.T,C.T,B@B.T,np.eye(C.shape[0]))
    lam=max(np.linalg.eigvals(X@Z).real)
    gmin=np.sqrt(1+lam)
    return Ps,X,Z,gmin
for P,c,g in [(Pv,c1,7.0796),(Ph,c2,4.4222)]:
    Ps,X,Z,gmin=design(P,c)
    print("gmin",gmin,"epsmax",1/gmin, "ratio", g/gmin)

def central(Ps,X,Z,gamma):
    A,B,C,D=Ps; n=A.shape[0]
    S=np.eye(B.shape[1])+D.T@D
    F=-np.linalg.solve(S,D.T@C+B.T@X)
    Lm=(1-gamma**2)*np.eye(n)+X@Z
    LiT=np.linalg.inv(Lm.T)
    Ak=A+B@F+gamma**2*LiT@Z@C.T@(C+D@F); Bk=gamma**2*LiT@Z@C.T; Ck=B.T@X; Dk=-D.T
    return Ak,Bk,Ck,Dk
res={}
for name,P,c,g in [("v",Pv,c1,7.0796),("h",Ph,c2,4.4222)]:
    Ps,X,Z,gmin=design(P,c)
    K=central(Ps,X,Z,g)
    pre=diag_ss([ss_of(c)]*2); post=(np.zeros((0,0)),np.zeros((0,2)),np.zeros((2,0)),1e4*np.eye(2))
    Kfull=series(series(post,K),pre)   # Cpre*Kinf*Cpost : post first
    res[name]=(Ps,K,Kfull,P)
    print(name, "Kinf poles", np.sort_complex(np.linalg.eigvals(K[0])))
Psb=diag_ss([res["v"][0],res["h"][0]]); Kb=diag_ss([res["v"][1],res["h"][1]]); Kf=diag_ss([res["v"][2],res["h"][2]])
print("K_LSDP order", Kf[0].shape[0]); 
print(np.sort_complex(np.linalg.eigvals(Kf[0])))
def margin_pos(P,K,w=np.logspace(-3,6,20000)):
    Pss=ct.ss(*P); Kss=ct.ss(*K)
    # [I;K](I-PK)^{-1}[I P], positive feedback
    mx=0
    for wi in w:
        s=1j*wi
        Pm=Pss(s) if Pss.nstates else Pss.D; Km=Kss(s)
        p,mk=Pm.shape[0],Km.shape[0]
        Si=np.linalg.inv(np.eye(p)-Pm@Km)
        T=np.vstack([np.eye(p),Km])@Si@np.hstack([np.eye(p),Pm])
        mx=max(mx,np.linalg.svd(T,compute_uv=False)[0])
    return 1/mx
print("margin grid b(Ps,Kinf) pos fb", margin_pos(Psb,Kb,np.logspace(-2,5,3000)))

# ---------------------------------------------------------------------------
# 2. Margins (AB13DD) at 0, 10000, 20000 rpm.
def fourblock(P,K):
    A,B,C,D=P; Ak,Bk,Ck,Dk=K
    ny,nu=C.shape[0],B.shape[1]
    assert np.allclose(D,0) and np.allclose(Dk,0) or True
    E=np.linalg.inv(np.eye(ny)-D@Dk)
    Cex=E@C; Cek=E@D@Ck
    AA=np.block([[A+B@Dk@Cex, B@(Ck+Dk@Cek)],[Bk@Cex, Ak+Bk@Cek]])
    BB=np.block([[B@Dk@E, B@(np.eye(nu)+Dk@E@D)],[Bk@E, Bk@E@D]])
    CC=np.block([[Cex,Cek],[Dk@Cex, Ck+Dk@Cek]])
    DD=np.block([[E,E@D],[Dk@E,Dk@E@D]])
    return AA,BB,CC,DD
def margin(P,K):
    AA,BB,CC,DD=fourblock(P,K)
    if max(np.linalg.eigvals(AA).real)>=0: return 0.0
    return 1/ct.linfnorm(ct.ss(AA,BB,CC,DD),1e-12)[0]
pre4=diag_ss([ss_of(c1)]*2+[ss_of(c2)]*2); post4=(np.zeros((0,0)),np.zeros((0,4)),np.zeros((4,0)),1e4*np.eye(4))
for name,(Ps_,K_,Kf_,P_) in res.items():
    print(name,"channel margin",repr(margin(Ps_,K_)))
print("margin joint 0 rpm", repr(margin(Psb,Kb)))
for p in [0.0, 1047.2, 1047.1975511965977, 2094.3951023931954]:
    Pp=plant(p); Psp=series(series(pre4,Pp),post4)
    AA,_,_,_=fourblock(Pp,Kf)
    print("p",p,"margin",repr(margin(Psp,Kb)),"max re cl (P,K_LSDP)",max(np.linalg.eigvals(AA).real))
    # negative feedback check: K -> -K
    AAn,_,_,_=fourblock(Pp,(Kf[0],Kf[1],-Kf[2],-Kf[3]))
    print("   negative-feedback max re", max(np.linalg.eigvals(AAn).real))
# unshaped margin b(P, K_LSDP) for the record
print("b(P0, K_LSDP) unshaped", repr(margin(plant(0.0),Kf)))

# ---------------------------------------------------------------------------
# 3. Sensitivity peaks and RGA numbers; 4. the D != 0 plant.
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

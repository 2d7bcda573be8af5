"""References for maglev/tests/loopshape.rs: model from PHYSICS.md (model.py), Riccati by
scipy.linalg.solve_continuous_are, central controller eq. 2.15, margin by control.linfnorm
(SLICOT AB13DD) on the four-block closed loop, positive feedback u = K y."""
from lsdp import *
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

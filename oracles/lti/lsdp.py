from model import *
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

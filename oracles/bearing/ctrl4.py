exec(open('/tmp/bref/ctrl.py').read().split("import itertools")[0])
h=1/5000
def lead2(k,z,p):
    # k * ((1+s/z)/(1+s/p))^2 as two first-order sections in series; states in metres
    r=p/z
    A=np.array([[-p,0],[ (1-r)*p, -p]]); B=np.array([[p],[r*p]])
    C=np.array([[k*(1-r)*r, k*(1-r)]]); D=np.array([[k*r*r]])
    return A,B,C,D
# check the realisation
for (k,z,p) in [(8e4,180,2500)]:
    A,B,C,D=lead2(k,z,p); s=1j*300
    print(abs((C@np.linalg.solve(s*np.eye(2)-A,B)+D)[0,0] - k*((1+s/z)/(1+s/p))**2))
mats=[lead2(8e4,180,2500)]*2+[lead2(2e4,90,2500)]*2
Ac=sl.block_diag(*[m[0] for m in mats]); Bc=sl.block_diag(*[m[1] for m in mats])
Cc=sl.block_diag(*[m[2] for m in mats]); Dc=sl.block_diag(*[m[3] for m in mats])
Ad,Bd,Cd,Dd,_=sig.cont2discrete((Ac,Bc,Cc,Dc),h,method='bilinear')
np.set_printoptions(precision=17, linewidth=150)
print("vertical: Ad",repr(Ad[:2,:2]),"Bd",repr(Bd[:2,0]),"Cd",repr(Cd[0,:2]),"Dd",repr(Dd[0,0]))
print("horizontal: Ad",repr(Ad[4:6,4:6]),"Bd",repr(Bd[4:6,2]),"Cd",repr(Cd[2,4:6]),"Dd",repr(Dd[2,2]))
m_=13.9; Jy_=0.2326
Gll=1/m_+0.13**2/Jy_; Glr=1/m_-0.13*0.13/Jy_
for p in [1047.2, 2094.4]:
    A,B,C=model(p); n=12
    E=np.zeros((n,1)); E[2,0]=Gll; E[3,0]=Glr   # 1 N downward at the left end
    M=sl.expm(np.block([[A,B,E],[np.zeros((5,17))]])*h)
    Phi=M[:n,:n]; Gam=M[:n,n:n+4]; Gd=M[:n,n+4:]
    for timing in ["immediate","delay"]:
        x=np.zeros(n); xc=np.zeros(8); uprev=np.zeros(4); F=100.0
        N=1500; Y=[]; U=[]; I=[]
        for k in range(N):
            y=C@x
            u=Cd@xc+Dd@y
            ua = u if timing=="immediate" else uprev
            Y.append(y.copy()); U.append(ua.copy()); I.append(x[[4,5,10,11]].copy())
            x=Phi@x+Gam@ua+Gd[:,0]*F
            xc=Ad@xc+Bd@y
            uprev=u
        Y=np.array(Y);U=np.array(U);I=np.array(I)
        print(p,timing,"peak g_l1 %.6e at k=%d"%(Y[:,0].max(),Y[:,0].argmax()), "g at k=%d: "%(N-1), Y[-1], "peak |g_h|", np.abs(Y[:,2:]).max(axis=0), "peak |u|", np.abs(U).max(axis=0), "peak |i|",np.abs(I).max(axis=0))
        print("  samples g_l1 at k=25,50,100,200,500:", Y[[25,50,100,200,500],0], "g_l3:",Y[[25,50,100,200,500],2])

exec(open('/tmp/bref/ref.py').read().split("A0,B,C=model(0.0)")[0])
import scipy.linalg as sl, scipy.signal as sig
np.set_printoptions(precision=17, linewidth=160)
P=10000*np.pi/30
# (d) open-loop linear response, x0 and constant u, by expm of the augmented matrix
A,B,C=model(P)
x0=np.zeros(12); x0[0]=2e-7; x0[7]=-1e-7
u=np.array([0.02,-0.01,0.005,0.01])
for t in [0.005,0.01]:
    M=sl.expm(np.block([[A,B],[np.zeros((4,16))]])*t)
    y=C@(M[:12,:12]@x0+M[:12,12:]@u)
    print("open loop y(%g)="%t, repr(y))
# closed loop with the lead^2 test controller
h=2e-4
def lead2(k,z,p):
    r=p/z
    A_=np.array([[-p,0],[(1-r)*p,-p]]); B_=np.array([[p],[r*p]])
    C_=np.array([[k*(1-r)*r, k*(1-r)]]); D_=np.array([[k*r*r]])
    return A_,B_,C_,D_
out={}
for name,(k,z,p) in [("v",(8e4,180,2500)),("h",(2e4,90,2500))]:
    Ad,Bd,Cd,Dd,_=sig.cont2discrete(lead2(k,z,p),h,method='bilinear')
    out[name]=(Ad,Bd,Cd,Dd)
    print(name, "Ad",repr(Ad),"Bd",repr(Bd.ravel()),"Cd",repr(Cd.ravel()),"Dd",repr(Dd[0,0]))
Ad=sl.block_diag(out['v'][0],out['v'][0],out['h'][0],out['h'][0])
Bd=sl.block_diag(out['v'][1],out['v'][1],out['h'][1],out['h'][1])
Cd=sl.block_diag(out['v'][2],out['v'][2],out['h'][2],out['h'][2])
Dd=sl.block_diag(out['v'][3],out['v'][3],out['h'][3],out['h'][3])
Gll=1/m+ll**2/Jy; Glr=1/m-ll*lr/Jy
for spin in [P, 2*P]:
  A,B,C=model(spin); n=12
  E=np.zeros((n,1)); E[2,0]=Gll; E[3,0]=Glr
  M=sl.expm(np.block([[A,B,E],[np.zeros((5,17))]])*h)
  Phi=M[:n,:n]; Gam=M[:n,n:n+4]; Gd=M[:n,n+4:]
  for timing in ["immediate","delay"]:
    x=np.zeros(n); xc=np.zeros(8); up=np.zeros(4); Fd=100.0; Y=[]
    for kk in range(1500):
        y=C@x; uu=Cd@xc+Dd@y; ua=uu if timing=="immediate" else up
        Y.append(y.copy()); x=Phi@x+Gam@ua+Gd[:,0]*Fd; xc=Ad@xc+Bd@y; up=uu
    Y=np.array(Y)
    print(spin, timing, "samples k=25,50,100,200,1499 g_l1", repr(Y[[25,50,100,200,1499],0]), "g_l3", repr(Y[[25,50,100,200,1499],2]), "peak", repr(np.abs(Y).max(axis=0)))

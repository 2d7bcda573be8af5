"""Reference values for maglev/tests/lti.rs: the linear-systems toolkit
against independent implementations, printed as Rust literals to paste.

Methods: numpy.linalg.eigvals (poles), python-control ss(...)(jw), series,
parallel, feedback(sign=+-1) (frequency responses at w = 3.7), a lead-lag
(c1 of appendix B) and a transfer function's response,
scipy.linalg.solve_continuous_are (stable and unstable A) /
solve_continuous_lyapunov / solve_sylvester, control.linfnorm (SLICOT
AB13DD; continuous, resonant MIMO, ZOH-discrete, 8-state G4),
control.sample_system (scipy cont2discrete: ZOH, Tustin, Tustin prewarped at
30 rad/s), control.hsvd / control.balred (SLICOT AB09AD) and the RGA of a
complex 3x3 matrix. The test systems are random (numpy
default_rng(20240611)), rounded to 6 decimals before the references are
computed.

Run from anywhere: python3 oracles/lti/lti_ref.py
Dependencies: pip install numpy scipy control slycot (the test's numbers:
numpy 2.4, scipy 1.17, python-control 0.10.2, slycot 0.7.1).
"""
import numpy as np, scipy.linalg as sl, control as ct
np.set_printoptions(precision=17)
rng=np.random.default_rng(20240611)
def stable(n):
    A=rng.standard_normal((n,n))
    ev=np.linalg.eigvals(A); A=A-(max(ev.real)+0.5)*np.eye(n)
    return A
def r(x): return np.round(x,6)
n,m,p=6,2,3
A1=r(stable(n)); B1=r(rng.standard_normal((n,m))); C1=r(rng.standard_normal((p,n))); D1=r(0.1*rng.standard_normal((p,m)))
A2=r(stable(3)); B2=r(rng.standard_normal((3,3))); C2=r(rng.standard_normal((2,3))); D2=r(0.1*rng.standard_normal((2,3)))
def mat(name,M):
    M=np.atleast_2d(M)
    print(f"// {name}: {M.shape[0]}x{M.shape[1]}")
    print(f"let {name.lower()} = m({M.shape[0]}, {M.shape[1]}, &[" + ", ".join(repr(float(v)) for v in M.flatten()) + "]);")
def cvec(name,M):
    M=np.atleast_2d(M)
    print(f"const {name}: [(f64, f64); {M.size}] = [" + ", ".join(f"({float(v.real)!r}, {float(v.imag)!r})" for v in M.flatten()) + "];")
def vec(name,v):
    v=np.atleast_1d(v)
    print(f"const {name}: [f64; {v.size}] = [" + ", ".join(repr(float(x)) for x in v) + "];")
for nm,M in [("A1",A1),("B1",B1),("C1",C1),("D1",D1),("A2",A2),("B2",B2),("C2",C2),("D2",D2)]: mat(nm,M)
G1=ct.ss(A1,B1,C1,D1); G2=ct.ss(A2,B2,C2,D2)
w=3.7
cvec("G1_AT_3P7", G1(1j*w))
cvec("SERIES_G2G1_AT_3P7", ct.series(G1,G2)(1j*w))
G3=ct.ss(A1,B1[:, :2],C1[:2,:],D1[:2,:]) # 2x2
cvec("PARALLEL_AT_3P7", ct.parallel(G3, ct.ss(A2,B2[:, :2],C2,D2[:, :2]))(1j*w))
cvec("FBPOS_AT_3P7", ct.feedback(G1,G2,sign=+1)(1j*w))
cvec("FBNEG_AT_3P7", ct.feedback(G1,G2,sign=-1)(1j*w))
ev=np.linalg.eigvals(A1); ev=ev[np.lexsort((ev.imag,ev.real))]; cvec("POLES_A1", ev)
# lead-lag c1
z=2*np.pi*np.array([12,30,50.]); pp=2*np.pi*np.array([0.01,700,1200.])
c1=ct.tf(1800*np.prod(pp)/np.prod(z)*np.poly(-z), np.poly(-pp))
ws=np.array([0.0,0.1,1.0,10.0,100.0,1000.0,10000.0])
cvec("C1_RESP", np.array([c1(1j*x) for x in ws]))
# from_tf vs scipy tf2ss
num=[2.0,3.0,1.0]; den=[1.0,4.0,5.0,2.0]
cvec("TF_RESP", np.array([ct.tf(num,den)(1j*x) for x in [0.0,0.5,2.0,7.0]]))
# CARE
Q=C1.T@C1+0.01*np.eye(n); R=np.diag([1.0,2.0])
X=sl.solve_continuous_are(A1,B1,Q,R); mat("X_CARE",X)
# unstable-A CARE (stabilisable)
A3=A1+3*np.eye(n); X3=sl.solve_continuous_are(A3,B1,Q,R); mat("X_CARE_UNSTABLE_A",X3)
# Lyapunov  A X + X A^T + B B^T = 0
P=sl.solve_continuous_lyapunov(A1,-B1@B1.T); mat("P_LYAP",P)
S=sl.solve_sylvester(A1,A2,rng.standard_normal((n,3)).round(6))
# hinf
print("// hinf of G1 by ct.linfnorm (slycot ab13dd):", repr(ct.linfnorm(G1,1e-12)))
G1b=ct.ss(A1,B1,C1,np.zeros((p,m)))
print("// hinf of G1 with D=0:", repr(ct.linfnorm(G1b,1e-12)))
# lightly damped 4-state MIMO: two modes
Am=np.array([[0,1,0,0],[-100,-0.2,0,0],[0,0,0,1],[0,0,-2500,-1.0]])
Bm=np.array([[0,0],[1,0.5],[0,0],[0.2,1]]); Cm=np.array([[100,0,30,0],[0,0,2500,0]]); Dm=np.zeros((2,2))
print("// hinf resonant MIMO:", repr(ct.linfnorm(ct.ss(Am,Bm,Cm,Dm),1e-12)))
print("// hinf ZOH(G1, 0.01) discrete:", repr(ct.linfnorm(ct.sample_system(G1,0.01,'zoh'),1e-12)))
# discretisation
Ts=0.01
for meth,kw,name in [("zoh",{},"ZOH"),("bilinear",{},"TUSTIN"),("bilinear",{"prewarp_frequency":30.0},"TUSTIN_PW")]:
    Gd=ct.sample_system(G1,Ts,meth,**kw)
    mat(name+"_A",Gd.A); mat(name+"_B",Gd.B); mat(name+"_C",Gd.C); mat(name+"_D",Gd.D)
# HSV, balred
hsv=ct.hsvd(G1); vec("HSV_G1",hsv)
Gr=ct.balred(G1,3,method='truncate')
cvec("BALRED3_AT", np.array([Gr(1j*x) for x in [0.0,1.0,5.0]]))
print("// balred3 hinf err:", repr(ct.linfnorm(G1-Gr,1e-12)))
# RGA
Gc=np.array([[1+2j, 0.5-1j, 0.2],[0.3j, 2-0.5j, 1.0],[1.0, -0.4+0.1j, 3+1j]])
L=Gc*np.linalg.inv(Gc).T; cvec("RGA_REF",L); print("// RGA number", repr(np.abs(L-np.eye(3)).sum()))
# G4: 8 states, 3 in, 2 out, lightly damped complex modes, random similarity, D=0
blocks=[np.array([[-s,w],[-w,-s]]) for s,w in [(0.3,5.0),(0.8,12.0),(0.05,2.0),(2.0,30.0)]]
A4=sl.block_diag(*blocks); T=rng.standard_normal((8,8)); A4=np.linalg.solve(T,A4@T)
A4=r(A4); B4=r(rng.standard_normal((8,3))); C4=r(rng.standard_normal((2,8)))
mat("A4",A4); mat("B4",B4); mat("C4",C4)
print("// hinf G4 (slycot ab13dd):", repr(ct.linfnorm(ct.ss(A4,B4,C4,np.zeros((2,3))),1e-12)))

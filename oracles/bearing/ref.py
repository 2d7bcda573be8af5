# Independent reference: Appendix A route, eq. (A.25)-(A.27), C1 (A1 + B1 C2 C1) C1^-1 etc.
import numpy as np
np.set_printoptions(precision=10, linewidth=200)
m=13.9; Jx=1.348e-2; Jy=2.326e-1; ll=0.13; lr=0.13; W=0.55e-3; R=10.7; L=0.285
F=dict(l1=90.9,r1=90.9,l2=22.0,r2=22.0,l3=22.0,r3=22.0,l4=22.0,r4=22.0)
Icur=dict(l1=0.63,r1=0.63,l2=0.31,r2=0.31,l3=0.31,r3=0.31,l4=0.31,r4=0.31)
def model(p):
    A1=np.zeros((4,4))  # alpha = 0, lm = 0
    A2=np.array([[0,0,0,0],[0,0,0,0],[0,0,0,-p*Jx/Jy],[0,0,p*Jx/Jy,0]])
    B1=np.array([[0,0,1/m,1/m],[-1/m,-1/m,0,0],[ll/Jy,-lr/Jy,0,0],[0,0,ll/Jy,-lr/Jy]])
    C1=np.array([[0,1,-ll,0],[0,1,lr,0],[-1,0,0,-ll],[-1,0,0,lr]])
    C2=-2/W*np.diag([F['l1']+F['l2'],F['r1']+F['r2'],F['l3']+F['l4'],F['r3']+F['r4']])
    C3=2*np.diag([F['l1']/Icur['l1']+F['l2']/Icur['l2'],F['r1']/Icur['r1']+F['r2']/Icur['r2'],F['l3']/Icur['l3']+F['l4']/Icur['l4'],F['r3']/Icur['r3']+F['r4']/Icur['r4']])
    Ci=np.linalg.inv(C1)
    Z=np.zeros((4,4)); E=np.eye(4)
    A=np.block([[Z,E,Z],[C1@(A1+B1@C2@C1)@Ci, C1@A2@Ci, C1@B1@C3],[Z,Z,-(R/L)*E]])
    # note: (A.27) prints C1 B1 C3 C1^-1 for the current block; the current vector i is
    # not transformed (i is already per magnet), so C1 B1 C3 is used (checked against Table 3.2).
    B=np.vstack([Z,Z,E/L])
    C=np.hstack([E,Z,Z])
    # reorder (A.27) state [g(4), gdot(4), i(4)] into thesis order xv=[g_l1 g_r1 gd_l1 gd_r1 i_l1 i_r1], xh likewise
    perm=[0,1,4,5,8,9, 2,3,6,7,10,11]
    A=A[np.ix_(perm,perm)]; B=B[perm,:]; C=C[:,perm]
    return A,B,C
A0,B,C=model(0.0)
print("Av=\n",A0[:6,:6]); print("Ah=\n",A0[6:,6:]); print("B col", B[4,0])
A1_,_,_=model(1.0)
print("Ap (upper-right block at p=1)=\n", A1_[:6,6:]-A0[:6,6:])
print("lower-left at p=1 =\n", A1_[6:,:6])
for rpm,p in [(0,0.0),(10000,1047.2),(20000,2094.4)]:
    A,_,_=model(p)
    ev=np.linalg.eigvals(A)
    print(rpm, p, np.sort_complex(ev))
# printed Ap value
A,_,_=model(1047.2)
Ap=A[:6,6:]/1047.2; Ap_printed=Ap*3.034e-2/2.8977e-2

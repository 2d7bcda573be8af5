"""Rig-3 bearing model (seed 002, thesis eq. 3.1 / appendix A, built from
Table 3.1 with Jy = 2.326e-1 corrected), in gap coordinates as the Rust
`maglev::bearing::linear_model`, and the lead-lag pre-compensators of
appendix B.

A module, not a script: imported by `loopshape_ref.py` (this directory) and
`../hadamard/hadamard_ref.py`. Dependencies: pip install numpy scipy control
slycot.
"""
import numpy as np, scipy.linalg as sl
import control as ct

m=13.9; Jx=1.348e-2; Jy=2.326e-1; ll=lr=0.13; W=0.55e-3; R=10.7; L=0.285
F1=90.9; F2=22.0; I1=0.63; I2=0.31
A2=np.array([[-1/m-ll**2/Jy, -1/m+ll*lr/Jy],[-1/m+ll*lr/Jy, -1/m-lr**2/Jy]])
A3=-Jx/(Jy*(ll+lr))*np.array([[-ll,ll],[lr,-lr]])
def sub(Fa,Fb,Ia,Ib):
    A4=-2/W*(Fa+Fb)*np.eye(2); A5=2*(Fa/Ia+Fb/Ib)*np.eye(2)
    A=np.zeros((6,6)); A[0:2,2:4]=np.eye(2); A[2:4,0:2]=A2@A4; A[2:4,4:6]=A2@A5; A[4:6,4:6]=-R/L*np.eye(2)
    return A
Av=sub(F1,F2,I1,I2); Ah=sub(F2,F2,I2,I2)
Ap=np.zeros((6,6)); Ap[2:4,2:4]=A3
Bs=np.zeros((6,2)); Bs[4:6,:]=np.eye(2)/L
Cs=np.zeros((2,6)); Cs[:,0:2]=np.eye(2)
def plant(p):
    A=np.block([[Av,p*Ap],[-p*Ap,Ah]]); B=sl.block_diag(Bs,Bs); C=sl.block_diag(Cs,Cs)
    return A,B,C,np.zeros((4,4))
def lead(k,zhz,phz):
    z=2*np.pi*np.array(zhz); p=2*np.pi*np.array(phz)
    num=k*np.prod(p)/np.prod(z)*np.poly(-z); den=np.poly(-p)
    return ct.tf(num,den)

"""How far a mixed MO-LQR fragment's action is from the optimal action at its mixed preference
and state (docs/results/README.md, "lqr-mixup-cpu"). Mixup (paper eq. 5-6) forms
λ·(ω¹, x¹, a¹) + (1 − λ)·(ω², x², a²); the dynamics x' = x + u are linear, but the optimal
gain K(ω) is not, so the mixed action is not −K(ω_mix) x_mix. Needs numpy only.

    python3 scripts/lqr-mixup-label-error.py
"""
import numpy as np
rng=np.random.default_rng(0)
n=2; T=50
Q=[np.diag([0.9 if j==i else 0.1 for j in range(n)]) for i in range(n)]
R=[np.diag([0.1 if j==i else 0.9 for j in range(n)]) for i in range(n)]
def gains(w):
    Qw=sum(wi*q for wi,q in zip(w,Q)); Rw=sum(wi*r for wi,r in zip(w,R))
    P=Qw.copy(); Ks=[None]*T
    # finite horizon, x'=x+u, cost x'Qx + u'Ru at each step (state before the step)
    P=np.zeros((n,n))
    for t in reversed(range(T)):
        K=np.linalg.solve(Rw+P, P)   # u=-Kx minimises u'Ru + (x+u)'P(x+u)
        Ks[t]=K
        P=Qw+K.T@Rw@K+(np.eye(n)-K).T@P@(np.eye(n)-K)
    return Ks
def traj(w):
    Ks=gains(w); x=np.full(n,10.0); xs=[];us=[]
    for t in range(T):
        u=-Ks[t]@x; xs.append(x.copy()); us.append(u); x=x+u
    return np.array(xs),np.array(us)
for lam0 in [0.2, 0.0]:
  for region in ['all','lacking [0.4,0.6]']:
    errs=[];mags=[]
    for _ in range(3000):
        w1=rng.uniform(); w2=rng.uniform()
        if region!='all':
            # parents from both sides of the gap, as mixup must do to fill it
            w1=rng.uniform(0,0.4); w2=rng.uniform(0.6,1)
        lam=rng.uniform(-lam0,1+lam0)
        W1=np.array([w1,1-w1]);W2=np.array([w2,1-w2]);W=lam*W1+(1-lam)*W2
        if region!='all' and not (0.4<=W[0]<=0.6): continue
        if W.min()<0: continue   # outside the simplex: no optimum to compare with
        X1,U1=traj(W1);X2,U2=traj(W2); t1,t2=rng.integers(0,T-8,2)
        x=lam*X1[t1]+(1-lam)*X2[t2]; u=lam*U1[t1]+(1-lam)*U2[t2]
        ustar=-gains(W)[min(t1,t2)]@x
        errs.append(np.linalg.norm(u-ustar)); mags.append(np.linalg.norm(ustar))
    print(f"lambda0 {lam0} parents {region}: n={len(errs)} mean |u_mix - u*(w_mix, x_mix)| = {np.mean(errs):.3f}, mean |u*| = {np.mean(mags):.3f}, median rel {np.median(np.array(errs)/np.maximum(mags,1e-9)):.3f}")
print("behaviour noise: std 0.3 per action dimension -> mean norm", round(0.3*np.sqrt(np.pi/2)*1.0,3))

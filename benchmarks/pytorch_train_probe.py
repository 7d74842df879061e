#!/usr/bin/env python3
"""Training probe with the PyTorch mirror of our U-Net (benchmarks/pytorch_unet.py), for comparison only.

Trains the mirror with the ε-loss of crates/diffusion (cosine schedule, K = 20, s_0 inpainted and
left out of the loss, a quarter of the return conditions blocked, Adam lr 2e-4, batch 256, horizon
32, min-max scaling, no mixup, live weights) on a native .safetensors dataset, then prints the
ε error on the action channels at a few diffusion steps. It answers whether a training problem is
ours or the architecture's (docs/results/README.md, "How DiffMORL's MuJoCo settings were found"):

    /tmp/torchbench/bin/python benchmarks/pytorch_train_probe.py DATA.safetensors STEPS [THREADS]

Fragments are the windows that fit inside a trajectory (no end padding), a simplification.
"""
import json
import os
import struct
import sys
import time

import numpy as np, torch, torch.nn.functional as F
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import pytorch_unet as pu
torch.manual_seed(0); np.random.seed(0)
torch.set_num_threads(int(sys.argv[3]) if len(sys.argv) > 3 else 2)
p = sys.argv[1]; steps = int(sys.argv[2])
b = open(p, 'rb').read(); n = struct.unpack('<Q', b[:8])[0]; h = json.loads(b[8:8+n]); base = 8+n
dt = {'F32': np.float32, 'F64': np.float64, 'I64': np.int64, 'U8': np.uint8}
d = {}
for k, v in h.items():
    if k == '__metadata__': continue
    s, e = v['data_offsets']; d[k] = np.frombuffer(b[base+s:base+e], dtype=dt[v['dtype']]).reshape(v['shape'])
o, a, off, pref = d['observations'], d['actions'], d['offsets'], d['preferences']
def unit(x):
    lo, hi = x.min(0), x.max(0); half = np.where(hi-lo > 1e-12, (hi-lo)/2, 1); return (x-(lo+hi)/2)/half
rows = np.concatenate([unit(o), unit(a)], 1).astype(np.float32)
H = 32
starts, trajof = [], []
for i in range(len(off)-1):
    for s in range(off[i], off[i+1]-H+1): starts.append(s); trajof.append(i)
starts = np.array(starts); trajof = np.array(trajof)
rets = np.stack([d['raw_rewards'][off[i]:off[i+1]].sum(0) for i in range(len(off)-1)])
rn = rets / rets.max(0)
cfg = pu.config(32, (1, 2, 4)); net = pu.TemporalUnet(cfg)
ac = torch.tensor(pu.cosine_alphas_cumprod(), dtype=torch.float32)
opt = torch.optim.Adam(net.parameters(), lr=2e-4)
OBS = o.shape[1]
def batch(B, rng):
    idx = rng.integers(0, len(starts), B)
    x = np.stack([rows[s:s+H] for s in starts[idx]])
    w = pref[trajof[idx]].astype(np.float32); wr = (w * rn[trajof[idx]]).astype(np.float32)
    return torch.from_numpy(x), torch.from_numpy(w), torch.from_numpy(wr)
def fwd(x0, w, wr, t, eps, mask):
    xt = ac[t].sqrt()[:, None, None] * x0 + (1 - ac[t]).sqrt()[:, None, None] * eps
    xt[:, 0, :OBS] = x0[:, 0, :OBS]
    return net(xt, t, w, wr, mask)
wt = torch.ones(H, 23); wt[0, :OBS] = 0
rng = np.random.default_rng(0); t0 = time.time()
for step in range(steps):
    x0, w, wr = batch(256, rng)
    t = torch.randint(0, 20, (256,)); eps = torch.randn_like(x0); mask = (torch.rand(256) >= 0.25).float()
    loss = ((fwd(x0, w, wr, t, eps, mask) - eps) ** 2 * wt).mean()
    opt.zero_grad(); loss.backward(); opt.step()
    if (step + 1) % 250 == 0: print(step + 1, round(loss.item(), 4), f'{(step+1)/(time.time()-t0):.1f} steps/s', flush=True)
with torch.no_grad():
    x0, w, wr = batch(256, np.random.default_rng(7))
    for t_ in [0, 5, 10, 15, 19]:
        t = torch.full((256,), t_); eps = torch.randn_like(x0)
        e = fwd(x0, w, wr, t, eps, torch.ones(256))
        print('t', t_, 'eps_mse(actions)', round(((e - eps)[:, :, OBS:] ** 2).mean().item(), 4), 'all', round(((e-eps)**2*wt).mean().item(), 4))

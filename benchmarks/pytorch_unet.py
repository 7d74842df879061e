#!/usr/bin/env python3
"""PyTorch mirror of diffmorl's temporal U-Net (crates/nets/src/unet.rs), for speed comparison.

Same layers, sizes, order, initialisation rule and parameter names (state_dict keys equal the
Rust var-store names, e.g. ``down.0.res0.block0.conv.weight``), so:

* timings: forward at batch 1002 (501 preferences x {conditional, null} pass of classifier-free
  guidance) under no_grad, and a training step at batch 256 (MSE + Adam 2e-4, a quarter of the
  return conditions blocked), horizon 32, 23 channels, for dim 32 mults (1,2,4) and dim 128 mults
  (1,4,8); median and minimum of 5 timed calls after 2 warm-up calls (the minimum because on a
  busy 2-core machine single calls get inflated many times over when OpenMP threads are
  descheduled). Output: one JSON line per network, in
  the format of ``cargo run --release -p diffmorl-nets --example bench_unet``.
* ``--check FILE.safetensors``: loads the weights, inputs and output written by
  ``bench_unet export FILE.safetensors [pc]`` (config in FILE.safetensors.json) and recomputes the
  output; a tiny difference shows the two implementations compute the same function.

Requirements: torch (2.11.0 is what tch 0.24 links) and torch's pure-Python dependencies
(typing_extensions, sympy, networkx, jinja2, fsspec, filelock). No other package: safetensors
files are parsed by hand below. The project's ``.venv`` holds torch installed with ``--no-deps``
(only the shared libraries for tch matter there), so ``import torch`` fails in it; also ``import
torch`` loads ``libtorch_python``, which needs the CUDA libraries (cuDNN, cuBLAS...) of the
default CUDA wheel. Use a separate environment, e.g.::

    python3 -m venv /tmp/torchbench && /tmp/torchbench/bin/pip install torch==2.11.0
    /tmp/torchbench/bin/python benchmarks/pytorch_unet.py [--threads 2] [--only small|paper]

(the CPU-only wheel from download.pytorch.org/whl/cpu is smaller and has the same CPU kernels).
"""

import argparse
import json
import math
import statistics
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


def mish_aten(x):
    return F.mish(x)


def mish_formula(x):
    """Mish as x * (n / (n + 2)) with n = e^min(x,20) (e^min(x,20) + 2): the formula of diffmorl's
    fused inference Mish (crates/nets/src/activation.rs), here as eager ops (in place under
    no_grad), i.e. what plain PyTorch gets from the same idea without a custom kernel."""
    if torch.is_grad_enabled():
        e = torch.exp(x.clamp(max=20.0))
        n = e * (e + 2.0)
        return x * (n / (n + 2.0))
    e = x.clamp(max=20.0).exp_()
    n = e.add(2.0).mul_(e)
    return n.div_(n + 2.0).mul_(x)


mish = mish_aten
TRIM_PADDING = False


def same_conv1d(conv, x):
    """diffmorl's `same_conv1d` (crates/nets/src/unet.rs): the padded stride-1 convolution without
    the taps that only meet padding on a sequence shorter than k/2 + 1 (a matrix product at
    length 1)."""
    length, pad = x.shape[-1], conv.kernel_size[0] // 2
    if length > pad:
        return conv(x)
    reach = length - 1
    taps = conv.weight[:, :, pad - reach: pad + reach + 1]
    if reach == 0:
        return F.linear(x.squeeze(-1), taps.squeeze(-1), conv.bias).unsqueeze(-1)
    return F.conv1d(x, taps, conv.bias, padding=reach)


class Mlp2(nn.Module):
    """Linear -> Mish -> Linear (every condition encoder)."""

    def __init__(self, i, hidden, o):
        super().__init__()
        self.lin0 = nn.Linear(i, hidden)
        self.lin1 = nn.Linear(hidden, o)

    def forward(self, x):
        return self.lin1(mish(self.lin0(x)))


class Conv1dBlock(nn.Module):
    def __init__(self, i, o, k, groups):
        super().__init__()
        self.conv = nn.Conv1d(i, o, k, padding=k // 2)
        self.norm = nn.GroupNorm(groups, o)

    def forward(self, x):
        return mish(self.norm(same_conv1d(self.conv, x) if TRIM_PADDING else self.conv(x)))


class ResBlock(nn.Module):
    def __init__(self, i, o, embed, k, groups):
        super().__init__()
        self.block0 = Conv1dBlock(i, o, k, groups)
        self.block1 = Conv1dBlock(o, o, k, groups)
        self.emb = nn.Linear(embed, o)
        self.res_conv = nn.Conv1d(i, o, 1) if i != o else None

    def forward(self, x, emb_act):
        h = self.block0(x) + self.emb(emb_act)[:, :, None]
        h = self.block1(h)
        return h + (self.res_conv(x) if self.res_conv is not None else x)


class DownLevel(nn.Module):
    def __init__(self, i, o, embed, k, groups, last):
        super().__init__()
        self.res0 = ResBlock(i, o, embed, k, groups)
        self.res1 = ResBlock(o, o, embed, k, groups)
        self.downsample = None if last else nn.Conv1d(o, o, 3, stride=2, padding=1)


class Mid(nn.Module):
    def __init__(self, c, embed, k, groups):
        super().__init__()
        self.res0 = ResBlock(c, c, embed, k, groups)
        self.res1 = ResBlock(c, c, embed, k, groups)


class UpLevel(nn.Module):
    def __init__(self, i, o, embed, k, groups):
        super().__init__()
        self.res0 = ResBlock(2 * o, i, embed, k, groups)
        self.res1 = ResBlock(i, i, embed, k, groups)
        self.upsample = nn.ConvTranspose1d(i, i, 4, stride=2, padding=1)


def sinusoidal_embedding(t, dim):
    half = dim // 2
    scale = math.log(10000.0) / (half - 1)
    freqs = torch.exp(torch.arange(half, device=t.device, dtype=torch.float32) * -scale)
    args = t.float()[:, None] * freqs[None, :]
    return torch.cat([args.sin(), args.cos()], dim=1)


class TemporalUnet(nn.Module):
    """See crates/nets/src/unet.rs for the architecture; cfg uses the UnetConfig field names."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        dim, k, g = cfg["dim"], cfg["kernel_size"], cfg["norm_groups"]
        n_obj = cfg["n_objectives"]
        self.ipe = cfg["condition_mode"] == "ipe"
        n_emb = 1 + int(self.ipe) + int(cfg["return_condition"])
        embed = n_emb * dim
        self.time_mlp = Mlp2(dim, 4 * dim, dim)
        self.pref_enc = Mlp2(n_obj, dim, dim) if self.ipe else None
        if cfg["return_condition"]:
            self.ret_null = nn.Parameter(torch.zeros(dim))
            self.ret_enc = Mlp2(n_obj, dim, dim)
        else:
            self.ret_null = None
            self.ret_enc = None
        self.cond_mlp = Mlp2(embed, 4 * dim, embed)
        c_in = cfg["transition_dim"] + (0 if self.ipe else n_obj)
        dims = [c_in] + [dim * m for m in cfg["dim_mults"]]
        in_out = list(zip(dims[:-1], dims[1:]))
        self.down = nn.ModuleList(
            [DownLevel(i, o, embed, k, g, last=l == len(in_out) - 1) for l, (i, o) in enumerate(in_out)]
        )
        self.mid = Mid(dims[-1], embed, k, g)
        self.up = nn.ModuleList([UpLevel(i, o, embed, k, g) for i, o in reversed(in_out[1:])])
        self.final_block = Conv1dBlock(dims[1], dim, k, g)
        self.final_conv = nn.Conv1d(dim, cfg["transition_dim"], 1)

    def forward(self, x, t, preference, weighted_return, return_mask):
        if not self.ipe:
            b, h, _ = x.shape
            x = torch.cat([x, preference[:, None, :].expand(b, h, preference.shape[1])], dim=2)
        h = x.permute(0, 2, 1)
        parts = [self.time_mlp(sinusoidal_embedding(t, self.cfg["dim"]))]
        if self.pref_enc is not None:
            parts.append(self.pref_enc(preference))
        if self.ret_enc is not None:
            r = self.ret_enc(weighted_return)
            parts.append(torch.where(return_mask.gt(0.5)[:, None], r, self.ret_null[None, :]))
        emb_act = mish(self.cond_mlp(torch.cat(parts, dim=1)))
        skips = []
        for level in self.down:
            h = level.res1(level.res0(h, emb_act), emb_act)
            skips.append(h)
            if level.downsample is not None:
                h = level.downsample(h)
        h = self.mid.res1(self.mid.res0(h, emb_act), emb_act)
        for level in self.up:
            h = torch.cat([h, skips.pop()], dim=1)
            h = level.res1(level.res0(h, emb_act), emb_act)
            h = level.upsample(h)
        return self.final_conv(self.final_block(h)).permute(0, 2, 1)


def config(dim, mults, mode="ipe", horizon=32):
    return dict(horizon=horizon, transition_dim=23, n_objectives=2, dim=dim, dim_mults=list(mults),
                kernel_size=5, norm_groups=8, condition_mode=mode, return_condition=True)


def random_inputs(cfg, b, device):
    x = torch.randn(b, cfg["horizon"], cfg["transition_dim"], device=device)
    t = torch.randint(0, 20, (b,), device=device)
    w = torch.rand(b, cfg["n_objectives"], device=device)
    w = w / w.sum(1, keepdim=True)
    wr = w * torch.rand(b, cfg["n_objectives"], device=device)
    mask = (torch.rand(b, device=device) >= 0.25).float()
    return x, t, w, wr, mask


def time_ms(f, warmup, reps, device):
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    for _ in range(warmup):
        f()
    sync()
    ts = []
    for _ in range(max(reps, 1)):
        t0 = time.perf_counter()
        f()
        sync()
        ts.append((time.perf_counter() - t0) * 1e3)
    ts.sort()
    return ts[len(ts) // 2], ts[0]


def full_training_step(net, opt, cfg, device, train_batch=256):
    """The full training step of `diffmorl bench train`: batch 256 + 128 mixup rows, a quarter
    of the return conditions dropped, Adam and an EMA of the weights (no data pipeline: the
    batch is drawn once). The step calls ``lap(phase)`` after each phase."""
    big = random_inputs(cfg, train_batch + train_batch // 2, device)
    target = torch.randn_like(big[0])
    ema = [p.detach().clone() for p in net.parameters()]

    def step(lap=lambda phase: None):
        loss = F.mse_loss(net(*big), target)
        lap("forward")
        opt.zero_grad()
        loss.backward()
        lap("backward")
        opt.step()
        lap("adam")
        with torch.no_grad():
            torch._foreach_lerp_(ema, [p.detach() for p in net.parameters()], 1.0 - 0.995)
        lap("ema")

    return step


def train_phases(cfg, device, train_batch=256, warmup=1, reps=2):
    """``full_training_step`` with the time of each phase, as ``diffmorl bench train`` prints
    them: forward (the loss), backward (zeroing the gradients and back-propagation), Adam, EMA;
    means in ms over ``reps`` steps after ``warmup``."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    net = TemporalUnet(cfg).to(device)
    opt = torch.optim.Adam(net.parameters(), lr=2e-4)
    step = full_training_step(net, opt, cfg, device, train_batch)
    phases = dict(forward=0.0, backward=0.0, adam=0.0, ema=0.0)
    steps = []
    for i in range(warmup + max(reps, 1)):
        laps = {}

        def lap(phase):
            sync()
            laps[phase] = time.perf_counter()

        sync(); t0 = time.perf_counter()
        step(lap)
        if i >= warmup:
            steps.append((laps["ema"] - t0) * 1e3)
            for name, a, b in zip(phases, [t0] + list(laps.values()), laps.values()):
                phases[name] += (b - a) * 1e3 / max(reps, 1)
    steps.sort()
    return dict(impl="pytorch", dim=cfg["dim"], mults=cfg["dim_mults"], horizon=cfg["horizon"],
                params=sum(p.numel() for p in net.parameters()), rows=train_batch + train_batch // 2,
                full_train_step_ms=round(steps[len(steps) // 2], 1), steps=len(steps),
                phases_ms={k: round(v, 1) for k, v in phases.items()},
                threads=torch.get_num_threads(), torch=torch.__version__)


def bench(cfg, device, forward_batch=1002, train_batch=256, warmup=2, reps=5):
    net = TemporalUnet(cfg).to(device)
    params = sum(p.numel() for p in net.parameters())
    inputs = random_inputs(cfg, forward_batch, device)
    with torch.no_grad():
        forward_ms, forward_min = time_ms(lambda: net(*inputs), warmup, reps, device)
    inputs = random_inputs(cfg, train_batch, device)
    target = torch.randn_like(inputs[0])
    opt = torch.optim.Adam(net.parameters(), lr=2e-4)

    def step():
        loss = F.mse_loss(net(*inputs), target)
        opt.zero_grad()
        loss.backward()
        opt.step()

    train_ms, train_min = time_ms(step, warmup, reps, device)

    full_step = full_training_step(net, opt, cfg, device, train_batch)
    full_ms, full_min = time_ms(full_step, warmup, reps, device)

    # One plan for 501 preferences (`diffmorl bench planner`).
    n = forward_batch // 2
    w = torch.rand(n, cfg["n_objectives"], device=device)
    w = w / w.sum(1, keepdim=True)
    wr = w * 0.9
    state = torch.rand(n, 17, device=device) * 2 - 1
    with torch.no_grad():
        plan_ms, plan_min = time_ms(lambda: plan(net, cfg, w, wr, state), 1, max(reps // 2, 1), device)
    return dict(impl="pytorch", dim=cfg["dim"], mults=cfg["dim_mults"], params=params,
                full_train_step_ms=round(full_ms, 1), full_train_step_min_ms=round(full_min, 1),
                plan_501_ms=round(plan_ms, 1), plan_501_min_ms=round(plan_min, 1),
                forward_batch=forward_batch, forward_ms=round(forward_ms, 1),
                forward_min_ms=round(forward_min, 1), train_batch=train_batch,
                train_step_ms=round(train_ms, 1), train_step_min_ms=round(train_min, 1), threads=torch.get_num_threads(), device=str(device),
                horizon=cfg["horizon"], mish=mish.__name__, trim_padding=TRIM_PADDING, torch=torch.__version__)


def cosine_alphas_cumprod(k=20, s=0.008, max_beta=0.999):
    """The cosine schedule of crates/diffusion/src/schedule.rs (Diffuser's cosine_beta_schedule)."""
    f = lambda u: math.cos((u + s) / (1 + s) * math.pi / 2) ** 2
    out, ac = [], 1.0
    for t in range(k):
        ac *= 1.0 - min(max(1.0 - f((t + 1) / k) / f(t / k), 0.0), max_beta)
        out.append(ac)
    return out


def ddim_coefficients(k=20, steps=8):
    """(t, sqrt(1/ac), sqrt(1/ac - 1), a, b, last) per step, noisiest first: the trailing
    spacing and eta = 0 update of crates/diffusion/src/sampler.rs."""
    ac = cosine_alphas_cumprod(k)
    taus = [round((j + 1) * k / steps) - 1 for j in range(steps)]
    out = []
    for i in reversed(range(len(taus))):
        t = taus[i]
        if i == 0:
            a, b = 1.0, 0.0
        else:
            at, as_ = ac[t], ac[taus[i - 1]]
            b = math.sqrt(max(1.0 - as_, 0.0)) / math.sqrt(1.0 - at)
            a = math.sqrt(as_) - b * math.sqrt(at)
        out.append((t, math.sqrt(1.0 / ac[t]), math.sqrt(1.0 / ac[t] - 1.0), a, b, i == 0))
    return out


def plan(net, cfg, w, wr, state, guidance=1.2, temperature=0.5, steps=8):
    """One guided DDIM plan for len(w) preferences, as DiffmorlPlanner does: the network sees
    [conditional; null] stacked (2B rows), x0 clipped to [-1, 1], s_0 inpainted after every step."""
    b, obs = state.shape[0], state.shape[1]
    x = torch.randn(b, cfg["horizon"], cfg["transition_dim"], device=state.device) * temperature
    x[:, 0, :obs] = state
    w2, wr2 = torch.cat([w, w]), torch.cat([wr, wr])
    mask2 = torch.cat([torch.ones(b, device=state.device), torch.zeros(b, device=state.device)])
    for t, c_xt, c_eps, a, bb, last in ddim_coefficients(steps=steps):
        tt = torch.full((2 * b,), t, dtype=torch.int64, device=state.device)
        e = net(torch.cat([x, x]), tt, w2, wr2, mask2)
        eps = torch.lerp(e[b:], e[:b], guidance)
        x0 = (x * c_xt - eps * c_eps).clamp_(-1.0, 1.0)
        x = x0 if last else x0 * a + x * bb
        x[:, 0, :obs] = state
    return x[:, 0, obs:].cpu()


def read_safetensors(path):
    """Minimal safetensors reader (8-byte little-endian header length, JSON header, raw data)."""
    dtypes = {"F32": torch.float32, "F64": torch.float64, "I64": torch.int64, "I32": torch.int32,
              "F16": torch.float16, "BF16": torch.bfloat16, "BOOL": torch.bool, "U8": torch.uint8}
    with open(path, "rb") as f:
        data = f.read()
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8:8 + n])
    base = 8 + n
    out = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        start, end = info["data_offsets"]
        dtype = dtypes[info["dtype"]]
        if end == start:
            out[name] = torch.empty(info["shape"], dtype=dtype)
        else:
            buf = bytearray(data[base + start:base + end])
            out[name] = torch.frombuffer(buf, dtype=dtype).reshape(info["shape"]).clone()
    return out


def check(path):
    with open(path + ".json") as f:
        cfg = json.load(f)
    tensors = read_safetensors(path)
    weights = {k: v for k, v in tensors.items() if not k.startswith(("input.", "output."))}
    net = TemporalUnet(cfg)
    net.load_state_dict(weights, strict=True)  # every Rust name matches a PyTorch name and back
    with torch.no_grad():
        eps = net(tensors["input.x"], tensors["input.t"], tensors["input.preference"],
                  tensors["input.weighted_return"], tensors["input.return_mask"])
    ref = tensors["output.eps"]
    diff = (eps - ref).abs().max().item()
    print(json.dumps(dict(check=path, mode=cfg["condition_mode"], tensors=len(weights),
                          max_abs_diff=diff, max_abs_output=ref.abs().max().item())))
    return diff < 1e-4


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    ap.add_argument("--only", choices=["small", "paper"], default=None)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--horizon", type=int, default=32, help="planning horizon (the MuJoCo cpu configs use 4)")
    ap.add_argument("--mish", choices=["aten", "formula"], default="aten",
                    help="aten: F.mish (as Decision Diffuser); formula: x*(n/(n+2)), n=e^x(e^x+2), "
                         "the formula diffmorl's fused inference Mish uses, as eager PyTorch ops")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--phases", action="store_true",
                    help="time only the full training step, phase by phase (--reps steps after one warm-up)")
    ap.add_argument("--check", metavar="FILE.safetensors", help="compare with a Rust export instead of timing")
    ap.add_argument("--trim-padding", action="store_true",
                    help="drop the kernel taps that only meet padding, as diffmorl's same_conv1d does")
    args = ap.parse_args()
    if args.check:
        sys.exit(0 if check(args.check) else 1)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    device = torch.device(args.device)
    configs = []
    global mish, TRIM_PADDING
    if args.mish == "formula":
        mish = mish_formula
    TRIM_PADDING = args.trim_padding
    if args.only != "paper":
        configs.append(config(32, (1, 2, 4), horizon=args.horizon))
    if args.only != "small":
        configs.append(config(128, (1, 4, 8), horizon=args.horizon))
    for cfg in configs:
        if args.phases:
            print(json.dumps(train_phases(cfg, device, reps=args.reps)), flush=True)
        else:
            print(json.dumps(bench(cfg, device, reps=args.reps)), flush=True)


if __name__ == "__main__":
    main()

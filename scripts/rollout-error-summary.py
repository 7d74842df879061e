#!/usr/bin/env python3
"""Summarise `diffmorl diagnose rollout-error --json` files by region of ω0.

Usage: scripts/rollout-error-summary.py [--range LO HI] FILE.json ...

For each file, the preferences below, inside and above the data's ω0 range (default
[0.3213, 0.5644], the preference range of MO-Hopper-v2's D4MORL expert data): how many
there are, how many episodes ended before 500 steps, the mean episode length and the mean
normalised action error against the expert over each episode's first and last 20 steps
(docs/results/diffmorl-diagnosis.md).
"""
import json
import sys

args = sys.argv[1:]
lo, hi = 0.3213, 0.5644
if args[:1] == ["--range"]:
    lo, hi, args = float(args[1]), float(args[2]), args[3:]
if not args:
    sys.exit(__doc__)
eps = 1e-4
for f in args:
    rows = json.load(open(f))["rows"]
    out = []
    for name, sel in [
        ("below", lambda w: w < lo - eps),
        ("in", lambda w: lo - eps <= w <= hi + eps),
        ("above", lambda w: w > hi + eps),
    ]:
        r = [x for x in rows if sel(x["preference"][0])]
        if not r:
            continue
        m = lambda k: sum(x[k] for x in r) / len(r)
        out.append(
            f"{name}: n {len(r)} ended early {sum(1 for x in r if x['steps'] < 500)} "
            f"steps {m('steps'):.0f} first-20 {m('nmse_first'):.3f} last-20 {m('nmse_last'):.3f}"
        )
    print(f"{f}: " + " | ".join(out))

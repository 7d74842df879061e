#!/usr/bin/env python3
"""Summarises `diffmorl eval --seeds N` results laid out as ROOT/<dataset>/<method>/seed-<s>/results.json.

Prints one Markdown row per (dataset, method): the HV of each training seed (the mean over its
evaluation seeds), the mean and standard error over every (training, evaluation) seed pair, and
the mean and standard error over the training seeds. Used by docs/results/diffmorl-diagnosis.md.

With --regions (two objectives), a second table splits the preference grid into the data's
preference range (the results' kinds in_distribution and interpolation) and the preferences
outside it (extrapolation): the HV of the in-range points alone and the mean summed return
G0 + G1 in each part, means over training seeds of the means over evaluation seeds.

    python3 scripts/eval-seeds-summary.py ROOT [--regions]
"""
import json
import os
import statistics as st
import sys

args = [a for a in sys.argv[1:] if a != "--regions"]
if len(args) != 1:
    sys.exit(__doc__)
root = args[0]
regions = "--regions" in sys.argv[1:]
print("| data | method | HV per training seed (mean over its evaluation seeds) | mean ± s.e. over all runs × seeds | mean ± s.e. over training seeds |")
print("|---|---|---|---|---|")
for d in sorted(os.listdir(root)):
    for m in sorted(os.listdir(os.path.join(root, d))):
        runs, pairs = [], []
        for s in sorted(os.listdir(os.path.join(root, d, m))):
            p = os.path.join(root, d, m, s, "results.json")
            if not os.path.exists(p):
                continue
            r = json.load(open(p))
            runs.append(r["hv"]["mean"])
            pairs += [x["hv"] for x in r["seeds"]]
        if not runs:
            continue
        se = lambda v: st.stdev(v) / len(v) ** 0.5 if len(v) > 1 else float("nan")
        print(f"| {d} | {m} | {', '.join(f'{x:.3g}' for x in runs)} | "
              f"{st.mean(pairs):.3g} ± {se(pairs):.2g} | {st.mean(runs):.3g} ± {se(runs):.2g} |")


def hv2(points):
    """Hypervolume of 2-D points against the origin (points with a negative coordinate dropped)."""
    pts = sorted((p for p in points if p[0] >= 0 and p[1] >= 0), key=lambda p: -p[0])
    total, best = 0.0, 0.0
    for x, y in pts:
        if y > best:
            total += x * (y - best)
            best = y
    return total


if regions:
    print()
    print("| data | method | HV of the in-range preferences | mean G0 + G1, in range | mean G0 + G1, outside the data's range | preferences in range / outside |")
    print("|---|---|---|---|---|---|")
    for d in sorted(os.listdir(root)):
        for m in sorted(os.listdir(os.path.join(root, d))):
            hv_in, g_in, g_out, counts = [], [], [], None
            for s in sorted(os.listdir(os.path.join(root, d, m))):
                p = os.path.join(root, d, m, s, "results.json")
                if not os.path.exists(p):
                    continue
                r = json.load(open(p))
                inside = [k != "extrapolation" for k in r["kinds"]]
                counts = (sum(inside), len(inside) - sum(inside))
                seeds = r["seeds"]
                hv_in.append(st.mean(hv2([x for x, i in zip(e["returns"], inside) if i]) for e in seeds))
                total = lambda want: st.mean(
                    st.mean(sum(x) for x, i in zip(e["returns"], inside) if i == want) for e in seeds)
                g_in.append(total(True))
                if counts[1]:
                    g_out.append(total(False))
            if not hv_in:
                continue
            out = f"{st.mean(g_out):.0f}" if g_out else "–"
            print(f"| {d} | {m} | {st.mean(hv_in):.3g} | {st.mean(g_in):.0f} | {out} | {counts[0]} / {counts[1]} |")


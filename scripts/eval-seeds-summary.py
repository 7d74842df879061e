#!/usr/bin/env python3
"""Summarises `diffmorl eval --seeds N` results laid out as ROOT/<dataset>/<method>/seed-<s>/results.json.

Prints one Markdown row per (dataset, method): the HV of each training seed (the mean over its
evaluation seeds), the mean and standard error over every (training, evaluation) seed pair, and
the mean and standard error over the training seeds. Used by docs/results/diffmorl-diagnosis.md.

    python3 scripts/eval-seeds-summary.py ROOT
"""
import json
import os
import statistics as st
import sys

if len(sys.argv) != 2:
    sys.exit(__doc__)
root = sys.argv[1]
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

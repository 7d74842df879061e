#!/usr/bin/env python3
"""Per-preference utility of evaluations, inside and outside the training data's ω range.

Usage: scripts/per-preference-summary.py [--mean] EVAL_DIR_OR_RESULTS_JSON ...
       scripts/per-preference-summary.py --rollouts [--range LO HI] ROLLOUT_ERROR.json ...

For each `diffmorl eval` results directory (or its results.json): HV, and the utility
U(ω) = ω·G / max over the training data's front of ω·p (the HV reference point is 0 on every
D4MORL task) averaged over the evaluation seeds' returns: its mean, 10th percentile (numpy's
linear interpolation) and minimum over the grid, and the same over the preferences inside
the data's per-objective range and outside it (docs/results/diffmorl-per-preference.md).
With --mean, one line more: each number's mean ± standard error over the files given (e.g.
the training seeds of one setting).

With --rollouts, for each `diffmorl diagnose rollout-error --json` file: per region (inside,
outside the range), the preferences whose episode fell (ended before 500 steps), the mean
episode length, the action error against the PGMORL expert (NMSE) and, for planners, the
planned next state's error against the state reached.
"""
import json
import sys

import numpy as np


def utility(path):
    """Prints one evaluation's line; returns its numbers for --mean."""
    if not path.endswith(".json"):
        path = path.rstrip("/") + "/results.json"
    r = json.load(open(path))
    s = r["setup"]
    prefs, front = np.array(s["prefs"]), np.array(s["dataset_front"])
    z = np.array(s.get("hv_reference", [0.0] * prefs.shape[1]))
    g = np.mean([np.array(x["returns"]) for x in r["seeds"]], 0)
    u = ((prefs * (g - z)).sum(1)) / ((prefs @ (front - z).T).max(1))
    lo, hi = np.array(s["region"]["pref_min"]), np.array(s["region"]["pref_max"])
    inside = np.all((prefs >= lo - 1e-9) & (prefs <= hi + 1e-9), 1)

    def stats(v):
        if len(v) == 0:
            return "–"
        return f"{v.mean():.3f} / {np.percentile(v, 10):.3f} / {v.min():.3f}"

    print(
        f"{path}: HV {r['hv']['mean']:.4g} | U mean / p10 / min: all {stats(u)} | "
        f"inside the range ({inside.sum()}) {stats(u[inside])} | outside ({(~inside).sum()}) {stats(u[~inside])}"
    )
    part = lambda v, f: f(v) if len(v) else np.nan
    return [
        r["hv"]["mean"],
        u.mean(),
        np.percentile(u, 10),
        u.min(),
        part(u[inside], np.mean),
        part(u[~inside], np.mean),
    ]


def rollouts(path, lo, hi):
    rows = json.load(open(path))["rows"]
    out = []
    for name, sel in [("inside", lambda w: lo - 1e-9 <= w <= hi + 1e-9), ("outside", lambda w: not (lo - 1e-9 <= w <= hi + 1e-9))]:
        r = [x for x in rows if sel(x["preference"][0])]
        if not r:
            continue
        m = lambda k: np.mean([x[k] for x in r if x.get(k) is not None]) if any(x.get(k) is not None for x in r) else float("nan")
        out.append(
            f"{name}: {sum(1 for x in r if x['steps'] < 500)}/{len(r)} fell, length {m('steps'):.0f}, "
            f"action NMSE {m('nmse'):.3f}, planned next state NMSE {m('planned_next_nmse'):.4f}"
        )
    print(f"{path}: " + " | ".join(out))


args = sys.argv[1:]
if not args:
    sys.exit(__doc__)
if args[0] == "--rollouts":
    # The ω0 range comes from --range LO HI or defaults to the whole simplex.
    lo, hi, files = 0.0, 1.0, args[1:]
    if files[:1] == ["--range"]:
        lo, hi, files = float(files[1]), float(files[2]), files[3:]
    for f in files:
        rollouts(f, lo, hi)
else:
    mean = args[0] == "--mean"
    rows = np.array([utility(a) for a in (args[1:] if mean else args)])
    if mean:
        n = len(rows)
        m = rows.mean(0)
        se = rows.std(0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros_like(m)
        names = ["HV", "U mean", "U p10", "U min", "U inside", "U outside"]
        print(f"mean over {n}: " + " | ".join(f"{k} {a:.4g} ± {b:.2g}" for k, a, b in zip(names, m, se)))

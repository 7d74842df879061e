#!/usr/bin/env python3
"""How far DiffMORL's planning conditions lie from its training labels.

Usage: scripts/per-preference-labels.py DATASET.safetensors ...   (needs the diffmorl package:
       scripts/python-install.sh)

DiffMORL trains on the labels (ω_τ, ω_τ ⊙ R_τ / R_max) of its trajectories τ (returns
normalised as the planner does: (R − low) / (R_max − low), low = min(0, the smallest
return)). For each of the 51 evaluation preferences ω it plans on ω ⊙ 1 (the paper's eq. 8,
`return_target = unit`) or ω ⊙ R̂(ω) (`return_target = front`, R̂ the normalised return of the
data's best trajectory for ω). Printed per dataset: the data's ω0 range; how many conditions
ω ⊙ 1 exceed every label on some objective; and the median Euclidean distance from each
condition to its nearest label, inside and outside the ω range
(docs/results/diffmorl-per-preference.md).
"""
import sys

import numpy as np

import diffmorl

if len(sys.argv) < 2:
    sys.exit(__doc__)
for path in sys.argv[1:]:
    d = diffmorl.load_dataset(path)
    returns = np.add.reduceat(d.raw_rewards, d.offsets[: len(d.preferences)], axis=0)
    prefs = d.preferences
    low = np.minimum(returns.min(0), 0)
    normalised = (returns - low) / (returns.max(0) - low)
    labels = prefs * normalised
    w0 = np.linspace(0, 1, 51)
    grid = np.stack([w0, 1 - w0], 1)
    inside = (w0 >= prefs[:, 0].min()) & (w0 <= prefs[:, 0].max())

    def nearest_label(conditions):
        return np.sqrt(((conditions[:, None, :] - labels[None]) ** 2).sum(-1)).min(1)

    unit = nearest_label(grid)
    front = nearest_label(grid * normalised[np.argmax(grid @ returns.T, 1)])
    above = (grid > labels.max(0) + 1e-9).any(1)
    med = lambda v: f"{np.median(v):.3f}" if len(v) else "–"
    print(
        f"{path}: ω0 in [{prefs[:, 0].min():.3f}, {prefs[:, 0].max():.3f}]; ω ⊙ 1 above every label "
        f"on some objective at {above.sum()}/51 preferences ({(above & inside).sum()} inside the range); "
        f"median distance to the nearest label, inside / outside the range: "
        f"ω ⊙ 1 {med(unit[inside])} / {med(unit[~inside])}, ω ⊙ R̂(ω) {med(front[inside])} / {med(front[~inside])}"
    )

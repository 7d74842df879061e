#!/usr/bin/env bash
# compare-builds.sh OLD_BINARY NEW_BINARY [OUT]: runs every method briefly on MO-LQR-2obj
# (scripts/compare-builds.toml, about 40 s each on an idle 2-core machine) with both binaries, one
# libtorch thread each, and checks that every cell's training log, returns and HV are
# equal bit for bit (of returns.csv, the columns both builds write). Use it to show that a
# refactor changed no numbers on this machine (floating-point results differ across CPUs
# and thread counts, so compare on one machine).
set -euo pipefail
old=$1; new=$2; out=${3:-$(mktemp -d)}
here=$(cd "$(dirname "$0")" && pwd)
export OMP_NUM_THREADS=1
for side in old new; do
  bin=$old; [ "$side" = new ] && bin=$new
  "$bin" experiment run "$here/compare-builds.toml" --out "$out/$side" 2>&1 | tail -n 1
done
python3 - "$out" <<'PY'
import csv, json, os, sys
out = sys.argv[1]
bad = 0
def returns_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))
def same_returns(a, b):
    # The columns both builds write, by name: a build may add columns (utility came after
    # optimal_distance), which is no change of the numbers the other one wrote.
    ra, rb = returns_csv(a), returns_csv(b)
    common = [k for k in (ra[0] if ra else {}) if k in (rb[0] if rb else {})]
    return len(ra) == len(rb) and all(x[k] == y[k] for x, y in zip(ra, rb) for k in common)
for dp, _, files in os.walk(os.path.join(out, "new", "cells")):
    if "cell.json" not in files:
        continue
    rel = os.path.relpath(dp, os.path.join(out, "new"))
    o = os.path.join(out, "old", rel)
    f = "run/train_log.csv"
    same = open(os.path.join(dp, f), "rb").read() == open(os.path.join(o, f), "rb").read()
    f = "eval/returns.csv"
    same &= same_returns(os.path.join(dp, f), os.path.join(o, f))
    same &= json.load(open(os.path.join(dp, "cell.json")))["hv"] == json.load(open(os.path.join(o, "cell.json")))["hv"]
    print(("same     " if same else "DIFFERENT"), rel)
    bad += not same
sys.exit(1 if bad else 0)
PY

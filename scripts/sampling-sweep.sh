#!/usr/bin/env bash
# Re-evaluates trained DiffMORL runs under other sampling settings (guidance scale, sampler
# temperature, DDIM steps) without retraining, and prints one Markdown row per setting:
# mean over the runs of HV / optimal (MO-LQR), Spearman(ω_i, G_i) and the end preferences'
# distance to the optimum. Used by docs/results/diffmorl-diagnosis.md.
#
#   scripts/sampling-sweep.sh OUT RUN_DIR...
#
# OUT receives one `diffmorl eval` results directory per (setting, run). Settings are the
# lines of SETTINGS below (extra `diffmorl eval` flags); an empty line is the runs' own.
set -euo pipefail
bin=${DIFFMORL:-./target/release/diffmorl}
prefs=${PREFS:-101}
out=$1
shift
SETTINGS=${SETTINGS:-"
--guidance 0
--guidance 1
--guidance 3
--temperature 0
--temperature 1
--steps 20
--steps 20 --temperature 1"}
mkdir -p "$out"
i=0
while IFS= read -r setting; do
  i=$((i + 1))
  for run in "$@"; do
    tag=$(echo "$run" | tr '/' '_')
    dir="$out/s$i/$tag"
    if [ ! -f "$dir/results.json" ]; then
      # shellcheck disable=SC2086
      if ! "$bin" eval --run "$run" --prefs "$prefs" --seeds 1 $setting --out "$dir" >"$out/eval.log" 2>&1; then
        echo "sampling-sweep: diffmorl eval --run $run $setting failed:" >&2
        tail -3 "$out/eval.log" >&2
        exit 1
      fi
    fi
    echo "$setting" > "$out/s$i/setting.txt"
  done
done <<< "$SETTINGS"
python3 - "$out" <<'PY'
import json, os, sys, statistics as st
out = sys.argv[1]
print("| setting | runs | HV / optimal | Spearman ω0–G0 / ω1–G1 | ends ‖G − G_opt‖₂ / span (e0 / e1) |")
print("|---|---|---|---|---|")
for s in sorted((x for x in os.listdir(out) if x[1:].isdigit()), key=lambda x: int(x[1:])):
    d = os.path.join(out, s)
    setting = open(os.path.join(d, "setting.txt")).read().strip() or "(the run's own)"
    hv, rho, ends = [], [], []
    for run in sorted(os.listdir(d)):
        p = os.path.join(d, run, "results.json")
        if not os.path.exists(p):
            continue
        r = json.load(open(p))
        if r.get("hv_optimal"):
            hv.append(r["hv"]["mean"] / r["hv_optimal"])
        rho.append([m["mean"] if m else float("nan") for m in r["spearman"]])
        ends.append([m["mean"] if m else float("nan") for m in (r.get("end_distance") or [])])
    if not rho:
        continue
    col = lambda rows: " / ".join(f"{st.mean(v[i] for v in rows):.3f}" for i in range(len(rows[0]))) if rows and rows[0] else "n/a"
    print(f"| `{setting}` | {len(rho)} | {st.mean(hv):.4f} | {col(rho)} | {col(ends)} |" if hv else
          f"| `{setting}` | {len(rho)} | n/a | {col(rho)} | {col(ends)} |")
PY

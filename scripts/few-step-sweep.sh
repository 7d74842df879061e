#!/usr/bin/env bash
# Few-step planning against a trained DiffMORL run's own sampler (8 guided DDIM steps by
# default): distils the run into students of 1, 2 and 4 network evaluations per decision
# (`diffmorl distill`; an interrupted distillation resumes), evaluates the run, the students
# and the run's own network under fewer DDIM and DPM-Solver++(2M) steps, and prints one
# Markdown row per setting. Used by BENCHMARKS.md ("Few-step planning").
#
#   scripts/few-step-sweep.sh TEACHER_RUN OUT
#
# PREFS (default 51), SEEDS (default 1), EVALS (default "1 2 4"), DISTILL_STEPS (default 2000),
# DATASET (the teacher's training data, where its recorded path does not lead to it).
# Quality only: the evaluations' wall times depend on what else the machine runs; time the
# settings with `diffmorl bench eval` on an idle machine.
set -euo pipefail
bin=${DIFFMORL:-./target/release/diffmorl}
prefs=${PREFS:-51}
seeds=${SEEDS:-1}
evals=${EVALS:-1 2 4}
steps=${DISTILL_STEPS:-2000}
data=()
[ -n "${DATASET:-}" ] && data=(--dataset "$DATASET")
teacher=$1
out=$2
mkdir -p "$out"

evaluate() { # NAME RUN [eval flags...]
  local name=$1 run=$2
  shift 2
  if [ ! -f "$out/eval/$name/results.json" ]; then
    "$bin" eval --run "$run" --prefs "$prefs" --seeds "$seeds" --out "$out/eval/$name" "$@" \
      >"$out/eval-$name.log" 2>&1 || { echo "few-step-sweep: eval $name failed:" >&2; tail -3 "$out/eval-$name.log" >&2; exit 1; }
  fi
}

evaluate teacher "$teacher"
for s in 4 2 1; do evaluate "ddim-$s" "$teacher" --sampler ddim --steps "$s"; done
for s in 4 2; do evaluate "dpm2m-$s" "$teacher" --sampler dpm2m --steps "$s"; done
for e in $evals; do
  student="$out/student-$e"
  resume=()
  [ -f "$student/checkpoint.safetensors" ] && resume=(--resume)
  "$bin" distill --run "$teacher" --out "$student" --evals "$e" --steps "$steps" "${data[@]}" "${resume[@]}" \
    >"$out/distill-$e.log" 2>&1 || { echo "few-step-sweep: distill $e failed:" >&2; tail -3 "$out/distill-$e.log" >&2; exit 1; }
  evaluate "distilled-$e" "$student"
done

"${PYTHON:-python3}" - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
names = ["teacher", "ddim-4", "ddim-2", "ddim-1", "dpm2m-4", "dpm2m-2"] + sorted(
    (n for n in os.listdir(os.path.join(out, "eval")) if n.startswith("distilled-")),
    key=lambda n: int(n.split("-")[1]),
)
def load(n):
    return json.load(open(os.path.join(out, "eval", n, "results.json")))
base = load("teacher")["hv"]["mean"]
optimal = load("teacher").get("hv_optimal")
extra = " HV / optimum |" if optimal else ""
print(f"| planner | network rows per decision | HV | HV / the run's |{extra} Spearman(ω_i, G_i) |")
print("|---|---|---|---|" + ("---|" if optimal else "") + "---|")
rows = {"teacher": "8 × 2", "ddim-4": "4 × 2", "ddim-2": "2 × 2", "ddim-1": "1 × 2",
        "dpm2m-4": "4 × 2", "dpm2m-2": "2 × 2"}
label = {"teacher": "the run's (DDIM 8, w = 1.2)", "ddim-4": "DDIM 4", "ddim-2": "DDIM 2",
         "ddim-1": "DDIM 1", "dpm2m-4": "DPM-Solver++(2M) 4", "dpm2m-2": "DPM-Solver++(2M) 2"}
for n in names:
    r = load(n)
    hv = r["hv"]["mean"]
    rho = " / ".join(f"{s['mean']:.3f}" if s else "–" for s in r["spearman"])
    e = n.split("-")[1] if n.startswith("distilled-") else None
    lab = label.get(n, f"distilled, {e} evaluation{'s' if e != '1' else ''}")
    opt = f" {hv / optimal:.4f} |" if optimal else ""
    print(f"| {lab} | {rows.get(n, f'{e} × 1')} | {hv:.4e} | {hv / base:.4f} |{opt} {rho} |")
PY

#!/usr/bin/env bash
# The CUDA path end to end on one GPU: a `--features cuda` build on the complete torch 2.11
# wheel; a paper-size DiffMORL and a BC(P) baseline trained for a few hundred steps on the GPU;
# 501 preferences evaluated on it; the same checkpoint evaluated on the CPU and the GPU, whose
# returns must agree to a stated tolerance; training steps/s and planning decisions/s.
# Results go to $OUT (default target/gpu-check) and the summary to stdout (BENCHMARKS.md,
# "CUDA").
#
#   ./scripts/gpu-check.sh                      # on a machine with an NVIDIA GPU
#   DEVICE=cpu CUDA_BUILD=0 STEPS=20 PREFS=11 REPS=1 ./scripts/gpu-check.sh   # the same steps, small, on the CPU (checks the script)
#
# MO-LQR-2obj is the task: its data needs no external policy file, and its linear, stable
# dynamics keep CPU/GPU rounding differences from growing along an episode, so returns can be
# compared directly (MuJoCo's contact dynamics would amplify them).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
DEVICE=${DEVICE:-cuda}
CUDA_BUILD=${CUDA_BUILD:-1}
STEPS=${STEPS:-300}           # training steps per method
OUT=${OUT:-target/gpu-check}
TOL=${TOL:-1e-3}              # max |G_cuda − G_cpu| / span of the CPU front, per objective
PREFS=${PREFS:-501}           # preferences of the full evaluation
REPS=${REPS:-5}               # timed repetitions of the benchmarks
features=()
if [ "$CUDA_BUILD" = 1 ]; then
  DIFFMORL_TORCH_CUDA=1 ./scripts/setup.sh
  features=(--features cuda)
else
  ./scripts/setup.sh
fi
cargo build --release -q -p diffmorl "${features[@]}"
B="$root/target/release/diffmorl"
[ "$CUDA_BUILD" = 1 ] && nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
rm -rf "$OUT"; mkdir -p "$OUT"
echo "== data"
"$B" dataset collect --env MO-LQR-2obj --trajectories 1000 --out "$OUT/lqr.safetensors"
echo "== train on $DEVICE: paper-size DiffMORL and BC(P), $STEPS steps each"
"$B" train --env MO-LQR-2obj --dataset "$OUT/lqr.safetensors" --preset paper \
  --set train_steps="$STEPS" --set checkpoint_every="$STEPS" --device "$DEVICE" --out "$OUT/run-diffmorl"
"$B" train --env MO-LQR-2obj --algo bc --dataset "$OUT/lqr.safetensors" \
  --set train_steps="$STEPS" --device "$DEVICE" --out "$OUT/run-bc"
echo "== evaluate $PREFS preferences on $DEVICE"
"$B" eval --run "$OUT/run-diffmorl" --prefs "$PREFS" --seeds 1 --device "$DEVICE" --out "$OUT/eval-diffmorl"
"$B" eval --run "$OUT/run-bc" --prefs "$PREFS" --seeds 1 --device "$DEVICE" --out "$OUT/eval-bc"
echo "== the same checkpoint on the CPU and on $DEVICE (21 preferences)"
for dev in cpu "$DEVICE"; do
  "$B" eval --run "$OUT/run-diffmorl" --prefs 21 --seeds 1 --device "$dev" --out "$OUT/eval-21-$dev" --force
done
.venv/bin/python - "$OUT/eval-21-cpu/returns.csv" "$OUT/eval-21-$DEVICE/returns.csv" "$TOL" <<'PY'
import csv, sys
import numpy as np
def returns(path):
    rows = list(csv.DictReader(open(path)))
    cols = [k for k in rows[0] if k.startswith("return_") and k != "return_mismatch"]
    return np.array([[float(r[c]) for c in cols] for r in rows])
cpu, dev, tol = returns(sys.argv[1]), returns(sys.argv[2]), float(sys.argv[3])
span = cpu.max(0) - cpu.min(0)
err = (np.abs(dev - cpu) / np.where(span > 0, span, 1)).max()
print(f"CPU vs device returns: max |difference| / span = {err:.2e} (tolerance {tol:g})")
sys.exit(0 if err <= tol else 1)
PY
echo "== throughput on $DEVICE"
"$B" bench train --size paper --device "$DEVICE" --reps "$REPS"
"$B" bench planner --size paper --device "$DEVICE" --reps "$REPS" --batch "$PREFS"
"$B" bench eval --run "$OUT/run-diffmorl" --prefs "$PREFS" --steps 50 --device "$DEVICE"
echo "gpu-check passed"

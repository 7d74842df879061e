#!/usr/bin/env bash
# Python-side benchmarks (BENCHMARKS.md, "From Python"): diffmorl's VectorEnv against
# MO-Gymnasium's mo-halfcheetah-v5 in Gymnasium's vector envs on the same MuJoCo, and the
# 501-point hypervolume against pymoo's. Builds the wheels into target/py-bench-venv (kept
# between runs) with mo-gymnasium, gymnasium[mujoco] and pymoo. Time it on an idle machine.
#
#   ./scripts/python-bench.sh [results.json]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
venv="$root/target/py-bench-venv"
[ -x "$venv/bin/python" ] || "${PYTHON:-python3}" -m venv "$venv"
./scripts/python-install.sh "$venv/bin/python"
"$venv/bin/pip" install -q --disable-pip-version-check mujoco==3.17.0 'gymnasium[mujoco]>=1.0' \
  'mo-gymnasium>=1.3' pymoo==0.6.2
"$venv/bin/python" crates/py/bench/bench_python.py "$@"

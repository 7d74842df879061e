#!/usr/bin/env bash
# The Python package's tests (crates/py/tests) in a fresh virtual environment: the wheels are
# built and installed there by scripts/python-install.sh, as a user installs them, and tested
# against real Python (pickle, pymoo, morl-baselines, the command line's results).
#
# DIFFMORL_PY_TORCH=1 also installs the complete torch==2.11.0 wheel with its CUDA
# dependencies (about 3.3 GB, 3 min) so that `import torch` works and the one-libtorch test
# runs; CI sets it. Without it that test is skipped with its reason.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
./scripts/setup.sh
# The command line the tests compare with (scripts/test.sh has built it already: building
# `-p diffmorl` alone would compile the workspace again with that package's features).
if [ -z "${DIFFMORL_CLI_BUILT:-}" ]; then cargo build --release -q -p diffmorl; fi
venv="$root/target/py-test-venv"
rm -rf "$venv"
"${PYTHON:-python3}" -m venv "$venv"
"$venv/bin/pip" install -q --disable-pip-version-check --upgrade pip >/dev/null
./scripts/python-install.sh "$venv/bin/python"
# gymnasium for test_gymnasium.py (VectorEnv as a gymnasium.vector.VectorEnv, with gymnasium's
# spaces) and mypy for the type checks below.
"$venv/bin/pip" install -q --disable-pip-version-check pytest pymoo==0.6.2 gymnasium==1.4.0 mypy==2.5.0
# morl-baselines' own indicators for test_morl_baselines.py. --no-deps: the package requires
# torch, wandb, gymnasium, …, but the modules the test imports (common.performance_indicators,
# common.pareto, common.weights) import only numpy, scipy and pymoo, all installed with pymoo.
"$venv/bin/pip" install -q --disable-pip-version-check --no-deps morl-baselines==1.3.0
if [ -n "${DIFFMORL_PY_TORCH:-}" ]; then
  echo "[python-test] installing torch==2.11.0 with its dependencies into $venv" >&2
  "$venv/bin/pip" install -q --disable-pip-version-check torch==2.11.0
fi
# Type information (about 20 s on 2 cores): the hand-written stubs of the two extension modules
# against the built modules, and the package's Python modules with the README example under
# mypy --strict (options: crates/py/pyproject.toml, [tool.mypy]).
export MYPY_CACHE_DIR="$root/target/mypy-cache"
"$venv/bin/python" -m mypy.stubtest --mypy-config-file crates/py/pyproject.toml \
  --allowlist crates/py-agent/stubtest-allowlist.txt diffmorl._core diffmorl_agent
"$venv/bin/python" -m mypy --config-file crates/py/pyproject.toml --strict \
  crates/py/python/diffmorl crates/py/examples/evaluate.py
# The generation test needs D4MORL's behaviour policies in $DIFFMORL_PGMORL (skipped, and
# reported by -rs, without them).
cd crates/py/tests
"$venv/bin/python" -m pytest -q -p no:cacheprovider -rs "$@"

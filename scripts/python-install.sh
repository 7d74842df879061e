#!/usr/bin/env bash
# Builds diffmorl's two Python wheels from this checkout and installs them into the Python
# environment of the interpreter given (default: `python3` on PATH, i.e. the active virtual
# environment):
#   - diffmorl        : datasets, metrics, batched MO environments (module diffmorl._core;
#                       links MuJoCo from the `mujoco==3.17.0` wheel, no libtorch)
#   - diffmorl-agent  : trained agents for diffmorl.load_agent (module diffmorl_agent; links
#                       libtorch 2.11: torch==2.11.0's where that is installed, else the one
#                       scripts/setup.sh put into .venv)
# Both are abi3 wheels (CPython >= 3.9), built with maturin in release mode.
#
#   ./scripts/python-install.sh                       # into the active environment
#   ./scripts/python-install.sh /path/to/venv/bin/python
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
target_py=${1:-$(command -v python3)}
./scripts/setup.sh
wheels="$root/target/wheels"
rm -f "$wheels"/diffmorl-*.whl "$wheels"/diffmorl_agent-*.whl
for crate in py py-agent; do
  # --auditwheel skip: the wheels link the MuJoCo and libtorch of the environment they are
  # installed into (rpath), instead of carrying copies of them.
  .venv/bin/maturin build --release --strip --auditwheel skip -q \
    -m "crates/$crate/Cargo.toml" -i .venv/bin/python -o "$wheels" >&2
done
set -- "$wheels"/diffmorl-*.whl "$wheels"/diffmorl_agent-*.whl
"$target_py" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps "$@"
"$target_py" -m pip install -q --disable-pip-version-check "$@"
echo "[python-install] installed $(basename "$1") and $(basename "$2") for $target_py" >&2

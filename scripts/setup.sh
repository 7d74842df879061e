#!/usr/bin/env bash
# One-time (idempotent) set-up of everything diffmorl needs beyond Rust itself.
#
# Installs into a project-local virtual environment `.venv/` (nothing system-wide):
#   - numpy                    : used only by the tests that write/read D4MORL pickles with real Python
#   - maturin==1.16.0          : builds the Python wheels (scripts/python-install.sh)
#   - pymoo==0.6.2             : used only by the test that checks HV and IGD against pymoo's
#                                (crates/metrics/tests/pymoo.rs; morl-baselines computes them with it)
#   - torch==2.11.0 (--no-deps): its libtorch (≈1.2 GB unpacked) is what the `tch` crate links against
#   - nvidia-cuda-runtime, nvidia-cuda-cupti (≈57 MB): libtorch_cpu.so needs libcudart/libcupti at load
#     time even on CPU; versions pinned to what torch 2.11's cuda-toolkit==13.0.2 names
#   - mujoco==3.17.0           : its libmujoco.so.3.17.0 is what the MuJoCo tasks link against (crate
#                                mujoco-rs =7.0.0, its download feature never enabled); the Python package
#                                itself (with its small pure-Python deps) runs the reference loop that
#                                BENCHMARKS.md compares with
# and writes `.cargo/config.toml` (untracked) so that plain `cargo build` / `cargo test` find
# libtorch and embed an rpath: no LD_LIBRARY_PATH is needed to run the binaries.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
py=${PYTHON:-python3}
venv="$root/.venv"
stamp="$venv/.diffmorl-setup-v4"

if [ ! -f "$stamp" ]; then
  echo "[setup] creating $venv (numpy, pymoo 0.6.2, maturin, torch 2.11.0 CPU libs, mujoco 3.17.0)" >&2
  "$py" -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check --upgrade pip >/dev/null
  "$venv/bin/pip" install -q --disable-pip-version-check numpy pymoo==0.6.2 mujoco==3.17.0 maturin==1.16.0
  "$venv/bin/pip" install -q --disable-pip-version-check --no-deps torch==2.11.0 \
    'nvidia-cuda-runtime==13.0.96.*' 'nvidia-cuda-cupti==13.0.85.*'
  touch "$stamp"
fi
# DIFFMORL_TORCH_CUDA=1: the complete torch wheel with its CUDA libraries (about 3.3 GB more),
# for a `--features cuda` build on a GPU machine (scripts/gpu-check.sh).
if [ -n "${DIFFMORL_TORCH_CUDA:-}" ] && [ ! -f "$venv/.diffmorl-setup-cuda" ]; then
  echo "[setup] installing torch==2.11.0 with its CUDA dependencies into $venv" >&2
  "$venv/bin/pip" install -q --disable-pip-version-check torch==2.11.0
  touch "$venv/.diffmorl-setup-cuda"
fi

site=$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
deps="$root/.deps"
mkdir -p "$deps/mujoco"
ln -sfn "$site/torch" "$deps/libtorch"
ln -sfn "$site/nvidia/cu13/lib" "$deps/cuda-lib"
mj=$(ls "$site"/mujoco/libmujoco.so.3.17.0)
ln -sfn "$mj" "$deps/mujoco/libmujoco.so.3.17.0"
ln -sfn "$mj" "$deps/mujoco/libmujoco.so"

mkdir -p .cargo
cat > .cargo/config.toml <<CFG
# Written by scripts/setup.sh for this checkout; not tracked (absolute paths).
[env]
LIBTORCH = "$deps/libtorch"
LIBTORCH_CXX11_ABI = "1"
MUJOCO_DYNAMIC_LINK_DIR = "$deps/mujoco"
DIFFMORL_PYTHON = "$venv/bin/python"

[target.x86_64-unknown-linux-gnu]
rustflags = ["-C", "link-args=-Wl,-rpath,$deps/libtorch/lib:$deps/cuda-lib:$deps/mujoco"]
CFG
echo "[setup] ok: .venv, .deps and .cargo/config.toml ready" >&2

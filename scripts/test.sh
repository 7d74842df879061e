#!/usr/bin/env bash
# The test command of the README: sets up the local dependencies (idempotent), then runs
# every test of the workspace in release mode (the numeric tests are slow in debug). The
# `diffmorl` binary's default feature `mujoco` puts the MuJoCo tasks (and their parity,
# task, replay and generation tests) into the workspace build.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
# rustdoc does not apply the rpath of .cargo/config.toml to doctest binaries.
export LD_LIBRARY_PATH="$PWD/.deps/libtorch/lib:$PWD/.deps/cuda-lib:$PWD/.deps/mujoco${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
# Several test binaries' threads share 2 cores: OpenMP threads that spin while waiting
# would steal them from each other.
export OMP_WAIT_POLICY=PASSIVE
# The tests that need files this repository does not ship are #[ignore]d unless both folders
# are given: PGMORL's policy files (DIFFMORL_PGMORL, from the PEDA/PGMORL projects: README,
# "Datasets") and the published MuJoCo models (DIFFMORL_MUJOCO_MODELS). MODULI's cpu-preset
# test stays out (ignored for its length: `cargo test --test moduli -- --ignored`).
external=()
if [ -d "${DIFFMORL_PGMORL:-}" ] && [ -d "${DIFFMORL_MUJOCO_MODELS:-}" ]; then
  external=(-- --include-ignored --skip cpu_preset_on_expert_lqr)
else
  echo "test.sh: DIFFMORL_PGMORL and DIFFMORL_MUJOCO_MODELS are not both set: the tests that need" \
       "PGMORL's policy files or the reference MuJoCo models are ignored (counted as ignored below)"
fi
cargo test --release --workspace "$@" "${external[@]}"
# The minimal library example (ARCHITECTURE.md) runs, and its plans follow ω. The cargo test
# above built it, with the workspace's features; `cargo run -p diffmorl-experiments --example
# minimal` would build the crates again with that package's own (minutes on 2 cores).
./target/release/examples/minimal
# The MuJoCo part is a feature: the environment and data crates also build and pass their
# tests without it (registry of the built-in tasks only).
cargo test --release -p diffmorl-envs -p diffmorl-data -p diffmorl-collect --lib "$@"
# The Python package: wheels built and installed into a fresh virtual environment, tested
# against real Python (scripts/python-test.sh; DIFFMORL_PY_TORCH=1 adds the one-libtorch test).
# The cargo test above built the command line the Python tests compare with.
DIFFMORL_CLI_BUILT=1 ./scripts/python-test.sh

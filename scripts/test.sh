#!/usr/bin/env bash
# The test command of the README: sets up the local dependencies (idempotent), then runs
# every test of the workspace in release mode (the numeric tests are slow in debug).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cargo test --release --workspace "$@"

#!/usr/bin/env bash
# The README's main job: the end-to-end demo on a built-in task (a few minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cargo run --release -p diffmorl -- demo "$@"

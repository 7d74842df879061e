#!/usr/bin/env bash
# Copies an experiment's results (`diffmorl experiment run --out RESULTS`) into DEST without
# the model checkpoints and the data, the way docs/results/cells/ keeps them: experiment.json
# (DEST's earlier one kept as experiment.previous-<k>.json), and per cell cell.json, eval/ (and earlier evaluations,
# eval.previous-<k>/, cell.previous-<k>.json), run/config.json and run/train_log.csv.
# `diffmorl report DEST` and `diffmorl experiment list CONFIG --out DEST` then work on DEST.
# Only the cells given by name (DATASET/LABEL, e.g. hc-expert-uniform/diffmorl) are copied
# when any are given; a cell copied replaces DEST's copy of it.
#
# Usage: scripts/keep-cells.sh RESULTS DEST [DATASET/LABEL ...]
set -euo pipefail
[ $# -ge 2 ] || { sed -n '2,10p' "$0"; exit 2; }
src=$1 dest=$2
shift 2
mkdir -p "$dest/cells"
# The experiment's configuration: DEST's own, where it differs, is kept as the next
# experiment.previous-<k>.json, as `experiment run` keeps its earlier ones.
if [ -f "$dest/experiment.json" ] && ! cmp -s "$src/experiment.json" "$dest/experiment.json"; then
  k=1
  while [ -e "$dest/experiment.previous-$k.json" ]; do k=$((k + 1)); done
  mv "$dest/experiment.json" "$dest/experiment.previous-$k.json"
fi
if [ ! -f "$dest/experiment.json" ] && [ $# -eq 0 ]; then
  cp "$src"/experiment*.json "$dest"/
else
  cp "$src/experiment.json" "$dest/experiment.json"
fi
if [ $# -gt 0 ]; then
  dirs=()
  for c in "$@"; do dirs+=("$src/cells/$c"); done
else
  dirs=("$src"/cells/*/*)
fi
for d in "${dirs[@]}"; do
  rel=${d#"$src"/cells/}
  for seed in "$d"/seed-*; do
    [ -f "$seed/cell.json" ] || continue
    out="$dest/cells/$rel/$(basename "$seed")"
    rm -rf "$out"
    mkdir -p "$out/run"
    cp "$seed"/cell*.json "$out"/
    for e in "$seed"/eval*; do cp -r "$e" "$out"/; done
    cp "$seed/run/config.json" "$seed/run/train_log.csv" "$out/run/"
  done
done
echo "kept $(find "$dest/cells" -name cell.json | wc -l) cells in $dest"

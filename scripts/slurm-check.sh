#!/usr/bin/env bash
# `diffmorl experiment slurm` against a real scheduler: installs Debian's slurm-wlm and munge
# (needs root and apt), starts a one-node Slurm cluster on localhost, submits the job array of
# a tiny experiment (MO-LQR, BC(P) and DiffMORL, 2 seeds: 4 cells), waits for it, runs the
# same file locally with `experiment run`, and checks that both give the same cells and the
# same report (everything but the timings). Stops the cluster at the end.
#
#   scripts/slurm-check.sh [WORKDIR]     # default: a fresh temporary folder
#
# Uses ./target/release/diffmorl (built by scripts/setup.sh + cargo build --release).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="$PWD/target/release/diffmorl"
[ -x "$BIN" ] || { echo "error: $BIN is missing; run cargo build --release -p diffmorl first" >&2; exit 1; }
W=${1:-$(mktemp -d /tmp/diffmorl-slurm.XXXXXX)}
mkdir -p "$W"
W=$(cd "$W" && pwd)

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    echo "slurm-check: installing slurm-wlm and munge from Debian"
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge >"$W/apt.log" 2>&1 \
        || { apt-get update >>"$W/apt.log" 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge >>"$W/apt.log" 2>&1; } \
        || { echo "error: apt-get install slurm-wlm munge failed; see $W/apt.log" >&2; exit 1; }
fi

# --- a one-node cluster on localhost -------------------------------------------------------
host=$(hostname -s)
cpus=$(nproc)
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
mkdir -p "$W/slurm/state" "$W/slurm/spool"
cat >"$W/slurm/slurm.conf" <<EOF
ClusterName=diffmorl-check
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=$W/slurm/state
SlurmdSpoolDir=$W/slurm/spool
SlurmctldPidFile=$W/slurm/slurmctld.pid
SlurmdPidFile=$W/slurm/slurmd.pid
SlurmctldLogFile=$W/slurm/slurmctld.log
SlurmdLogFile=$W/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=check Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$W/slurm/slurm.conf"

started_munge=0
if ! pgrep -x munged >/dev/null; then
    mkdir -p /run/munge && chown munge:munge /run/munge
    runuser -u munge -- munged
    started_munge=1
fi
stop_cluster() {
    [ -f "$W/slurm/slurmd.pid" ] && kill "$(cat "$W/slurm/slurmd.pid")" 2>/dev/null || true
    [ -f "$W/slurm/slurmctld.pid" ] && kill "$(cat "$W/slurm/slurmctld.pid")" 2>/dev/null || true
    [ "$started_munge" = 1 ] && pkill -x munged 2>/dev/null || true
}
trap stop_cluster EXIT
slurmctld -i
slurmd
for _ in $(seq 60); do
    sinfo -h -o %T 2>/dev/null | grep -qE '^idle' && break
    sleep 1
done
sinfo -h -o %T | grep -qE '^idle' || { echo "error: the Slurm node did not come up; see $W/slurm/*.log" >&2; sinfo >&2 || true; exit 1; }
echo "slurm-check: cluster up ($(sinfo -V), node $host, $cpus CPUs)"

# --- a tiny experiment, through Slurm and locally --------------------------------------------
cat >"$W/tiny.toml" <<'EOF'
name = "slurm-check"
description = "A tiny experiment for scripts/slurm-check.sh"
seeds = [1, 2]

[eval]
prefs = 11
seeds = 1

[[dataset]]
name = "lqr"
env = "MO-LQR-2obj"
source = { kind = "collect", trajectories = 60, seed = 0, noise = 0.3 }
incomplete = { centres = [[0.5, 0.5]], radii = [0.1] }

[[algorithm]]
algo = "bc"
overrides = ["train_steps=200", "hidden=[32]"]

[[algorithm]]
algo = "diffmorl"
overrides = ["train_steps=100", "dim=8", "dim_mults=[1,2]", "horizon=8", "batch_size=32"]
EOF
export PATH="$(dirname "$BIN"):$PATH"
diffmorl experiment prepare "$W/tiny.toml" --out "$W/cluster" >/dev/null
diffmorl experiment slurm "$W/tiny.toml" --out "$W/cluster" --sbatch "--cpus-per-task=1"
t0=$(date +%s)
sbatch --wait --parsable "$W/cluster/slurm.sh" >"$W/jobid" || { echo "error: the array failed; logs in $W/cluster/slurm/" >&2; exit 1; }
echo "slurm-check: array $(cat "$W/jobid") finished in $(( $(date +%s) - t0 )) s"
diffmorl experiment list "$W/tiny.toml" --out "$W/cluster" | tee "$W/cluster.list"
if grep -qvE '^index|finished' "$W/cluster.list"; then
    echo "error: not every cell finished under Slurm" >&2; exit 1
fi
diffmorl experiment run "$W/tiny.toml" --out "$W/local" >/dev/null 2>&1
diffmorl report "$W/cluster" --out "$W/report-cluster" >/dev/null
diffmorl report "$W/local" --out "$W/report-local" >/dev/null

# Equal: every cell's returns, results and configuration, and the report's tables; not
# the timings (steps/s, seconds) and not the Cost table that shows them.
python3 - "$W" <<'EOF'
import json, pathlib, sys
w = pathlib.Path(sys.argv[1])
cells = sorted(p.relative_to(w / "cluster") for p in (w / "cluster" / "cells").glob("*/*/seed-*"))
assert len(cells) == 4, f"expected 4 cells, found {len(cells)}"
timing = {"train_steps_per_sec", "eval_seconds", "seconds", "wall_seconds", "steps_per_sec"}
def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if k not in timing}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v
def checkpoint(p, root):
    # The weights byte for byte; the metadata with the data's path (under each output
    # folder) made relative; the header's alignment padding differs with the path length.
    raw = p.read_bytes()
    n = int.from_bytes(raw[:8], "little")
    header = raw[8 : 8 + n].decode().rstrip().replace(str(root), "OUT")  # padding differs
    return header, raw[8 + n :]
for c in cells:
    a, b = w / "cluster" / c, w / "local" / c
    for f in ["eval/returns.csv", "run/config.json"]:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f"{c}/{f} differs"
    f = "run/checkpoint.safetensors"
    assert checkpoint(a / f, w / "cluster") == checkpoint(b / f, w / "local"), f"{c}/{f} differs"
    for f in ["cell.json", "eval/results.json"]:
        # Paths under each output folder are made relative to it.
        ja = strip(json.loads((a / f).read_text().replace(str(w / "cluster"), "OUT")))
        jb = strip(json.loads((b / f).read_text().replace(str(w / "local"), "OUT")))
        assert ja == jb, f"{c}/{f} differs"
def tables(p):
    text = (p / "tables.md").read_text()
    return text.split("### Cost")[0]
assert tables(w / "report-cluster") == tables(w / "report-local"), "the reports differ"
print(f"slurm-check: the {len(cells)} cells and the report equal those of a local run")
EOF
echo "slurm-check: passed ($W)"

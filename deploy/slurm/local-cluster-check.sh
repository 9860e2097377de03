#!/bin/bash
# Proves the sweep runs on a real Slurm scheduler: starts a one-node Slurm cluster on this
# machine (Debian's slurmctld, slurmd, slurm-client and munge; no systemd, no accounting;
# state, spool, logs and keys under a temporary folder), submits deploy/slurm/sweep.sbatch
# as a 3-task array, waits for it, merges the shard outputs, compares them with the same
# sweep run unsharded, and stops the daemons it started by their PIDs. Exit 0 when the
# merged result equals the unsharded one.
#
#   deploy/slurm/local-cluster-check.sh [SCENARIO] [RUNS]
#
# Needs root (to install the packages and run munged as the munge user). .ci/run calls it.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
SCENARIO=${1:-$ROOT/worlds/sweeps/stand_random.toml}
RUNS=${2:-12}
TRILIMB=${TRILIMB:-$ROOT/target/release/trilimb}
[ -x "$TRILIMB" ] || (cd "$ROOT" && cargo build --release --quiet)

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
    || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null
    apt-get install -y -qq slurmctld slurmd slurm-client munge >/dev/null
fi

W=$(mktemp -d /tmp/trilimb-slurm.XXXXXX)
chmod 755 "$W"
PIDS=()
cleanup() {
    for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
    sleep 1
    for p in "${PIDS[@]}"; do kill -9 "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

# munge, as the munge user, with its own key and socket.
M=$W/munge
mkdir -p "$M"
dd if=/dev/urandom of="$M/munge.key" bs=1024 count=1 status=none
chown -R munge:munge "$M"
chmod 755 "$M"
chmod 400 "$M/munge.key"
runuser -u munge -- munged --key-file="$M/munge.key" --socket="$M/munge.socket" \
    --pid-file="$M/munged.pid" --log-file="$M/munged.log" --seed-file="$M/munge.seed"
for _ in $(seq 50); do [ -s "$M/munged.pid" ] && break; sleep 0.1; done
PIDS+=("$(cat "$M/munged.pid")")

HOST=$(hostname -s)
CPUS=$(nproc)
mkdir -p "$W/state" "$W/spool" "$W/log"
cat > "$W/slurm.conf" <<CONF
ClusterName=trilimb
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$M/munge.socket
StateSaveLocation=$W/state
SlurmdSpoolDir=$W/spool
SlurmctldPidFile=$W/slurmctld.pid
SlurmdPidFile=$W/slurmd.pid
SlurmctldLogFile=$W/log/slurmctld.log
SlurmdLogFile=$W/log/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS State=UNKNOWN
PartitionName=local Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$W/slurm.conf
slurmctld -f "$SLURM_CONF"
for _ in $(seq 50); do [ -s "$W/slurmctld.pid" ] && break; sleep 0.1; done
PIDS+=("$(cat "$W/slurmctld.pid")")
slurmd -f "$SLURM_CONF"
for _ in $(seq 50); do [ -s "$W/slurmd.pid" ] && break; sleep 0.1; done
PIDS+=("$(cat "$W/slurmd.pid")")
for _ in $(seq 100); do
    sinfo -h -o %T 2>/dev/null | grep -q -E '^idle' && break
    sleep 0.2
done
sinfo

OUT=$W/results
mkdir -p "$OUT"
sbatch --wait --array=0-2 --chdir="$ROOT" --output="$W/log/task-%a.log" \
    --export=ALL,SCENARIO="$SCENARIO",RUNS="$RUNS",OUT="$OUT",TRILIMB="$TRILIMB" \
    "$ROOT/deploy/slurm/sweep.sbatch"
ls "$OUT"
# merge and sweep exit 1 when a run failed (stand_random loses cups on some seeds).
{ "$TRILIMB" merge "$OUT"/shard-*.jsonl --json 2>/dev/null || [ $? -eq 1 ]; } | python3 -c '
import json, sys
for l in sys.stdin:
    d = json.loads(l); d.pop("timing"); print(json.dumps(d, sort_keys=True))' > "$W/merged.jsonl"
(cd "$ROOT" && { "$TRILIMB" sweep "$SCENARIO" --runs "$RUNS" --json --record none 2>/dev/null || [ $? -eq 1 ]; }) | python3 -c '
import json, sys
for l in sys.stdin:
    d = json.loads(l); d.pop("timing"); print(json.dumps(d, sort_keys=True))' > "$W/whole.jsonl"
"$TRILIMB" merge "$OUT"/shard-*.jsonl || [ $? -eq 1 ]
if cmp -s "$W/merged.jsonl" "$W/whole.jsonl" && [ "$(wc -l < "$W/whole.jsonl")" -eq "$RUNS" ]; then
    echo "slurm: 3 array tasks merged = the unsharded sweep ($RUNS runs)"
else
    echo "slurm: merged result differs from the unsharded sweep" >&2
    diff "$W/merged.jsonl" "$W/whole.jsonl" >&2 || true
    cat "$W"/log/*.log >&2 || true
    exit 1
fi

#!/bin/bash
# A trilimb sweep as a Slurm array job: each array task runs one shard of the seeds
# (trilimb reads SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT) and writes its result
# lines; `trilimb merge OUT/shard-*.jsonl` then gives the report of the whole sweep.
#
#   sbatch --array=0-9 --export=ALL,SCENARIO=worlds/sweeps/reach_dynamic.toml,RUNS=200,OUT=results \
#       deploy/slurm/sweep.sbatch
#
# Environment: SCENARIO (required), RUNS (default 100), SEED (first seed, default 0),
# OUT (folder for the shard outputs, default sweep-results), TRILIMB (the binary, default
# target/release/trilimb), PLANNER (optional: run with this planner).
#SBATCH --job-name=trilimb-sweep
#SBATCH --array=0-2
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --output=trilimb-sweep-%A_%a.log
set -euo pipefail
: "${SCENARIO:?set SCENARIO to a scenario file}"
RUNS=${RUNS:-100}
SEED=${SEED:-0}
OUT=${OUT:-sweep-results}
TRILIMB=${TRILIMB:-target/release/trilimb}
mkdir -p "$OUT"
extra=()
if [ -n "${PLANNER:-}" ]; then extra+=(--planner "$PLANNER"); fi
# Exit 0: every run passed; 1: a run failed or was interrupted (its line says which), the
# shard's lines are written either way; 2 bad input or 3 a write error: the task fails.
rc=0
"$TRILIMB" sweep "$SCENARIO" --runs "$RUNS" --seed "$SEED" --json --record none \
    --threads "${SLURM_CPUS_PER_TASK:-1}" "${extra[@]}" \
    > "$OUT/shard-${SLURM_ARRAY_TASK_ID}.jsonl.part" || rc=$?
if [ "$rc" -gt 1 ]; then exit "$rc"; fi
mv "$OUT/shard-${SLURM_ARRAY_TASK_ID}.jsonl.part" "$OUT/shard-${SLURM_ARRAY_TASK_ID}.jsonl"

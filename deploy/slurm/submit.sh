#!/usr/bin/env bash
# Queue a vlamotor test campaign on Slurm: an array of N shards, then the report.
#
#   deploy/slurm/submit.sh POOL RUNS [N]
#
# POOL is a pool from `vlamotor generate`; RUNS the runs folder (created); N the number
# of shards, one array task each (default 4; at most the pool's cases). Both folders
# must be on a file system the compute nodes see. Prints `array_job=ID` and
# `report_job=ID`.
#
# Environment:
#   POLICY, VLAMOTOR_ARGS, JOBS, VLAMOTOR  passed on to the tasks (see test-array.sbatch)
#   SBATCH_ARGS   more sbatch options for both jobs, split on spaces, e.g.
#                 "--partition=gpu --time=04:00:00 --cpus-per-task=8"; sbatch's own
#                 SBATCH_* variables (SBATCH_PARTITION, SBATCH_ACCOUNT…) work too
#   MAX_PARALLEL  at most this many tasks at once (`--array=0-(N-1)%MAX_PARALLEL`), e.g.
#                 to spare a policy server
#   LOGS          where the job logs go (default: RUNS/logs)
#
# Running it again with the same POOL and RUNS resumes: finished cases are skipped,
# errored ones run again.

set -euo pipefail

usage() {
  echo "usage: $0 POOL RUNS [N]" >&2
  exit 2
}
if [ $# -lt 2 ] || [ $# -gt 3 ]; then usage; fi
pool=$1
runs=$2
n=${3:-4}
case $n in
  '' | *[!0-9]* | 0*) echo "submit: N must be a whole number of at least 1, not \`$n\`" >&2; exit 2 ;;
esac
if [ ! -f "$pool/index.json" ]; then
  echo "submit: $pool is not a pool (no index.json): make one with vlamotor generate" >&2
  exit 2
fi

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
# Absolute paths, so the jobs find them whatever folder they start in.
POOL=$(cd "$pool" && pwd)
mkdir -p "$runs"
RUNS=$(cd "$runs" && pwd)
LOGS=${LOGS:-$RUNS/logs}
mkdir -p "$LOGS"
export POOL RUNS

# Each case names its `"file": "….scene.json"` in the index; a shard without cases fails.
cases=$({ grep -o '"file": *"[^"]*\.scene\.json"' "$POOL/index.json" || true; } | wc -l)
if [ "$cases" -gt 0 ] && [ "$n" -gt "$cases" ]; then
  echo "submit: $n shards but the pool has $cases cases: use at most $cases" >&2
  exit 2
fi

read -r -a sbatch_args <<<"${SBATCH_ARGS:-}"
array="0-$((n - 1))${MAX_PARALLEL:+%$MAX_PARALLEL}"

# `sbatch --parsable` prints `ID` or `ID;CLUSTER`.
array_job=$(sbatch --parsable --export=ALL --array="$array" \
  --output="$LOGS/test-%A_%a.out" ${sbatch_args[@]+"${sbatch_args[@]}"} \
  "$here/test-array.sbatch")
array_job=${array_job%%;*}
report_job=$(sbatch --parsable --export=ALL --dependency="afterok:$array_job" \
  --kill-on-invalid-dep=yes --output="$LOGS/report-%j.out" \
  ${sbatch_args[@]+"${sbatch_args[@]}"} "$here/report.sbatch")
report_job=${report_job%%;*}

echo "array_job=$array_job"
echo "report_job=$report_job"
echo "submit: $n shards of $POOL into $RUNS; logs in $LOGS" >&2

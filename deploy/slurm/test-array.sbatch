#!/usr/bin/env bash
# One shard of a vlamotor test campaign, as one task of a Slurm job array.
#
# Submit it with submit.sh (which also queues the report), or by hand:
#
#   POOL=/shared/pool RUNS=/shared/runs sbatch --array=0-7 test-array.sbatch
#
# Task i of an array of N runs shard i+1 of N (`vlamotor test --shard auto` reads
# SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT). All the tasks
# write into the same RUNS folder, one `<case>.run.json` per case, so RUNS must be on a
# file system every node sees. Keep the array ids contiguous (`0-7`, or `0-7%4` to run
# at most 4 at once): ids with gaps (`1,3,5`) do not map onto shards.
#
# Environment (sbatch passes the submitter's environment on):
#   POOL           the pool, from `vlamotor generate` (required)
#   RUNS           the runs folder, created if missing (required)
#   POLICY         the policy: expert, learned, openpi://HOST:PORT or
#                  openvla+http://HOST:PORT/act (default: expert)
#   VLAMOTOR_ARGS  more `vlamotor test` flags, split on spaces, e.g.
#                  "--horizon 60 --timeout 60" (default: none; not --shard, --format or
#                  --jobs, which this script sets)
#   JOBS           episodes run in parallel in the task (default: the task's CPUs)
#   VLAMOTOR       the vlamotor binary (default: `vlamotor` on PATH)
#
# Exit status: 0 when every case of the shard has a record, passed or failed (failed
# cases are results, counted by the report); non-zero when some case could not be run
# (a policy server that stopped answering: the errored cases are tried again when the
# task runs again) or vlamotor could not run at all. Slurm may requeue a task or you
# may resubmit the array: cases that already have a record are skipped, so a rerun
# only does what is missing.
#
#SBATCH --job-name=vlamotor-test
#SBATCH --output=vlamotor-test-%A_%a.out
#SBATCH --cpus-per-task=4
#SBATCH --requeue
#SBATCH --open-mode=append

set -euo pipefail

: "${POOL:?set POOL to the pool folder (from vlamotor generate)}"
: "${RUNS:?set RUNS to the runs folder}"
POLICY=${POLICY:-expert}
VLAMOTOR=${VLAMOTOR:-vlamotor}
JOBS=${JOBS:-${SLURM_CPUS_PER_TASK:-1}}
read -r -a extra <<<"${VLAMOTOR_ARGS:-}"

if ! command -v "$VLAMOTOR" >/dev/null; then
  echo "vlamotor-test: no vlamotor binary \`$VLAMOTOR\`: put it on PATH or set VLAMOTOR" >&2
  exit 2
fi

echo "vlamotor-test: array job ${SLURM_ARRAY_JOB_ID:-?} task ${SLURM_ARRAY_TASK_ID:-?}" \
  "of ${SLURM_ARRAY_TASK_COUNT:-?} on $(hostname), restart ${SLURM_RESTART_COUNT:-0}," \
  "policy $POLICY, pool $POOL, runs $RUNS"

# The summary (JSON) goes to the log and decides the exit status; progress goes to stderr.
status=0
summary=$("$VLAMOTOR" test "$POOL" --policy "$POLICY" -o "$RUNS" --shard auto \
  --jobs "$JOBS" --format json ${extra[@]+"${extra[@]}"}) || status=$?
printf '%s\n' "$summary"

# A top-level field of the summary (pretty-printed JSON, two spaces of indent), unquoted.
field() {
  printf '%s\n' "$summary" | sed -n "s/^  \"$1\": \\(.*\\)\$/\\1/p" | sed 's/,$//; s/^"\(.*\)"$/\1/'
}

case $status in
  0)
    echo "vlamotor-test: shard $(field shard) done, every case passed"
    ;;
  1)
    # vlamotor exits 1 when a case failed, errored or the run stopped: only the last two
    # leave cases without a record.
    errored=$(field errored)
    stopped=$(field stopped)
    if [ "$errored" = 0 ] && [ "$stopped" = null ]; then
      echo "vlamotor-test: shard $(field shard) done: $(field success_final) of" \
        "$(field cases) cases passed (the failures are results, see the report)"
    else
      why="${errored:-?} cases errored"
      if [ "$stopped" != null ]; then why="$why, the run stopped: ${stopped:-?}"; fi
      echo "vlamotor-test: shard $(field shard) incomplete: $why; run the task again to" \
        "retry the cases without a record" >&2
      exit 1
    fi
    ;;
  *)
    echo "vlamotor-test: vlamotor test failed with exit status $status" >&2
    exit "$status"
    ;;
esac

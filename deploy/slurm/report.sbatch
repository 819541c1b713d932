#!/usr/bin/env bash
# The last job of a vlamotor test campaign: summarise the runs folder the array filled.
#
# submit.sh queues it with --dependency=afterok on the array, so it runs once every task
# succeeded. It prints the report into its log and writes RUNS/report.txt and
# RUNS/report.json (`vlamotor report --format json`: cases, done, passed, failed,
# errored, by_task, by_failure). It fails when the folder is not complete (done is not
# cases), so a campaign with holes does not look finished.
#
# Environment:
#   RUNS      the runs folder (required)
#   VLAMOTOR  the vlamotor binary (default: `vlamotor` on PATH)
#
#SBATCH --job-name=vlamotor-report
#SBATCH --output=vlamotor-report-%j.out
#SBATCH --cpus-per-task=1

set -euo pipefail

: "${RUNS:?set RUNS to the runs folder}"
VLAMOTOR=${VLAMOTOR:-vlamotor}

# Written beside, then renamed, so a reader never sees half a report.
"$VLAMOTOR" report "$RUNS" >"$RUNS/report.txt.part"
"$VLAMOTOR" report "$RUNS" --format json >"$RUNS/report.json.part"
mv -f "$RUNS/report.txt.part" "$RUNS/report.txt"
mv -f "$RUNS/report.json.part" "$RUNS/report.json"
cat "$RUNS/report.txt"

field() {
  sed -n "s/^  \"$1\": \\([0-9][0-9]*\\),\\{0,1\\}\$/\\1/p" "$RUNS/report.json"
}
cases=$(field cases)
finished=$(field "done")
echo "vlamotor-report: $finished of $cases cases done; the report is in $RUNS/report.json"
if [ -z "$cases" ] || [ "$finished" != "$cases" ]; then
  echo "vlamotor-report: the campaign is incomplete: resubmit the array (finished cases" \
    "are skipped)" >&2
  exit 1
fi

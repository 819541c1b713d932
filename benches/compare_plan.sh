#!/usr/bin/env bash
# vlamotor `bench plan` and the OMPL RRT-Connect anchor (benches/anchors_plan.py) on the same
# problems, with the same safety margin, printed side by side.
#
#   benches/compare_plan.sh                      # margin 0.01 m, OMPL simplifyMax
#   MARGIN=0 benches/compare_plan.sh             # vlamotor bench plan's own default margin
#   benches/compare_plan.sh --simplify shortcut  # extra arguments go to anchors_plan.py
#
# MARGIN defaults to 0.01 m, not `bench plan`'s 0: at 0 vlamotor's box-box and parry-based
# distances report overlapping solids as 0, which is not below a margin of 0, so finger boxes
# inside a box go unseen there (see the report in the commit that added this script).
set -euo pipefail
cd "$(dirname "$0")/.."
PROBLEMS=${PROBLEMS:-benches/problems/tabletop_plan.json}
MARGIN=${MARGIN:-0.01}
PYTHON=${PYTHON:-python3}

if ! "$PYTHON" -c "import ompl, numpy" 2>/dev/null; then
    "$PYTHON" -m pip install --quiet ompl numpy
fi

out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "load: $(uptime)" >&2
# bench plan exits 1 when a problem fails or a path is invalid: still print the figures.
cargo run --release --quiet -- bench plan --problems "$PROBLEMS" --margin "$MARGIN" --format json \
    > "$out/vlamotor.json" || [ -s "$out/vlamotor.json" ]
"$PYTHON" benches/anchors_plan.py "$PROBLEMS" --margin "$MARGIN" "$@" > "$out/ompl.json"

"$PYTHON" - "$out/vlamotor.json" "$out/ompl.json" "$MARGIN" <<'PY'
import json, sys
v, o = (json.load(open(p)) for p in sys.argv[1:3])
print(f"problems: {v['n']}, margin {sys.argv[3]} m")
print(f"{'':22}{'vlamotor':>14}{'OMPL (Python)':>16}")
rows = [("solved", "solved", "{:.0f}"), ("success_rate", "success_rate", "{:.3f}"),
        ("median_us", "median_us", "{:.0f}"), ("mean_us", "mean_us", "{:.0f}"),
        ("p99_us", "p99_us", "{:.0f}"), ("valid_paths", "valid_paths", "{:.0f}")]
for label, key, fmt in rows:
    print(f"{label:22}{fmt.format(v[key]):>14}{fmt.format(o[key]):>16}")
print(f"{'one check, us':22}{v['collision_check_us']:>14.2f}{o['us_per_check_in_planning']:>16.1f}")
print(f"{'searched / direct':22}{str(v['searched']) + ' searched':>14}{str(o['direct_edge_free']) + ' direct free':>16}")
print(f"OMPL: {o['anchor']}; solve median {o['solve_median_us']:.0f} us, simplify median "
      f"{o['simplify_median_us']:.0f} us, IK (untimed) {o['ik_mean_us']:.0f} us mean, {o['checks_per_problem']:.0f} checks/problem")
for name, d in (("vlamotor", v), ("OMPL", o)):
    for i, f in d["failures"][:5]:
        print(f"  {name} problem {i}: {f}")
PY

#!/usr/bin/env bash
# Side-by-side: `vlamotor bench select` (Rust, faer) against numpy's brute force
# (OpenBLAS) on the same sizes. Installs numpy with pip if it is missing.
#
#   benches/select_compare.sh [N_TRAIN [N_CAND [DIM]]]     (default 100000 2000 4096)
#
# The two run one after the other, never together, and the load average is
# printed before each so that contention from other jobs is visible.
set -euo pipefail
cd "$(dirname "$0")/.."

n_train=${1:-100000}
n_cand=${2:-2000}
dim=${3:-4096}
python=${PYTHON:-python3}

if ! "$python" -c 'import numpy' 2>/dev/null; then
    echo "installing numpy…" >&2
    "$python" -m pip install --quiet numpy
fi
cargo build --release --quiet --bin vlamotor

echo "load average: $(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo unknown)"
rust=$(target/release/vlamotor bench select --n-train "$n_train" --n-cand "$n_cand" --dim "$dim" --format json)
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo unknown)"
numpy=$("$python" benches/select_numpy.py --n-train "$n_train" --n-cand "$n_cand" --dim "$dim" --json)

RUST="$rust" NUMPY="$numpy" "$python" - <<'PY'
import json, os
r = json.loads(os.environ["RUST"])
n = json.loads(os.environ["NUMPY"])
rt, nt = r["timings_ms"], n["timings_ms"]
print(f"exact {r['k_train']}-NN, {r['n_cand']} candidates x {r['n_train']} training x {r['dim']} dims")
print(f"{'':22}{'vlamotor (Rust)':>18}{'numpy':>14}")
print(f"{'normalise / check':22}{rt['check']:>15.0f} ms{nt['normalise']:>11.0f} ms")
print(f"{'search':22}{rt['knn']:>15.0f} ms{nt['search']:>11.0f} ms")
print(f"{'total':22}{rt['check'] + rt['knn']:>15.0f} ms{nt['total']:>11.0f} ms")
print(f"{'GFLOP/s (search)':22}{r['knn_gflops']:>18}{n['search_gflops']:>14}")
print(f"rest of the selection (uncertainty + {r['strategy']}): {rt['uncertainty'] + rt['strategy']:.0f} ms")
PY

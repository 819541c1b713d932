#!/usr/bin/env bash
# Fuzz vlamotor's loaders for a bounded time, starting from the seeds.
#
#   fuzz/run.sh [SECONDS_PER_TARGET] [TARGET...]     (default: 60 s, every target)
#
# Needs cargo-fuzz (`cargo install cargo-fuzz --locked`). cargo-fuzz asks for nightly
# compiler flags (the sanitizer); RUSTC_BOOTSTRAP=1 lets the stable toolchain take them.
# Crashes land in fuzz/artifacts/TARGET/; the script exits 1 when a run found one. Copy a
# crash into fuzz/seeds/TARGET/ once it is fixed, so tests/fuzz_seeds.rs keeps it fixed.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
export RUSTC_BOOTSTRAP=1
if [ $# -gt 0 ]; then
  targets=("$@")
else
  mapfile -t targets < <(cargo fuzz list)
fi
shopt -s nullglob
found=0
for target in "${targets[@]}"; do
  corpus=fuzz/corpus/$target
  mkdir -p "$corpus"
  while read -r name pattern; do
    [ "$name" = "$target" ] || continue
    # Word splitting is wanted: the pattern's `*` expands here.
    # shellcheck disable=SC2086
    for seed in $pattern; do cp -- "$seed" "$corpus/"; done
  done < <(grep -v '^#' fuzz/seeds.list)
  for seed in fuzz/seeds/"$target"/*; do cp -- "$seed" "$corpus/"; done
  echo "== $target: ${seconds} s from $(ls "$corpus" | wc -l) inputs"
  if ! cargo fuzz run --release "$target" "$corpus" -- \
      -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 -max_len=65536 \
      -print_final_stats=1; then
    found=1
  fi
done
exit $found

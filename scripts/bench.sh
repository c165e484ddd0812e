#!/usr/bin/env bash
# Builds and runs the Google Benchmark cases under bench/ (Release). Benchmarks are not tests:
# their numbers go into docs/performance.md and the issues' closing notes.
#   scripts/bench.sh [--benchmark_filter=REGEX] [other Google Benchmark flags]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${MLPGR_BUILD_DIR:-$root/build}

"$root/scripts/install-deps.sh"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j "$(nproc)"
for b in "$build"/bench/bench_*; do
  [ -x "$b" ] || continue
  echo "== $(basename "$b")"
  "$b" "$@"
done

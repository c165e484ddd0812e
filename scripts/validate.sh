#!/usr/bin/env bash
# Full-resolution validation runs (not CI): queues the cases of ../shared/spec/validation.md that
# the solver implements so far, runs them (`mlpgr-runner queue run --jobs 2`), measures every
# acceptance quantity with mlpgr-postproc and regenerates docs/validation.md. Re-running resumes
# the queue (finished jobs are kept); MLPGR_VALIDATE_DIR moves it (default build/validate).
#   scripts/validate.sh            # build if needed, run, report
#   scripts/validate.sh --report   # only regenerate docs/validation.md from the finished runs
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${MLPGR_BUILD_DIR:-$root/build}
work=${MLPGR_VALIDATE_DIR:-$build/validate}
queue=$work/queue

if [[ "${1:-}" != "--report" ]]; then
  if [[ ! -x "$build/bin/mlpgr-runner" || ! -x "$build/bin/mlpgr-postproc" ]]; then
    cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release
    cmake --build "$build" -j "$(nproc)"
  fi
  mkdir -p "$work"
  start=$(date +%s)
  if [[ ! -d "$queue" ]]; then
    "$build/bin/mlpgr-runner" queue add --queue "$queue" \
      "$root/cases/two-layer-hydrostatic.json" "$root/cases/rayleigh-taylor-linear.json" \
      "$root/cases/rayleigh-taylor.json"
  fi
  # A job that fails numerically is reported as such below; the queue carries on with the others.
  "$build/bin/mlpgr-runner" queue run --queue "$queue" --jobs 2 || true
  echo "$(( $(date +%s) - start ))" > "$work/wall_seconds"
fi
/usr/bin/python3 "$root/scripts/validate_report.py" --build "$build" --queue "$queue" \
  --wall "$work/wall_seconds" --out "$root/docs/validation.md"
echo "wrote $root/docs/validation.md"

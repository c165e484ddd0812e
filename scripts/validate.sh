#!/usr/bin/env bash
# Full-resolution validation runs (not CI, hours of CPU): queues every case of
# ../shared/spec/validation.md with all the variants of its sweep, runs them
# (`mlpgr-runner queue run --jobs 2`), measures every acceptance quantity with mlpgr-postproc and
# regenerates docs/validation.md (scripts/validate_report.py).
#
#   scripts/validate.sh                      # build, queue and run every case, report
#   scripts/validate.sh --cases A,B          # only cases A and B (each in its own queue), then report
#   scripts/validate.sh --cases A --fresh    # start A over: its earlier jobs move to WORK/previous/
#   scripts/validate.sh --quick ...          # without the three most expensive variants (most of the hours):
#                                            # capillary-wave at 128 per wavelength, rayleigh-taylor at
#                                            # 120 x 240 and bubble-hysing-tc1 at dx = 1/160; the report lists
#                                            # them as not run
#   scripts/validate.sh --report             # only regenerate docs/validation.md (all cases) from the runs there are
#   scripts/validate.sh --list               # the case names
#
# Queues live under WORK = MLPGR_VALIDATE_DIR (default BUILD/validate): WORK/queue for the whole
# set, WORK/queue-<case> for a case run with --cases, so rerunning one case never runs another. Re-running
# resumes a queue: finished jobs are kept, interrupted ones continue, failed ones are not retried
# (use --fresh after a fix). The report shows, for each variant of each case, the most recently added
# job of any of these queues. Wall time of each queue run: WORK/wall_seconds (WORK/queue) and
# WORK/wall_seconds-<case>.
#
# Environment: MLPGR_BUILD_DIR (default build), MLPGR_VALIDATE_DIR, MLPGR_VALIDATE_JOBS (jobs side
# by side, default 2), MLPGR_VALIDATE_THREADS (OpenMP threads of each job, default processors / jobs),
# MLPGR_VALIDATE_CASES (directory of the manifests, default cases/; a directory
# of shortened copies tests this script), MLPGR_VALIDATE_OUT (the report, default docs/validation.md;
# its figures go to validation/ beside it).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${MLPGR_BUILD_DIR:-$root/build}
work=${MLPGR_VALIDATE_DIR:-$build/validate}
manifests=${MLPGR_VALIDATE_CASES:-$root/cases}
jobs=${MLPGR_VALIDATE_JOBS:-2}
threads=${MLPGR_VALIDATE_THREADS:-}
out=${MLPGR_VALIDATE_OUT:-$root/docs/validation.md}
# In queue order: the main case first, then the rest of validation.md.
all_cases=(bubble-hysing-tc1 square-droplet capillary-wave rayleigh-taylor-linear rayleigh-taylor
           two-layer-hydrostatic)

usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; }

report_only=0 fresh=0 quick=0 selected=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --report) report_only=1 ;;
    --fresh) fresh=1 ;;
    --quick) quick=1 ;;
    --cases) [[ $# -ge 2 ]] || { echo "validate.sh: --cases needs a comma-separated list" >&2; exit 2; }
             selected=$2; shift ;;
    --cases=*) selected=${1#--cases=} ;;
    --list) printf '%s\n' "${all_cases[@]}"; exit 0 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "validate.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done

cases=()
if [[ -n "$selected" ]]; then
  IFS=, read -r -a cases <<< "$selected"
  for c in "${cases[@]}"; do
    if [[ ! " ${all_cases[*]} " == *" $c "* ]]; then
      echo "validate.sh: unknown case '$c' (one of: ${all_cases[*]})" >&2; exit 2
    fi
  done
fi

report() {
  /usr/bin/python3 "$root/scripts/validate_report.py" --build "$build" --work "$work" --out "$out"
  echo "wrote $out"
}

if [[ $report_only == 1 ]]; then
  report
  exit 0
fi

# Always (incrementally) built, so that the runs use the sources as they are.
[[ -f "$build/CMakeCache.txt" ]] || cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j "$(nproc)" --target mlpgr-runner mlpgr-postproc
mkdir -p "$work"
if [[ $quick == 1 ]]; then
  # The same manifests with the finest spacing of these three sweeps left out: the other variants
  # are the same jobs as in a full run (a later full run keeps them and adds the rest).
  quick_dir="$work/quick-cases"
  mkdir -p "$quick_dir"
  cp "$manifests"/*.json "$quick_dir/"
  /usr/bin/python3 - "$quick_dir" <<'PY'
import json, os, sys
for name in ("capillary-wave", "rayleigh-taylor", "bubble-hysing-tc1"):
    path = f"{sys.argv[1]}/{name}.json"
    if not os.path.exists(path):
        continue
    case = json.load(open(path))
    spacings = case.get("sweep", {}).get("particles.spacing")
    if spacings and len(spacings) > 1:
        case["sweep"]["particles.spacing"] = [s for s in spacings if s != min(spacings)]
        json.dump(case, open(path, "w"), indent=2)
PY
  manifests=$quick_dir
fi

# run_queue QUEUE WALLFILE CASE...: add the cases' manifests (a job already there is skipped), run
# the queue, record its wall time. A job that fails is reported as such; the queue goes on.
run_queue() {
  local queue=$1 wall=$2; shift 2
  local files=() c
  for c in "$@"; do files+=("$manifests/$c.json"); done
  if [[ $fresh == 1 && -d "$queue" ]]; then
    local keep
    keep="$work/previous/$(date +%Y%m%dT%H%M%S)"
    mkdir -p "$keep"
    mv "$queue" "$keep/"
    echo "moved the earlier $(basename "$queue") to $keep/ (delete it when no longer needed)"
  fi
  "$build/bin/mlpgr-runner" queue add --queue "$queue" "${files[@]}"
  local start status=0
  start=$(date +%s)
  "$build/bin/mlpgr-runner" queue run --queue "$queue" --jobs "$jobs" ${threads:+--threads "$threads"} || status=$?
  echo "$(( $(date +%s) - start )) $(date -u +%Y-%m-%dT%H:%M:%SZ) $*" > "$wall"
  "$build/bin/mlpgr-runner" queue list --queue "$queue"
  # 75: the queue was interrupted (SIGINT/SIGTERM); its jobs checkpointed and the next run resumes.
  if [[ $status == 75 ]]; then
    echo "validate.sh: interrupted; run the same command again to resume" >&2
    report
    exit 75
  elif [[ $status != 0 ]]; then
    echo "validate.sh: queue run on $queue failed (exit $status)" >&2
    exit "$status"
  fi
}

if [[ ${#cases[@]} -eq 0 ]]; then
  run_queue "$work/queue" "$work/wall_seconds" "${all_cases[@]}"
else
  for c in "${cases[@]}"; do
    run_queue "$work/queue-$c" "$work/wall_seconds-$c" "$c"
  done
fi
report

#!/usr/bin/env bash
# Benchmarks (not tests: their numbers go into docs/performance.md and the issues' closing notes).
#
#   scripts/bench.sh [--benchmark_filter=REGEX] [other Google Benchmark flags]
#       builds (Release) and runs the Google Benchmark cases under bench/
#   scripts/bench.sh case [options]
#       the rising bubble (cases/bubble-hysing-tc1.json) with mlpgr and with OpenFOAM's interFoam,
#       side by side, in alternation (mlpgr, interFoam, mlpgr, ...), and one table of wall time,
#       steps, time per step, peak memory, errors against Hysing et al. (2009) and the wall-time
#       ratio mlpgr / interFoam; the table also goes into docs/performance.md (between markers).
#
# Options of `case`:
#   --end T               end time (default: the manifest's time.end, 3)
#   --resolutions LIST    1/dx, comma-separated; interFoam gets N x 2N cells (default 40,80,160)
#   --mlpgr-resolutions LIST, --foam-resolutions LIST
#                         the resolutions of one code only (default: --resolutions)
#   --threads LIST        OpenMP threads of the mlpgr runs (default 1,2)
#   --foam-cores LIST     MPI processes of the interFoam runs (default 1)
#   --codes LIST          mlpgr, interfoam or both (default mlpgr,interfoam)
#   --max-wall S          stop each mlpgr run after S seconds (its row then says "interrupted")
#   --install-openfoam    install Debian's openfoam package (apt-get, as root) if interFoam is missing;
#                         without it and without interFoam on PATH the interFoam rows say "not installed"
#   --reuse               keep the result of a run already in the work directory with the same
#                         parameters instead of running it again
#   --case FILE           the manifest (default cases/bubble-hysing-tc1.json)
#   --work DIR            run directories and results (default BUILD/bench-case)
#   --no-doc              print the table only; leave docs/performance.md alone
#
# Environment: MLPGR_BUILD_DIR (default build): where mlpgr-runner and mlpgr-postproc are (built
# there, Release, if missing).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${MLPGR_BUILD_DIR:-$root/build}
python=/usr/bin/python3

usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; }

if [ "${1:-}" != "case" ]; then
  case "${1:-}" in -h|--help) usage; exit 0 ;; esac
  "$root/scripts/install-deps.sh"
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$build" -j "$(nproc)"
  for b in "$build"/bench/bench_*; do
    [ -x "$b" ] || continue
    echo "== $(basename "$b")"
    "$b" "$@"
  done
  exit 0
fi
shift

manifest=$root/cases/bubble-hysing-tc1.json
end="" resolutions=40,80,160 mlpgr_res="" foam_res="" threads=1,2 foam_cores=1 codes=mlpgr,interfoam max_wall=""
install=0 reuse=0 doc=1 work=""
need() { [ $# -ge 2 ] || { echo "bench.sh case: $1 needs a value (see --help)" >&2; exit 2; }; }
while [ $# -gt 0 ]; do
  case "$1" in
    --end) need "$@"; end=$2; shift ;;
    --resolutions) need "$@"; resolutions=$2; shift ;;
    --mlpgr-resolutions) need "$@"; mlpgr_res=$2; shift ;;
    --foam-resolutions) need "$@"; foam_res=$2; shift ;;
    --threads) need "$@"; threads=$2; shift ;;
    --foam-cores) need "$@"; foam_cores=$2; shift ;;
    --codes) need "$@"; codes=$2; shift ;;
    --max-wall) need "$@"; max_wall=$2; shift ;;
    --case) need "$@"; manifest=$(realpath "$2"); shift ;;
    --work) need "$@"; work=$2; shift ;;
    --install-openfoam) install=1 ;;
    --reuse) reuse=1 ;;
    --no-doc) doc=0 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "bench.sh case: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
work=$(realpath -m "${work:-$build/bench-case}")
[ -f "$manifest" ] || { echo "bench.sh case: $manifest: no such manifest" >&2; exit 2; }
[ -n "$end" ] || end=$("$python" -c 'import json,sys; print(json.load(open(sys.argv[1]))["time"]["end"])' "$manifest")
IFS=, read -r -a mlpgr_res_list <<<"${mlpgr_res:-$resolutions}"
IFS=, read -r -a foam_res_list <<<"${foam_res:-$resolutions}"
mapfile -t res_list < <(printf '%s\n' "${mlpgr_res_list[@]}" "${foam_res_list[@]}" | sort -n -u)
in_list() { local x=$1; shift; [[ " $* " == *" $x "* ]]; }
IFS=, read -r -a thread_list <<<"$threads"
IFS=, read -r -a core_list <<<"$foam_cores"
for v in "${res_list[@]}" "${thread_list[@]}" "${core_list[@]}"; do
  [[ $v =~ ^[1-9][0-9]*$ ]] || { echo "bench.sh case: '$v' is not a positive integer" >&2; exit 2; }
done
run_mlpgr=0 run_foam=0
IFS=, read -r -a code_list <<<"$codes"
for c in "${code_list[@]}"; do
  case "$c" in
    mlpgr) run_mlpgr=1 ;;
    interfoam|interFoam) run_foam=1 ;;
    *) echo "bench.sh case: unknown code '$c' (mlpgr, interfoam)" >&2; exit 2 ;;
  esac
done
[ -x /usr/bin/time ] || { echo "bench.sh case: /usr/bin/time is missing (apt-get install time)" >&2; exit 2; }

export WM_PROJECT_DIR=${WM_PROJECT_DIR:-/usr/share/openfoam}
have_foam() { command -v interFoam >/dev/null 2>&1 && command -v blockMesh >/dev/null 2>&1; }
if [ $run_foam = 1 ] && ! have_foam && [ $install = 1 ]; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "bench.sh case: --install-openfoam needs root (apt-get install openfoam)" >&2
    exit 2
  fi
  echo "bench.sh case: installing Debian's openfoam package"
  export DEBIAN_FRONTEND=noninteractive
  apt-get -o DPkg::Lock::Timeout=600 update -q
  apt-get -o DPkg::Lock::Timeout=600 install -y -q --no-install-recommends openfoam time
fi
foam_ok=0
if [ $run_foam = 1 ]; then
  if have_foam; then
    foam_ok=1
  else
    echo "bench.sh case: interFoam is not installed (use --install-openfoam): its rows say so" >&2
  fi
fi

if [ $run_mlpgr = 1 ] && [[ ! -x "$build/bin/mlpgr-runner" || ! -x "$build/bin/mlpgr-postproc" ]]; then
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$build" -j "$(nproc)" --target mlpgr-runner mlpgr-postproc
fi
mkdir -p "$work"

results=()
reused=0
own_cpu=0
busy() { awk '/^cpu /{print $2 + $3 + $4 + $7 + $8 + $9}' /proc/stat; }
cpu_of() { awk -F': ' '/User time|System time/{s += $2} END {print s + 0}' "$1" 2>/dev/null || echo 0; }
reusable() { [ $reuse = 1 ] && [ -f "$1" ]; }
# others_cores B0 T0 TIMEFILE: cores that other processes used on average since (B0, T0), from the
# busy time in /proc/stat minus the run's own CPU time.
others_cores() {
  awk -v b0="$1" -v b1="$(busy)" -v t0="$2" -v t1="$(date +%s.%N)" -v own="$(cpu_of "$3")" -v hz="$(getconf CLK_TCK)" \
    'BEGIN { w = t1 - t0; printf "%.2f", (w > 0 ? ((b1 - b0) / hz - own) / w : 0) }'
}

# bench_mlpgr RES THREADS
bench_mlpgr() {
  local res=$1 th=$2 name dir spacing rc=0 extra=()
  name=mlpgr-r$res-t$th-e$end
  dir=$work/$name
  if reusable "$dir.json"; then echo "  $name: reused"; results+=("$dir.json"); reused=$((reused + 1)); return; fi
  spacing=$(awk -v r="$res" 'BEGIN { printf "%.17g", 1 / r }')
  [ -n "$max_wall" ] && extra=(--max-wall "$max_wall")
  rm -rf "$dir" "$dir.time"
  echo "  $name: mlpgr-runner, dx = 1/$res, $th thread(s), to t = $end ..."
  local rb0 rt0
  rb0=$(busy) rt0=$(date +%s.%N)
  OMP_NUM_THREADS=$th /usr/bin/time -v -o "$dir.time" "$build/bin/mlpgr-runner" run "$manifest" --out "$dir" \
    --threads "$th" --set "particles.spacing=$spacing" --end-time "$end" --quiet "${extra[@]}" \
    >"$dir.out" 2>&1 || rc=$?
  own_cpu=$(awk -v a="$own_cpu" -v b="$(cpu_of "$dir.time")" 'BEGIN { print a + b }')
  "$python" "$root/scripts/bench_case.py" mlpgr "$dir" --postproc "$build/bin/mlpgr-postproc" \
    --time-file "$dir.time" --resolution "$res" --threads "$th" --others-cores "$(others_cores "$rb0" "$rt0" "$dir.time")" \
    --out "$dir.json"
  echo "    exit $rc: $("$python" -c 'import json,sys; r=json.load(open(sys.argv[1])); print(r["state"], "at t =", round(r["time"], 4), "after", r["steps"], "steps,", None if r["wall_s"] is None else round(r["wall_s"], 1), "s")' "$dir.json")"
  results+=("$dir.json")
}

# bench_foam RES CORES
bench_foam() {
  local res=$1 cores=$2 name dir rc=0
  name=interfoam-n$res-c$cores-e$end
  dir=$work/$name
  if [ $foam_ok = 0 ]; then
    "$python" "$root/scripts/bench_case.py" not-installed --resolution "$res" --cores "$cores" --end "$end" \
      --out "$dir.json"
    results+=("$dir.json")
    return
  fi
  if reusable "$dir.json"; then echo "  $name: reused"; results+=("$dir.json"); reused=$((reused + 1)); return; fi
  rm -rf "$dir"
  "$python" "$root/bench/peer/openfoam/make_case.py" "$manifest" --cells "$res" --end "$end" --out "$dir" | sed 's/^/  /'
  echo "  $name: interFoam, $res x $((2 * res)) cells, $cores core(s), to t = $end ..."
  local rb0 rt0
  rb0=$(busy) rt0=$(date +%s.%N)
  "$root/bench/peer/openfoam/run.sh" "$dir" "$cores" || rc=$?
  local others
  others=$(others_cores "$rb0" "$rt0" "$dir/log.time")
  own_cpu=$(awk -v a="$own_cpu" -v b="$(cpu_of "$dir/log.time")" 'BEGIN { print a + b }')
  "$python" "$root/scripts/bench_case.py" interfoam "$dir" --time-file "$dir/log.time" --resolution "$res" \
    --cores "$cores" --exit-code "$rc" --others-cores "$others" --out "$dir.json"
  echo "    exit $rc: $("$python" -c 'import json,sys; r=json.load(open(sys.argv[1])); print(r["state"], "at t =", round(r["time"], 4), "after", r["steps"], "steps,", None if r["wall_s"] is None else round(r["wall_s"], 1), "s")' "$dir.json")"
  results+=("$dir.json")
}

load_before=$(cut -d' ' -f1-3 /proc/loadavg)
b0=$(busy)
t0=$(date +%s.%N)
n=${#thread_list[@]}
[ ${#core_list[@]} -gt "$n" ] && n=${#core_list[@]}
for res in "${res_list[@]}"; do
  echo "== resolution 1/$res"
  for ((i = 0; i < n; i++)); do
    if [ $run_mlpgr = 1 ] && [ $i -lt ${#thread_list[@]} ] && in_list "$res" "${mlpgr_res_list[@]}"; then
      bench_mlpgr "$res" "${thread_list[$i]}"
    fi
    if [ $run_foam = 1 ] && [ $i -lt ${#core_list[@]} ] && in_list "$res" "${foam_res_list[@]}"; then
      bench_foam "$res" "${core_list[$i]}"
    fi
  done
done
t1=$(date +%s.%N)
b1=$(busy)
load_after=$(cut -d' ' -f1-3 /proc/loadavg)

header=$work/header.md
{
  commit=$(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo unknown)
  dirty=$(git -C "$root" status --porcelain --untracked-files=no 2>/dev/null | grep -q . && echo " + local changes" || true)
  echo "Table made $(date -u +'%Y-%m-%d %H:%M UTC') at commit \`$commit\`$dirty on $(nproc) cores ($(awk -F': ' '/model name/{print $2; exit}' /proc/cpuinfo))."
  echo "Command: \`scripts/bench.sh case --end $end --mlpgr-resolutions ${mlpgr_res:-$resolutions} --foam-resolutions ${foam_res:-$resolutions} --threads $threads --foam-cores $foam_cores --codes $codes${max_wall:+ --max-wall $max_wall}\`."
  awk -v b0="$b0" -v b1="$b1" -v t0="$t0" -v t1="$t1" -v own="$own_cpu" -v hz="$(getconf CLK_TCK)" \
      -v lb="$load_before" -v la="$load_after" \
    'BEGIN { wall = t1 - t0; others = (b1 - b0) / hz - own;
             if (wall > 1) printf "The runs of this invocation took %.0f s; other processes used %.2f cores on average meanwhile (load %s before, %s after), so the times are upper bounds.\n", wall, others / wall, lb, la }'
  if [ "$reused" -gt 0 ]; then
    echo "$reused of the ${#results[@]} results come from earlier runs in the work directory (--reuse)."
  fi
} >"$header"
echo
doc_args=()
[ $doc = 1 ] && doc_args=(--doc "$root/docs/performance.md" --header-file "$header")
"$python" "$root/scripts/bench_case.py" table "${results[@]}" "${doc_args[@]}"

#!/usr/bin/env bash
# Turns the JSON output of bench_step (bench/step.cpp) into the markdown table of docs/performance.md,
# with the exponent b of step time ~ N^b (least squares of log t on log N over the 1-thread runs of
# each solver) and the 2-thread speed-up t(1 thread) / t(2 threads) per N.
#   scripts/bench-table.sh step.json [more.json ...] # table of existing bench_step JSON outputs: each
#                                                    # entry is the median over the files that hold it
#   scripts/bench-table.sh --run step.json [flags]   # run bench_step first (built in
#                                                    # ${MLPGR_BUILD_DIR:-build}, e.g. by scripts/bench.sh)
# With --run it also prints how many cores other processes used on average during the run (busy
# time in /proc/stat minus bench_step's own CPU time): on a shared machine the 2-thread numbers mean
# little when that is well above 0.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
if [ "${1:-}" = "--run" ]; then
  shift
  [ $# -ge 1 ] || { echo "usage: $0 --run out.json [bench_step flags]" >&2; exit 2; }
  out=$1
  shift
  exe=${MLPGR_BUILD_DIR:-$root/build}/bench/bench_step
  busy() { awk '/^cpu /{print $2 + $3 + $4 + $7 + $8 + $9}' /proc/stat; }
  b0=$(busy)
  t0=$(date +%s.%N)
  echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
  /usr/bin/time -f "%U %S" -o "$out.cpu" "$exe" --benchmark_out="$out" --benchmark_out_format=json "$@" >&2
  t1=$(date +%s.%N)
  b1=$(busy)
  echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
  read -r user sys <"$out.cpu"
  rm -f "$out.cpu"
  awk -v b0="$b0" -v b1="$b1" -v t0="$t0" -v t1="$t1" -v u="$user" -v s="$sys" -v hz="$(getconf CLK_TCK)" \
    'BEGIN { wall = t1 - t0; others = (b1 - b0) / hz - u - s;
             printf "run took %.0f s; bench_step used %.2f cores, other processes %.2f cores on average\n\n",
                    wall, (u + s) / wall, others / wall }'
  set -- "$out"
fi
[ $# -ge 1 ] || { echo "usage: $0 [--run] bench_step.json [more.json ...]" >&2; exit 2; }
python3 - "$@" <<'EOF'
import json, math, re, statistics, sys

solver_name = {0: "GMRES+AMG", 1: "UMFPACK"}  # solver 0: the iterative default (bench/step.cpp)
runs = {}
for f in sys.argv[1:]:
    for b in json.load(open(f))["benchmarks"]:
        m = re.match(r"BM_Step/N:(\d+)/threads:(\d+)/solver:(\d+)", b["name"])
        if not m or b.get("run_type", "iteration") != "iteration":
            continue
        runs.setdefault(tuple(int(g) for g in m.groups()), []).append(b)
metrics = ["real_time", "particles", "iterations"] + [p + "_ms" for p in
           ("neighbours", "viscous", "assembly", "solve", "correction", "rest", "total")]
rows = {}
for key, bs in runs.items():
    failed = [b for b in bs if b.get("error_occurred")]
    if failed:
        rows[key] = failed[0]
        continue
    assert all(b["time_unit"] == "ms" for b in bs)
    rows[key] = {k: statistics.median(b[k] for b in bs) for k in metrics}
    # mls_ms (the MLS part of assembly) is missing in files from before it was counted.
    rows[key]["mls_ms"] = statistics.median(b["mls_ms"] for b in bs) if all("mls_ms" in b for b in bs) else math.nan
    rows[key].update(time_unit="ms", runs=len(bs))

if len(sys.argv) > 2:
    print(f"Median over {len(sys.argv) - 1} files (runs per entry: "
          f"{', '.join(sorted({str(b.get('runs', 1)) for b in rows.values()}))}).\n")
print("| solver | N (fluid) | threads | ms/step | neighbours | viscous | assembly | of which MLS | solve | correction | rest | iterations |")
print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
for (n, t, s), b in sorted(rows.items(), key=lambda kv: (kv[0][2], kv[0][0], kv[0][1])):
    if b.get("error_occurred"):
        print(f"| {solver_name[s]} | {n} | {t} | failed: {b.get('error_message', '')} | | | | | | | | |")
        continue
    c = lambda k: "n/a" if math.isnan(b[k]) else f"{b[k]:.1f}" if b[k] >= 1 else f"{b[k]:.2f}"
    print(f"| {solver_name[s]} | {int(b['particles'])} | {t} | {b['real_time']:.1f} | {c('neighbours_ms')} | "
          f"{c('viscous_ms')} | {c('assembly_ms')} | {c('mls_ms')} | {c('solve_ms')} | {c('correction_ms')} | {c('rest_ms')} | "
          f"{b['iterations']:.1f} |")

def slope(points):
    xs = [math.log(p) for p, _ in points]
    ys = [math.log(q) for _, q in points]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)

print()
for s in sorted({k[2] for k in rows}):
    ok = {k: b for k, b in rows.items() if k[2] == s and not b.get("error_occurred")}
    one = sorted((b["particles"], b["real_time"]) for k, b in ok.items() if k[1] == 1)
    if len(one) >= 2:
        no_solve = sorted((b["particles"], b["real_time"] - b["solve_ms"]) for k, b in ok.items() if k[1] == 1)
        print(f"- {solver_name[s]}: b = {slope(one):.3f} over N = {', '.join(str(int(p)) for p, _ in one)} "
              f"(1 thread); without the solve, b = {slope(no_solve):.3f}")
    for n in sorted({k[0] for k in ok}):
        if (n, 1, s) in ok and (n, 2, s) in ok:
            a, c = ok[(n, 1, s)], ok[(n, 2, s)]
            parts = ", ".join(f"{p} {a[p + '_ms'] / c[p + '_ms']:.2f}" for p in ("neighbours", "viscous", "assembly", "solve"))
            print(f"- {solver_name[s]}, N = {int(a['particles'])}: 2-thread speed-up {a['real_time'] / c['real_time']:.2f} ({parts})")
EOF

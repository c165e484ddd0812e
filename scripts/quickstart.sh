#!/usr/bin/env bash
# Quick start: installs the dependencies (Debian packages), builds mlpgr and runs the main job, the
# rising bubble of Hysing et al. (2009) test case 1 at dx = 1/40 (cases/bubble-hysing-tc1.json, to
# t = 3) with a progress line. Then it prints the benchmark quantities (centroid y(3), max rise
# velocity and its time, min circularity) next to Hysing's values with the relative errors, writes
# ParaView files (`mlpgr-postproc vtk`) and the bubble plots (`mlpgr-postproc plot bubble`), and says
# where they are.
#
# The run goes to DIR/bubble-hysing-tc1, DIR = MLPGR_QUICKSTART_DIR (default build/quickstart).
# MLPGR_QUICKSTART_END=T stops it at t = T instead (a short try of the whole script; its run is
# DIR/bubble-hysing-tc1_end-T). Running the script again reuses a finished run, resumes an
# interrupted one (Ctrl-C writes a checkpoint) and starts a failed one over.
# Exit code: 0 when the run reached its end; 3 when it failed numerically and 75 when it was
# interrupted (the quantities up to the time it reached are printed either way); others as the
# runner's (docs/user-guide.md, "Exit codes").
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${MLPGR_BUILD_DIR:-$root/build}
dir=${MLPGR_QUICKSTART_DIR:-$build/quickstart}
end=${MLPGR_QUICKSTART_END:-}
manifest=$root/cases/bubble-hysing-tc1.json
hysing=$root/../shared/reference/hysing_c1g3l4.txt  # MooNMD curve for the plots, when it is there

"$root/scripts/install-deps.sh"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j "$(nproc)"

runner=$build/bin/mlpgr-runner
postproc=$build/bin/mlpgr-postproc
run=$dir/bubble-hysing-tc1${end:+_end-$end}
mkdir -p "$dir"

if [[ -f "$run/status.json" ]] && grep -q '"state": *"failed"' "$run/status.json"; then
  echo "quickstart: the run in $run failed before; starting it over"
  rm -rf "$run"
fi

echo
echo "quickstart: rising bubble (Hysing test case 1), dx = 1/40, to t = ${end:-3}, in $run"
code=0
"$runner" run "$manifest" --out "$run" ${end:+--end-time "$end"} || code=$?
if [[ $code == 2 || ! -f "$run/status.json" ]]; then
  # 2: bad input, e.g. $run holds a run of another case (the manifest changed): nothing was touched.
  echo "quickstart: mlpgr-runner run refused to run (exit $code, see above); to start over, delete $run" >&2
  exit "$code"
fi

metrics=$dir/bubble-metrics${end:+_end-$end}.csv
"$postproc" metrics "$run" --fluid gas --out "$metrics"

# The benchmark quantities from the metrics CSV, next to Hysing et al.'s (TP2D) values.
/usr/bin/python3 - "$metrics" "$run/status.json" "$root/scripts" <<'EOF'
import csv, json, sys
sys.path.insert(0, sys.argv[3])
from series_extrema import extremum
rows = list(csv.DictReader(open(sys.argv[1])))
status = json.load(open(sys.argv[2]))
t = [float(r["time"]) for r in rows]
col = lambda k: [float(r[k]) for r in rows]
yc, vy, circ = col("centroid_y"), col("velocity_y"), col("circularity")
vmax, t_vmax = extremum(t, vy, "max")    # the vertex of a parabola through the samples near the extreme
cmin, t_cmin = extremum(t, circ, "min")
whole = status.get("state") == "done" and t[-1] >= 3.0 - 1e-9
print()
print(f"Run {status.get('state')} at t = {float(status.get('time', t[-1])):.4g}"
      + ("" if whole else f" (the benchmark runs to t = 3): quantities up to the last snapshot, t = {t[-1]:.4g}"))
print(f"{'quantity':<30}{'mlpgr':>10}{'Hysing':>10}{'error':>11}")
def line(name, value, ref, at=None, at_ref=None):
    err = f"{100 * (value - ref) / ref:+.2f} %"
    print(f"{name:<30}{value:>10.4f}{ref:>10.4f}{err:>11}"
          + (f"   at t = {at:.4f} (Hysing {at_ref:.4f}, {at - at_ref:+.4f})" if at is not None else ""))
if t[-1] >= 3.0 - 1e-9:
    y3 = next(y for tt, y in zip(t, yc) if tt >= 3.0 - 1e-9)
    line("centroid y(3)", y3, 1.0813)
else:
    print(f"{'centroid y(3)':<30}{'n/a':>10}{1.0813:>10.4f}{'':>11}   not reached; y = {yc[-1]:.4f} at t = {t[-1]:.4g}")
line("max rise velocity", vmax, 0.2417, t_vmax, 0.9213)
line("min circularity", cmin, 0.9013, t_cmin, 1.9041)
if status.get("state") == "failed":
    print("(the last snapshots before a numerical failure may already be off: see the plots)")
EOF

vtk=$dir/vtk${end:+_end-$end}
plots=$dir/plots${end:+_end-$end}
rm -rf "$vtk"  # files of an earlier, longer run must not linger
"$postproc" vtk "$run" --out "$vtk" > /dev/null
plot_args=(plot bubble --metrics "$metrics" --out "$plots")
[[ -f "$hysing" ]] && plot_args+=(--reference "$hysing")
"$postproc" "${plot_args[@]}" > /dev/null

echo
echo "run directory:  $run  (log.txt, history.csv, snapshots/)"
echo "metrics (CSV):  $metrics"
echo "ParaView files: $vtk/bubble-hysing-tc1.pvd  (paraview $vtk/bubble-hysing-tc1.pvd)"
echo "plots:          $plots/bubble_centroid.png, bubble_rise_velocity.png, bubble_circularity.png"
case $code in
  0) ;;
  3) echo; /usr/bin/python3 -c 'import json, sys; s = json.load(open(sys.argv[1]))
print("quickstart: THE RUN FAILED at t = %.4g: %s" % (s["time"], s["message"]))' "$run/status.json" >&2 ;;
  75) echo; echo "quickstart: the run was interrupted; run the same command again to resume it" >&2 ;;
  *) echo; echo "quickstart: mlpgr-runner run exited with $code (see $run/log.txt)" >&2 ;;
esac
exit "$code"

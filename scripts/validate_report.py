#!/usr/bin/python3
"""Writes docs/validation.md from the runs of scripts/validate.sh (regenerated, never hand-edited).

Every number comes from the run directories through mlpgr-postproc; the acceptance criteria are
those of ../shared/spec/validation.md, restated in each table.
"""
import argparse
import csv
import glob
import io
import json
import math
import os
import subprocess
import sys


def postproc(build, *args):
    out = subprocess.run([os.path.join(build, "bin", "mlpgr-postproc"), *args], check=True,
                         capture_output=True, text=True)
    return list(csv.DictReader(io.StringIO(out.stdout)))


def history(run):
    with open(os.path.join(run, "history.csv")) as f:
        return list(csv.DictReader(f))


def status(run):
    try:
        with open(os.path.join(run, "status.json")) as f:
            return json.load(f)
    except OSError:
        return {}


def state_text(run):
    s = status(run)
    state = s.get("state", "missing")
    h = history(run) if os.path.exists(os.path.join(run, "history.csv")) else []
    t = float(h[-1]["time"]) if h else 0.0
    wall = float(s.get("wall_time") or 0.0)  # wall seconds of the run (status.json)
    msg = s.get("message", "")
    return state, t, wall, msg


def fmt(x, digits=4):
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}g}"


def hydrostatic(build, queue, lines):
    lines += ["## two-layer-hydrostatic", "",
              "Two fluids at rest under gravity in a closed box, the heavy one below y = 0.5, dx = 1/40, "
              "1000 steps. Acceptance: max speed below 1e-6 sqrt(gH) over the run; pressure along x = 0.5 "
              "(`mlpgr-postproc profile`, dx to 1 - dx) within 0.5 % of the exact piecewise-linear profile.", "",
              "| density ratio | steps | max speed / sqrt(gH) | max relative pressure error | wall time (s) | pass |",
              "| --- | --- | --- | --- | --- | --- |"]
    for run in sorted(glob.glob(os.path.join(queue, "jobs", "two-layer-hydrostatic_*", "run"))):
        with open(os.path.join(run, "case.json")) as f:
            case = json.load(f)
        ratio = case["fluids"]["heavy"]["density"] / case["fluids"]["light"]["density"]
        state, t, wall, msg = state_text(run)
        h = history(run)
        steps = int(h[-1]["step"]) if h else 0
        speed = max(float(r["max_speed"]) for r in h) if h else float("nan")
        dx = case["particles"]["spacing"]
        prof = postproc(build, "profile", run, "--time", str(t), "--from", f"0.5,{dx}", "--to", f"0.5,{1 - dx}",
                        "--samples", "157")
        rl, rh = case["fluids"]["light"]["density"], case["fluids"]["heavy"]["density"]
        worst = 0.0
        for r in prof:
            y, v = float(r["y"]), float(r["value"])
            exact = rl * (1 - y) if y >= 0.5 else rl * 0.5 + rh * (0.5 - y)
            worst = max(worst, abs(v - exact) / exact)
        ok = state == "done" and steps >= 1000 and speed < 1e-6 and worst < 0.005
        lines.append(f"| {fmt(ratio)} | {steps} | {fmt(speed, 3)} | {fmt(worst, 3)} | {wall:.0f} | {'pass' if ok else 'FAIL'} |")
    lines.append("")


def rt_linear(build, queue, lines):
    run = os.path.join(queue, "jobs", "rayleigh-taylor-linear", "run")
    state, t, wall, msg = state_text(run)
    lines += ["## rayleigh-taylor-linear", "",
              "Linear growth of the Rayleigh-Taylor instability, dx = 1/80, periodic sides: "
              "a(t) = A e^(nt) + B e^(-nt) fitted to the amplitude at x = 0.25 (`mlpgr-postproc amplitude`, "
              "`growth`) over 0.2 <= t <= 1.2. Acceptance: n within 5 % of the viscous linear rate 1.14463.", ""]
    if state != "done":
        lines += [f"Run {state} at t = {t:.4g}: {msg}", ""]
        return
    amp = os.path.join(os.path.dirname(queue), "rt-linear-amplitude.csv")
    with open(amp, "w") as f:
        f.write(subprocess.run([os.path.join(build, "bin", "mlpgr-postproc"), "amplitude", run, "--x", "0.25"],
                               check=True, capture_output=True, text=True).stdout)
    fit = postproc(build, "growth", amp, "--from", "0.2", "--to", "1.2")[0]
    n = float(fit["rate"])
    err = n / 1.14463 - 1
    lines += ["| quantity | reference | mlpgr | error | wall time (s) | pass |", "| --- | --- | --- | --- | --- | --- |",
              f"| growth rate n | 1.14463 | {n:.5f} | {100 * err:+.2f} % | {wall:.0f} | {'pass' if abs(err) <= 0.05 else 'FAIL'} |",
              ""]


def rt(build, queue, lines, out_path):
    lines += ["## rayleigh-taylor", "",
              "60 x 120 and 120 x 240 particles to t = 5. Acceptance: both runs reach t = 5; the spike (lowest) "
              "and bubble (highest) interface particle heights (`mlpgr-postproc extremes`) at t = 1, 3, 5 differ "
              "by less than 0.05 between the two resolutions.", "",
              "| particles | state | reached t | last max speed | wall time (s) | spike / bubble at t = 1 | t = 3 | t = 5 |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    tips = {}
    plots = []
    for run in sorted(glob.glob(os.path.join(queue, "jobs", "rayleigh-taylor_*", "run"))):
        with open(os.path.join(run, "case.json")) as f:
            dx = json.load(f)["particles"]["spacing"]
        state, t, wall, msg = state_text(run)
        rows = postproc(build, "extremes", run)
        at = {}
        for target in (1.0, 3.0, 5.0):
            best = min(rows, key=lambda r: abs(float(r["time"]) - target))
            if abs(float(best["time"]) - target) <= 0.03:
                at[target] = (float(best["y_min"]), float(best["y_max"]))
        tips[dx] = at
        # Particle phases at t = 1, 3, 5 (the nearest snapshots) and the tip heights.
        figures = os.path.join(os.path.dirname(out_path), "validation", os.path.basename(os.path.dirname(run)))
        ext = os.path.join(os.path.dirname(queue), os.path.basename(os.path.dirname(run)) + "-extremes.csv")
        with open(ext, "w") as f:
            f.write(subprocess.run([os.path.join(build, "bin", "mlpgr-postproc"), "extremes", run], check=True,
                                   capture_output=True, text=True).stdout)
        last = max(float(r["time"]) for r in rows)
        times = [str(x) for x in (1.0, 3.0, 5.0) if x <= last] + ([str(last)] if last < 5.0 else [])
        subprocess.run([os.path.join(build, "bin", "mlpgr-postproc"), "plot", "rayleigh-taylor", "--extremes", ext,
                        "--run", run, "--times", *times, "--out", figures], check=True, capture_output=True)
        rel = os.path.relpath(figures, os.path.dirname(out_path))
        plots.append(f"![{os.path.basename(figures)}]({rel}/rayleigh_taylor_particles.png)")
        cells = [f"{at[k][0]:.4f} / {at[k][1]:.4f}" if k in at else "not reached" for k in (1.0, 3.0, 5.0)]
        n = round(1 / dx)
        h = history(run)
        speed = float(h[-1]["max_speed"]) if h else float("nan")
        lines.append(f"| {n} x {2 * n} | {state} | {t:.4g} | {fmt(speed, 3)} | {wall:.0f} | " + " | ".join(cells) + " |")
        if state != "done" and msg:
            lines.append(f"|  | {msg} |  |  |  |  |  |  |")
    if len(tips) == 2:
        coarse, fine = (tips[k] for k in sorted(tips, reverse=True))
        lines += ["", "| t | spike difference | bubble difference | pass |", "| --- | --- | --- | --- |"]
        for k in (1.0, 3.0, 5.0):
            if k in coarse and k in fine:
                ds, db = abs(coarse[k][0] - fine[k][0]), abs(coarse[k][1] - fine[k][1])
                lines.append(f"| {k:g} | {ds:.4f} | {db:.4f} | {'pass' if max(ds, db) < 0.05 else 'FAIL'} |")
            else:
                lines.append(f"| {k:g} | n/a | n/a | FAIL (not reached) |")
    lines += ["", "Particle phases at the snapshots nearest to t = 1, 3, 5 (the last one where the run stopped "
              "earlier):", ""] + plots
    lines.append("")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--queue", required=True)
    ap.add_argument("--wall", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    wall = open(a.wall).read().strip() if os.path.exists(a.wall) else "unknown"
    lines = ["# Validation", "",
             "Generated by `scripts/validate.sh` (do not edit by hand). Cases and acceptance: "
             "`../shared/spec/validation.md`; every number is measured from the runs through `mlpgr-postproc`.",
             f"Wall time of the last `queue run` (2 jobs side by side on this machine): {wall} s.", ""]
    for section in (hydrostatic, rt_linear, lambda b, q, l: rt(b, q, l, a.out)):
        try:
            section(a.build, a.queue, lines)
        except (OSError, subprocess.CalledProcessError, ValueError, KeyError) as e:
            lines += [f"Could not measure ({type(e).__name__}: {e}).", ""]
    with open(a.out, "w") as f:
        f.write("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())

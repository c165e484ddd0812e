#!/usr/bin/python3
"""Writes docs/validation.md from the runs of scripts/validate.sh (regenerated, never hand-edited).

Every number comes from the run directories through mlpgr-postproc (metrics, amplitude, interface,
profile, extremes, reference, compare, growth, plot); this script only picks values out of its CSV
output (maxima, plateau means, orders). The acceptance criteria are those of
../shared/spec/validation.md, restated in each section.

Runs are the jobs of every queue WORK/queue* (see validate.sh); for each variant of a case (its swept
values) the most recently added job is reported. A run that failed, was interrupted or has not
reached its end time is reported with its state, the time it reached and its status message; values
measured on such a run are marked as partial and never pass.
"""
import argparse
import csv
import glob
import io
import json
import math
import os
import shutil
import subprocess
import sys

from series_extrema import extremum

POSTPROC = "mlpgr-postproc"
SCRATCH = "."  # CSV files written for the report (WORK/report)
PARTIAL = "\u2020"  # marks a value measured on a run that did not reach its end
FIGURES = set()  # the figure folders written by this report


class Job:
    """One queue job: its resolved case, queue state and run directory."""

    def __init__(self, job_dir):
        self.dir = job_dir
        self.queue = os.path.basename(os.path.dirname(os.path.dirname(job_dir)))
        info = read_json(os.path.join(job_dir, "job.json"))
        self.name = info.get("name", os.path.basename(job_dir))
        self.added = (info.get("added", ""), info.get("seq", 0))
        # The case a job belongs to: its source manifest (the resolved name carries the swept values).
        source = info.get("source", "")
        self.case_name = os.path.basename(source)[:-5] if source.endswith(".json") else self.name.split("_")[0]
        self.case = read_json(os.path.join(job_dir, "case.json"))
        self.queue_state = read_json(os.path.join(job_dir, "state.json"))
        self.run = os.path.join(job_dir, "run")
        self.status = read_json(os.path.join(self.run, "status.json"))
        self._history = None
        self.needed = None  # the end time validation.md measures to (set by each section)

    @property
    def history(self):
        if self._history is None:
            path = os.path.join(self.run, "history.csv")
            self._history = []
            if os.path.exists(path):
                with open(path) as f:
                    self._history = list(csv.DictReader(f))
        return self._history

    @property
    def state(self):
        return self.status.get("state") or self.queue_state.get("state", "pending")

    @property
    def time(self):
        if self.history:
            return float(self.history[-1]["time"])
        return float(self.status.get("time") or 0.0)

    @property
    def t_end(self):
        return float(self.case["time"]["end"])

    @property
    def steps(self):
        return int(self.history[-1]["step"]) if self.history else int(self.status.get("step") or 0)

    @property
    def wall(self):
        return float(self.status.get("wall_time") or 0.0)

    @property
    def message(self):
        return self.status.get("message") or self.queue_state.get("message") or ""

    @property
    def complete(self):
        """Reached the end time the acceptance is measured at (the manifest's own end without one)."""
        end = self.t_end if self.needed is None else self.needed
        return self.time >= end * (1 - 1e-9)

    @property
    def spacing(self):
        return float(self.case["particles"]["spacing"])

    def scratch(self, suffix):
        return os.path.join(SCRATCH, f"{self.name}-{suffix}")


def read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def collect(work):
    jobs = []
    for info in sorted(glob.glob(os.path.join(work, "queue*", "jobs", "*", "job.json"))):
        job_dir = os.path.dirname(info)
        if not os.path.basename(job_dir).startswith("."):
            jobs.append(Job(job_dir))
    return jobs


def latest(jobs, case_name, key, needed=None):
    """For each variant (key(case)) of the case, the most recently added job; sorted by key.
    needed(case): the end time its acceptance is measured at."""
    best = {}
    for j in jobs:
        if j.case_name != case_name:
            continue
        k = key(j.case)
        if k not in best or j.added > best[k].added:
            best[k] = j
    for j in best.values():
        j.needed = needed(j.case) if needed else None
    return [best[k] for k in sorted(best)]


def postproc_text(*args):
    out = subprocess.run([POSTPROC, *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"mlpgr-postproc {args[0]}: {out.stderr.strip() or 'exit ' + str(out.returncode)}")
    return out.stdout


def postproc(*args):
    return list(csv.DictReader(io.StringIO(postproc_text(*args))))


def postproc_csv(path, *args):
    """Runs a subcommand with --out PATH and returns the rows of the CSV it wrote."""
    postproc_text(*args, "--out", path)
    with open(path) as f:
        return list(csv.DictReader(f))


def column(rows, name):
    return [float(r[name]) for r in rows]


def fmt(x, digits=4):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def pct(e):
    return "n/a" if e is None else f"{100 * e:+.2f} %"


def mark(text, partial):
    return text + PARTIAL if partial and text != "n/a" else text


def order(errors, spacings):
    """Observed orders between successive resolutions, from the errors against the reference."""
    out = []
    for (e1, h1), (e2, h2) in zip(zip(errors, spacings), zip(errors[1:], spacings[1:])):
        if e1 is None or e2 is None or e1 == 0 or e2 == 0 or h1 == h2:
            out.append(None)
        else:
            out.append(math.log(abs(e1) / abs(e2)) / math.log(h1 / h2))
    return out


def complete_only(errors, runs):
    """The errors of the runs that reached their end, None for the others: a run that stopped early
    (a blow-up) gives no observed order."""
    return [e if j.complete else None for e, j in zip(errors, runs)]


def fmt_orders(orders):
    return ", ".join("n/a" if p is None else f"{p:.2f}" for p in orders) if orders else "n/a"


def verdict(ok):
    return "pass" if ok else "FAIL"


def run_table(jobs, label):
    """State of every run: what it reached, how long it took and why it stopped."""
    lines = [f"| {label} | state | reached t / needed t | steps | wall time (s) | status |",
             "| --- | --- | --- | --- | --- | --- |"]
    for j, name in jobs:
        msg = j.message.replace("|", "/") if j.state != "done" else ""
        needed = j.t_end if j.needed is None else j.needed
        reach = f"{j.time:.4g} / {needed:.4g}" + (f" (its end: {j.t_end:.4g})" if j.t_end < needed * (1 - 1e-9) else "")
        lines.append(f"| {name} | {j.state} | {reach} | {j.steps} | {j.wall:.0f} | {msg} |")
    return lines




def figure_dir(out_dir, job):
    d = os.path.join(out_dir, "validation", job.name)
    os.makedirs(d, exist_ok=True)
    FIGURES.add(job.name)
    return d


def image(out_path, path, alt):
    rel = os.path.relpath(path, os.path.dirname(out_path))
    return f"![{alt}]({rel})" if os.path.exists(path) else f"({alt}: no figure)"


def interp(times, values, t):
    for i in range(1, len(times)):
        if times[i - 1] <= t <= times[i]:
            w = 0.0 if times[i] == times[i - 1] else (t - times[i - 1]) / (times[i] - times[i - 1])
            return values[i - 1] + w * (values[i] - values[i - 1])
    return None


def fluid_of_region(case, region):
    for f in case["fill"]:
        if region in f["region"]:
            return f["fluid"], f["region"][region]
    raise KeyError(f"no {region} in the fill of {case['name']}")


class Section:
    """Lines of one case's section and its acceptance items for the summary."""

    def __init__(self, case, out_path):
        self.case = case
        self.out_path = out_path
        self.lines = []
        self.items = []  # (acceptance item, verdict text)

    def accept(self, item, ok, note=""):
        self.items.append((item, verdict(ok) + (f" ({note})" if note else "")))

    def not_run(self, what, item):
        """No run of this case: say how to run it, and fail its acceptance item."""
        self.lines += [f"No run of `{self.case}` found ({what}); `scripts/validate.sh --cases {self.case}` runs it.", ""]
        self.accept(item, False, "not run")

    def footnote(self, text):
        """The note on partial values, when the section's tables have any."""
        if any(PARTIAL in line for line in self.lines):
            self.lines += ["", f"{PARTIAL} {text}"]
        self.lines.append("")


# --- bubble-hysing-tc1 --------------------------------------------------------------------------

HYSING = {"centroid_y3": 1.0813, "vmax": 0.2417, "t_vmax": 0.9213, "cmin": 0.9013, "t_cmin": 1.9041}


def bubble_measure(job):
    """Centroid y(3), max rise velocity and its time, min circularity and its time, from
    `mlpgr-postproc metrics` of the bubble's fluid."""
    gas, _ = fluid_of_region(job.case, "circle")
    rows = postproc_csv(job.scratch("metrics.csv"), "metrics", job.run, "--fluid", gas)
    t, yc, vy, circ, area = (column(rows, k) for k in ("time", "centroid_y", "velocity_y", "circularity", "area"))
    vmax, t_vmax = extremum(t, vy, "max")
    cmin, t_cmin = extremum(t, circ, "min")
    return {"centroid_y3": interp(t, yc, 3.0) if t[-1] >= 3.0 - 1e-9 else None,
            "vmax": vmax, "t_vmax": t_vmax, "cmin": cmin, "t_cmin": t_cmin,
            "vmax_sample": max(zip(vy, t)), "cmin_sample": min(zip(circ, t)),
            "from_interface": all(r.get("from_interface") == "1" for r in rows),
            "area": (area[0], area[-1]),
            "metrics": job.scratch("metrics.csv"), "t_last": t[-1]}


def bubble(jobs, sec, reference_dir):
    sec.lines += ["## bubble-hysing-tc1", "",
                  "Rising bubble, Hysing et al. (2009) test case 1: domain [0,1] x [0,2], liquid rho 1000, mu 10, "
                  "bubble rho 100, mu 1, radius 0.25 at (0.5, 0.5), sigma 24.5, g = 0.98, to t = 3. Measured with "
                  "`mlpgr-postproc metrics --fluid gas` on the region inside the closed polygon through the interface "
                  "particles (docs/postproc.md): its centroid, its circularity, and the mean vertical velocity over "
                  "it (area average of the particles' velocity). The max rise velocity and the min circularity, "
                  "values and times, are the vertex of the least-squares parabola through the snapshots (every "
                  "0.01) within 0.1 of the extreme one (scripts/series_extrema.py); the extreme snapshots "
                  "themselves are listed under the table. Reference: TP2D, the benchmark's finest result. "
                  "Acceptance at dx = 1/80: centroid y(3) within 1 %, max rise velocity within 3 % and its time "
                  "within 0.05, min circularity within 1 %; the three resolutions converge (the differences between "
                  "successive resolutions shrink: judged on 1/40, 1/60 and 1/80; the stretch resolution 1/160 is "
                  "shown, with its difference to 1/80, but not judged). Observed orders are from the errors "
                  "against the reference.", ""]
    runs = latest(jobs, "bubble-hysing-tc1", lambda c: -c["particles"]["spacing"], lambda c: 3.0)
    if not runs:
        sec.not_run("dx = 1/40, 1/60, 1/80", "dx = 1/80: all four quantities")
        return
    labels = [f"1/{round(1 / j.spacing)}" for j in runs]
    meas = []
    for j in runs:
        try:
            meas.append(bubble_measure(j))
        except (RuntimeError, OSError, ValueError, KeyError) as e:
            meas.append({"error": str(e)})
    spacings = [j.spacing for j in runs]
    accept_i = next((i for i, j in enumerate(runs) if round(1 / j.spacing) == 80), None)
    quantities = [("centroid y(3)", "centroid_y3", "rel", 0.01),
                  ("max rise velocity", "vmax", "rel", 0.03),
                  ("time of max rise velocity", "t_vmax", "abs", 0.05),
                  ("min circularity", "cmin", "rel", 0.01),
                  ("time of min circularity", "t_cmin", "abs", None)]
    head = "| quantity | reference | " + " | ".join(f"dx = {x}" for x in labels) + \
           " | error (" + ", ".join(labels) + ") | observed order | differences | acceptance (dx = 1/80) | pass |"
    sec.lines += [head, "|" + " --- |" * (8 + len(labels) - 1)]
    converging = True
    halving = []  # (title, d(1/40, 1/80), d(1/80, 1/160)) when the three runs reached t = 3
    for title, key, kind, tol in quantities:
        ref = HYSING[key]
        vals, errs, cells = [], [], []
        for j, m in zip(runs, meas):
            v = m.get(key)
            vals.append(v)
            e = None if v is None else ((v - ref) / ref if kind == "rel" else v - ref)
            errs.append(e)
            cells.append(mark(fmt(v, 5), not j.complete))
        err_text = ", ".join(mark(pct(e) if kind == "rel" else ("n/a" if e is None else f"{e:+.4f}"),
                                  not j.complete) for e, j in zip(errs, runs))
        done = [v if j.complete else None for v, j in zip(vals, runs)]  # a run short of t = 3: n/a
        diffs = [None if a is None or b is None else abs(b - a) for a, b in zip(done, done[1:])]
        # The criterion is on the three resolutions of validation.md; the stretch dx = 1/160 is shown
        # (a halving, where 1/40 -> 1/60 -> 1/80 are smaller steps) but not judged.
        three = [v for v, j in zip(done, runs) if round(1 / j.spacing) in (40, 60, 80)]
        three_diffs = [None if a is None or b is None else abs(b - a) for a, b in zip(three, three[1:])]
        shrink = len(three_diffs) == 2 and all(d is not None for d in three_diffs) and \
            three_diffs[1] < three_diffs[0]
        if tol is not None:
            converging = converging and shrink
        by_n = {round(1 / j.spacing): v for v, j in zip(done, runs)}
        if all(by_n.get(k) is not None for k in (40, 80, 160)):
            halving.append((title, abs(by_n[80] - by_n[40]), abs(by_n[160] - by_n[80])))
        diff_text = " -> ".join(fmt(d, 2) for d in diffs) if diffs else "n/a"
        if tol is None:
            acc, ok_text = "(no acceptance)", ""
        else:
            acc = f"within {100 * tol:g} %" if kind == "rel" else f"within {tol:g}"
            if accept_i is None:
                ok, note = False, "no dx = 1/80 run"
            else:
                e = errs[accept_i]
                ok = runs[accept_i].complete and e is not None and abs(e) <= tol
                note = "" if runs[accept_i].complete else f"run reached only t = {runs[accept_i].time:.4g}"
            sec.accept(f"dx = 1/80: {title} {acc}", ok, note)
            ok_text = verdict(ok)
        sec.lines.append(f"| {title} | {ref:g} | " + " | ".join(cells) +
                         f" | {err_text} | {fmt_orders(order(complete_only(errs, runs), spacings))} | {diff_text} | {acc} | {ok_text} |")
    judged = [j for j in runs if round(1 / j.spacing) in (40, 60, 80)]
    whole = len(judged) == 3 and all(j.complete for j in judged)
    sec.accept("the three resolutions (1/40, 1/60, 1/80) converge", converging and whole,
               "" if whole else f"{sum(j.complete for j in judged)} of 3 runs reached t = 3")
    sec.footnote("measured on a run that did not reach t = 3 (see below); such values never pass.")
    if halving:
        sec.lines += ["Not judged: the differences over the halvings 1/40 -> 1/80 -> 1/160 (equal steps in "
                      "log dx, unlike 1/40 -> 1/60 -> 1/80): " +
                      "; ".join(f"{t} {fmt(a, 2)} -> {fmt(b, 2)}" for t, a, b in halving) + ".", ""]
    samples = [f"dx = {x}: max rise velocity {fmt(m['vmax_sample'][0], 5)} at t = {m['vmax_sample'][1]:.4f}, "
               f"min circularity {fmt(m['cmin_sample'][0], 5)} at t = {m['cmin_sample'][1]:.4f}"
               + ("" if m["from_interface"] else " (some snapshots measured from particle volumes: the interface "
                  "did not close)")
               for m, x in zip(meas, labels) if "vmax_sample" in m]
    if samples:
        sec.lines += ["The extreme snapshots: " + "; ".join(samples) + ".", ""]
    areas = [f"dx = {x}: {m['area'][0]:.5f} -> {m['area'][1]:.5f} ({pct(m['area'][1] / m['area'][0] - 1.0)}"
             f"{'' if j.complete else ', at the last snapshot'})"
             for j, m, x in zip(runs, meas, labels) if "area" in m]
    if areas:
        sec.lines += ["Not judged: the bubble's area (the polygon's; pi / 16 = 0.19635) at t = 0 and at t = 3: " +
                      "; ".join(areas) + ". The growth converges with dx; docs/method.md §7 traces it to a jump "
                      "of the normal velocity across the interface after the projection.", ""]
    sec.lines += run_table(list(zip(runs, labels)), "dx") + [""]
    for m, x in zip(meas, labels):
        if "error" in m:
            sec.lines += [f"dx = {x}: could not measure ({m['error']}).", ""]
    # Figures: centroid, rise velocity and circularity against the MooNMD curve, one row per resolution.
    ref_file = os.path.join(reference_dir, "hysing_c1g3l4.txt")
    rows = ["| dx | centroid | rise velocity | circularity |", "| --- | --- | --- | --- |"]
    for j, m, x in zip(runs, meas, labels):
        if "metrics" not in m:
            continue
        d = figure_dir(os.path.dirname(sec.out_path), j)
        args = ["plot", "bubble", "--metrics", m["metrics"], "--out", d]
        if os.path.exists(ref_file):
            args += ["--reference", ref_file]
        postproc_text(*args)
        rows.append(f"| {x} | " + " | ".join(image(sec.out_path, os.path.join(d, f), f"{j.name} {f[7:-4]}")
                                            for f in ("bubble_centroid.png", "bubble_rise_velocity.png",
                                                      "bubble_circularity.png")) + " |")
    sec.lines += ["Against Hysing et al.'s MooNMD curve (`../shared/reference/hysing_c1g3l4.txt`; "
                  "`mlpgr-postproc plot bubble`):", ""] + rows + [""]


# --- square-droplet -----------------------------------------------------------------------------

def droplet_measure(job):
    """Laplace jump (difference of the two plateaus of the pressure along y = 2, 2 <= x <= 4), where it
    sits, the mean interface radius and the max speed, at the last snapshot (t = 300 for a whole run)."""
    drop, box = droplet_fluid(job.case)
    (x0, y0), (x1, y1) = box["min"], box["max"]
    radius = math.sqrt((x1 - x0) * (y1 - y0) / math.pi)  # the circle of the square's area
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    xmax = job.case["domain"]["max"][0]
    sigma = float(job.case["surface_tension"])
    laplace = float(postproc("reference", "laplace", "--radius", repr(radius),
                             "--surface-tension", repr(sigma))[0]["pressure_jump"])
    dx = job.spacing
    metrics = postproc_csv(job.scratch("metrics.csv"), "metrics", job.run, "--fluid", drop)
    t = float(metrics[-1]["time"])
    samples = round(4 * (xmax - cx) / dx) + 1  # four samples per spacing
    prof = postproc_csv(job.scratch("profile.csv"), "profile", job.run, "--time", repr(t),
                        "--from", f"{cx!r},{cy!r}", "--to", f"{xmax!r},{cy!r}", "--samples", str(samples))
    pts = [(float(r["x"]), float(r["value"])) for r in prof if not math.isnan(float(r["value"]))]
    k = max(range(1, len(pts)), key=lambda i: abs(pts[i][1] - pts[i - 1][1]))
    x_jump = (pts[k][0] + pts[k - 1][0]) / 2
    inner = [p for x, p in pts if x <= x_jump - 1.5 * dx]
    outer = [p for x, p in pts if x_jump + 1.5 * dx <= x <= xmax - dx]
    jump = sum(inner) / len(inner) - sum(outer) / len(outer) if inner and outer else None
    iface = postproc("interface", job.run, "--time", repr(t))
    row = min(metrics, key=lambda r: abs(float(r["time"]) - t))
    mx, my = float(row["centroid_x"]), float(row["centroid_y"])
    r_mean = sum(math.hypot(float(r["x"]) - mx, float(r["y"]) - my) for r in iface) / len(iface)
    return {"jump": jump, "laplace": laplace, "x_jump": x_jump, "x_ref": cx + radius, "radius": r_mean,
            "r_ref": radius, "speed": float(metrics[-1]["max_speed"]), "t": t,
            "metrics": job.scratch("metrics.csv"), "profile": job.scratch("profile.csv")}


def droplet_fluid(case):
    """The droplet: the fluid filled last as a box (the outer fluid fills the whole box first)."""
    boxes = [f for f in case["fill"] if "box" in f["region"]]
    return boxes[-1]["fluid"], boxes[-1]["region"]["box"]


def droplet(jobs, sec):
    sec.lines += ["## square-droplet", "",
                  "A square droplet [1,3]^2 (rho 1773, mu 2.5) in a box [0,4]^2 (rho 3546, mu 1), sigma 1, no gravity, "
                  "relaxing to the circle of radius R = 2/sqrt(pi) = 1.128379 by t = 300. At the last snapshot: the "
                  "pressure along y = 2, 2 <= x <= 4 (`mlpgr-postproc profile`, four samples per spacing); the jump sits "
                  "at the largest step between samples and is the difference of the plateau means beyond 1.5 spacings "
                  "either side of it (the outer one up to a spacing from the wall), against sigma/R "
                  "(`mlpgr-postproc reference laplace`); the mean interface radius is the mean distance of the interface "
                  "particles (`mlpgr-postproc interface`) from the droplet's centroid (`metrics`); the max speed is "
                  "`metrics`' max_speed, whose history is the seed's Fig. 5. Acceptance at 80 per edge: jump within 2 %, "
                  "located within one dx of x = 2 + R, mean radius within 1 %, max speed below 1e-3 at t = 300.", ""]
    runs = latest(jobs, "square-droplet", lambda c: -c["particles"]["spacing"], lambda c: 300.0)
    if not runs:
        sec.not_run("40, 60, 80 per edge", "80 per edge: jump, location, radius, max speed")
        return
    width = lambda j: j.case["domain"]["max"][0] - j.case["domain"]["min"][0]  # noqa: E731
    labels = [f"{round(width(j) / j.spacing)}" for j in runs]
    meas = []
    for j in runs:
        try:
            meas.append(droplet_measure(j))
        except (RuntimeError, OSError, ValueError, KeyError, ZeroDivisionError) as e:
            meas.append({"error": str(e)})
    ok_runs = [m for m in meas if "error" not in m]
    accept_i = next((i for i, x in enumerate(labels) if x == "80"), None)
    spacings = [j.spacing for j in runs]
    head = "| quantity | reference | " + " | ".join(f"{x} per edge" for x in labels) + \
           " | error (" + ", ".join(labels) + ") | observed order | acceptance (80 per edge) | pass |"
    sec.lines += [head, "|" + " --- |" * (7 + len(labels) - 1)]
    ref_jump = ok_runs[0]["laplace"] if ok_runs else 2 / math.sqrt(4 / math.pi)
    ref_r = ok_runs[0]["r_ref"] if ok_runs else math.sqrt(4 / math.pi)
    rows = [("Laplace jump", f"{ref_jump:.6g}", "jump", lambda m: (m["jump"] - m["laplace"]) / m["laplace"], "rel", 0.02,
             "within 2 %"),
            ("jump location x", f"2 + R = {2 + ref_r:.5g}", "x_jump", lambda m: (m["x_jump"] - m["x_ref"]), "dx", 1.0,
             "within 1 dx"),
            ("mean interface radius", f"{ref_r:.6g}", "radius", lambda m: (m["radius"] - m["r_ref"]) / m["r_ref"],
             "rel", 0.01, "within 1 %"),
            ("max speed at the end", "< 1e-3", "speed", lambda m: m["speed"], "speed", 1e-3, "below 1e-3")]
    for title, ref_text, key, err_of, kind, tol, acc in rows:
        cells, errs = [], []
        for j, m in zip(runs, meas):
            v = m.get(key)
            cells.append(mark(fmt(v, 5 if kind != "speed" else 3), not j.complete))
            e = None if "error" in m or v is None else err_of(m)
            errs.append(e)
        if kind == "rel":
            err_text = ", ".join(mark(pct(e), not j.complete) for e, j in zip(errs, runs))
            orders = fmt_orders(order(complete_only(errs, runs), spacings))
        elif kind == "dx":
            err_text = ", ".join(mark("n/a" if e is None else f"{e / j.spacing:+.2f} dx", not j.complete)
                                 for e, j in zip(errs, runs))
            orders = "n/a"
        else:
            err_text, orders = "n/a", "n/a"
        if accept_i is None:
            ok, note = False, "no 80-per-edge run"
        else:
            j, e = runs[accept_i], errs[accept_i]
            if e is None:
                ok = False
            elif kind == "dx":
                ok = abs(e) <= tol * j.spacing
            elif kind == "speed":
                ok = e < tol
            else:
                ok = abs(e) <= tol
            ok = ok and j.complete
            note = "" if j.complete else f"run reached only t = {j.time:.4g}"
        sec.accept(f"80 per edge: {title} {acc}", ok, note)
        sec.lines.append(f"| {title} | {ref_text} | " + " | ".join(cells) +
                         f" | {err_text} | {orders} | {acc} | {verdict(ok)} |")
    sec.footnote("measured at the last snapshot of a run that did not reach t = 300 (see below); "
                 "such values never pass.")
    sec.lines += run_table([(j, f"{x} per edge") for j, x in zip(runs, labels)], "resolution") + [""]
    for m, x in zip(meas, labels):
        if "error" in m:
            sec.lines += [f"{x} per edge: could not measure ({m['error']}).", ""]
    figs = ["| resolution | pressure along y = 2 | max speed |", "| --- | --- | --- |"]
    for j, m, x in zip(runs, meas, labels):
        if "error" in m:
            continue
        d = figure_dir(os.path.dirname(sec.out_path), j)
        postproc_text("plot", "droplet", "--profile", m["profile"], "--jump", repr(m["laplace"]),
                      "--metrics", m["metrics"], "--out", d)
        figs.append(f"| {x} per edge, t = {m['t']:.4g} | " +
                    image(sec.out_path, os.path.join(d, "droplet_pressure_profile.png"), f"{j.name} profile") + " | " +
                    image(sec.out_path, os.path.join(d, "droplet_max_speed.png"), f"{j.name} max speed") + " |")
    sec.lines += ["Pressure profiles with the Laplace level (outside plateau + sigma/R) and max-speed histories "
                  "(`mlpgr-postproc plot droplet`):", ""] + figs + [""]


# --- capillary-wave -----------------------------------------------------------------------------

def nu_of(case):
    f = case["fluids"][sorted(case["fluids"])[0]]
    return float(f["kinematic_viscosity"]) if "kinematic_viscosity" in f else float(f["viscosity"]) / float(f["density"])


def capillary_setup(case):
    _, layer = fluid_of_region(case, "sine_layer")
    rho = [float(f["density"]) for f in case["fluids"].values()]
    k = 2 * math.pi / float(layer["wavelength"])
    omega0 = math.sqrt(float(case["surface_tension"]) * k ** 3 / sum(rho))
    return layer, rho, omega0


def capillary_reference(case, cache):
    """Prosperetti's amplitude over 0 <= omega0 t <= 25 (`mlpgr-postproc reference capillary-wave`)."""
    layer, rho, omega0 = capillary_setup(case)
    nu = nu_of(case)
    path = os.path.join(SCRATCH, f"prosperetti-nu-{nu:g}.csv")
    if path not in cache:
        t_end = 25 / omega0
        postproc_text("reference", "capillary-wave", "--density-l", repr(rho[0]), "--density-k", repr(rho[1]),
                      "--kinematic-viscosity", repr(nu), "--surface-tension", repr(float(case["surface_tension"])),
                      "--wavelength", repr(float(layer["wavelength"])), "--amplitude", repr(float(layer["amplitude"])),
                      "--t-end", repr(t_end), "--dt", repr(t_end / 4000), "--out", path)
        cache[path] = True
    return path


def capillary_measure(job, cache):
    layer, _, _ = capillary_setup(job.case)
    x = float(layer["wavelength"]) / 4  # the crest of a0 sin(2 pi x / lambda)
    amp = job.scratch("amplitude.csv")
    postproc_text("amplitude", job.run, "--x", repr(x), "--out", amp)
    ref = capillary_reference(job.case, cache)
    cmp = json.loads(postproc_text("compare", amp, "--reference", ref, "--column", "amplitude",
                                   "--scale", repr(float(layer["amplitude"])), "--json"))
    return {"rel_l2": cmp["relative_l2_error"], "t_last": cmp["t_last"], "amplitude": amp, "reference": ref}


def capillary(jobs, sec):
    sec.lines += ["## capillary-wave", "",
                  "Capillary wave y = 0.5 + 0.01 sin(2 pi x) between two fluids of rho 100 with equal kinematic viscosity "
                  "nu, sigma 30, periodic in x, slip walls, released from rest; omega0 = 6.09980. Amplitude at x = 0.25 "
                  "(`mlpgr-postproc amplitude`) against Prosperetti's exact solution (`mlpgr-postproc reference "
                  "capillary-wave`), relative L2 = sqrt(mean((a - a_exact)^2)) / a0 over 0 <= omega0 t <= 25 "
                  "(`mlpgr-postproc compare --scale 0.01`). Acceptance: at 64 particles per wavelength relative L2 <= 0.02 "
                  "for nu = 0.01 and 0.05 with the high-viscosity jump condition (the method's default); observed order "
                  ">= 1.5 from 16 to 64 for those; at nu = 0.05 and 0.075 the high-viscosity condition's error at most half "
                  "the low-viscosity one (seed Fig. 9).", ""]
    runs = latest(jobs, "capillary-wave",
                  lambda c: (nu_of(c), c["method"]["jump_condition"], -c["particles"]["spacing"]),
                  lambda c: 25 / capillary_setup(c)[2])
    if not runs:
        sec.not_run("4 viscosities x 4 resolutions x 2 jump conditions", "64 per wavelength: relative L2, order, HV/LV")
        return
    cache, meas = {}, {}
    per_lambda = {}
    for j in runs:
        layer, _, _ = capillary_setup(j.case)
        n = round(float(layer["wavelength"]) / j.spacing)
        key = (nu_of(j.case), j.case["method"]["jump_condition"], n)
        per_lambda[key] = j
        try:
            meas[key] = capillary_measure(j, cache)
        except (RuntimeError, OSError, ValueError, KeyError) as e:
            meas[key] = {"error": str(e)}
    # validation.md's variants, whether run or not, and any others there are.
    nus = sorted({k[0] for k in per_lambda} | {0.001, 0.01, 0.05, 0.075})
    conds = sorted({k[1] for k in per_lambda} | {"high-viscosity", "low-viscosity"})
    ns = sorted({k[2] for k in per_lambda} | {16, 32, 64, 128})

    def err(nu, cond, n):
        m = meas.get((nu, cond, n))
        return None if m is None or "error" in m else m["rel_l2"]

    def cell(nu, cond, n):
        j = per_lambda.get((nu, cond, n))
        if j is None:
            return "not run"
        if "error" in meas[(nu, cond, n)]:
            return f"{j.state}, no data"
        return mark(fmt(err(nu, cond, n), 3), not j.complete)

    def complete(nu, cond, n):
        j = per_lambda.get((nu, cond, n))
        return j is not None and j.complete

    def why(*keys):
        """Why an acceptance item cannot pass on these runs ("" when they are all there and complete)."""
        if any(k not in per_lambda for k in keys):
            return "not run: " + ", ".join(f"{k[1]} at {k[2]} per wavelength" for k in keys if k not in per_lambda)
        return "" if all(complete(*k) for k in keys) else "runs not complete"

    sec.lines += ["| nu | jump condition | " + " | ".join(f"{n} per wavelength" for n in ns) +
                  " | observed order 16 -> 64 | acceptance | pass |", "|" + " --- |" * (5 + len(ns))]
    for nu in nus:
        for cond in conds:
            e16, e64 = err(nu, cond, 16), err(nu, cond, 64)
            p = math.log(e16 / e64) / math.log(4) if e16 and e64 else None
            p_text = mark("n/a" if p is None else f"{p:.2f}", not (complete(nu, cond, 16) and complete(nu, cond, 64)))
            if cond == "high-viscosity" and nu in (0.01, 0.05):
                acc = "L2 <= 0.02 at 64; order >= 1.5"
                whole = complete(nu, cond, 16) and complete(nu, cond, 64)
                ok_l2 = complete(nu, cond, 64) and e64 is not None and e64 <= 0.02
                ok_p = whole and p is not None and p >= 1.5
                sec.accept(f"nu = {nu:g}, 64 per wavelength: relative L2 <= 0.02", ok_l2,
                           why((nu, cond, 64)))
                sec.accept(f"nu = {nu:g}: observed order 16 -> 64 >= 1.5", ok_p,
                           why((nu, cond, 16), (nu, cond, 64)))
                ok_text = verdict(ok_l2 and ok_p)
            else:
                acc, ok_text = "", ""
            sec.lines.append(f"| {nu:g} | {cond} | " + " | ".join(cell(nu, cond, n) for n in ns) +
                             f" | {p_text} | {acc} | {ok_text} |")
    sec.footnote("the run did not reach omega0 t = 25; the error covers only the times it reached.")
    # High- against low-viscosity jump condition (seed Fig. 9).
    sec.lines += ["High- against low-viscosity jump condition: ratio of their relative L2 errors (acceptance at 64 "
                  "per wavelength: at most 0.5 for nu = 0.05 and 0.075).", "",
                  "| nu | " + " | ".join(f"{n} per wavelength" for n in ns) + " | pass (64) |",
                  "|" + " --- |" * (2 + len(ns))]
    for nu in nus:
        cells = []
        for n in ns:
            hv, lv = err(nu, "high-viscosity", n), err(nu, "low-viscosity", n)
            both = complete(nu, "high-viscosity", n) and complete(nu, "low-viscosity", n)
            cells.append(mark(f"{hv / lv:.3f}", not both) if hv is not None and lv else "n/a")
        if nu in (0.05, 0.075):
            hv, lv = err(nu, "high-viscosity", 64), err(nu, "low-viscosity", 64)
            both = complete(nu, "high-viscosity", 64) and complete(nu, "low-viscosity", 64)
            ok = both and hv is not None and lv is not None and hv <= 0.5 * lv
            sec.accept(f"nu = {nu:g}, 64 per wavelength: HV error <= LV error / 2", ok,
                       why((nu, "high-viscosity", 64), (nu, "low-viscosity", 64)))
            ok_text = verdict(ok)
        else:
            ok_text = ""
        sec.lines.append(f"| {nu:g} | " + " | ".join(cells) + f" | {ok_text} |")
    sec.lines.append("")
    done = sum(1 for j in runs if j.complete)
    sec.lines += [f"{done} of {len(runs)} runs complete, {sum(j.wall for j in runs):.0f} s of wall time in all."]
    others = [(j, j.name.replace("capillary-wave_", "")) for j in runs if not j.complete]
    if others:
        sec.lines += ["", "Runs that did not reach omega0 t = 25:", ""] + run_table(others, "variant")
    for k, m in sorted(meas.items()):
        if "error" in m:
            sec.lines += ["", f"nu = {k[0]:g}, {k[1]}, {k[2]} per wavelength: could not measure ({m['error']})."]
    sec.lines.append("")
    # Figures: amplitude against Prosperetti at 64 per wavelength (the finest run there is otherwise).
    figs = ["| nu | " + " | ".join(conds) + " |", "|" + " --- |" * (1 + len(conds))]
    for nu in nus:
        cells = []
        for cond in conds:
            have = [n for n in ns if (nu, cond, n) in meas and "error" not in meas[(nu, cond, n)]]
            if not have:
                cells.append("no data")
                continue
            n = 64 if 64 in have else max(have)
            j, m = per_lambda[(nu, cond, n)], meas[(nu, cond, n)]
            d = figure_dir(os.path.dirname(sec.out_path), j)
            postproc_text("plot", "capillary-wave", "--amplitude", m["amplitude"], "--reference", m["reference"],
                          "--out", d)
            cells.append(f"{n} per wavelength<br>" +
                         image(sec.out_path, os.path.join(d, "capillary_wave_amplitude.png"), j.name))
        figs.append(f"| {nu:g} | " + " | ".join(cells) + " |")
    sec.lines += ["Amplitude at x = 0.25 against Prosperetti (`mlpgr-postproc plot capillary-wave`):", ""] + figs + [""]


# --- the single-phase and Rayleigh-Taylor cases -------------------------------------------------

def hydrostatic(jobs, sec):
    sec.lines += ["## two-layer-hydrostatic", "",
                  "Two fluids at rest under gravity in a closed box, the heavy one below y = 0.5, dx = 1/40, "
                  "1000 steps. Acceptance: max speed below 1e-6 sqrt(gH) over the run; pressure along x = 0.5 "
                  "(`mlpgr-postproc profile`, dx to 1 - dx) within 0.5 % of the exact piecewise-linear profile.", "",
                  "| density ratio | state | steps | max speed / sqrt(gH) | max relative pressure error | wall time (s) | pass |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
    runs = latest(jobs, "two-layer-hydrostatic",
                  lambda c: c["fluids"]["heavy"]["density"] / c["fluids"]["light"]["density"])
    if not runs:
        sec.lines = sec.lines[:-2]  # no table
        sec.not_run("density ratios 1.8 and 10", "both density ratios")
        return
    for j in runs:
        case = j.case
        ratio = case["fluids"]["heavy"]["density"] / case["fluids"]["light"]["density"]
        speed = max(float(r["max_speed"]) for r in j.history) if j.history else float("nan")
        dx = case["particles"]["spacing"]
        try:
            prof = postproc("profile", j.run, "--time", repr(j.time), "--from", f"0.5,{dx}",
                            "--to", f"0.5,{1 - dx}", "--samples", "157")
            rl, rh = case["fluids"]["light"]["density"], case["fluids"]["heavy"]["density"]
            worst = 0.0
            for r in prof:
                y, v = float(r["y"]), float(r["value"])
                exact = rl * (1 - y) if y >= 0.5 else rl * 0.5 + rh * (0.5 - y)
                worst = max(worst, abs(v - exact) / exact)
        except RuntimeError:
            worst = float("nan")
        ok = j.state == "done" and j.steps >= 1000 and speed < 1e-6 and worst < 0.005
        sec.accept(f"density ratio {fmt(ratio)}", ok, "" if j.steps >= 1000 else f"{j.steps} of 1000 steps, {j.state}")
        sec.lines.append(f"| {fmt(ratio)} | {j.state} | {j.steps} | {fmt(speed, 3)} | {fmt(worst, 3)} | {j.wall:.0f} | "
                         f"{verdict(ok)} |")
    sec.lines.append("")


def rt_linear(jobs, sec):
    sec.lines += ["## rayleigh-taylor-linear", "",
                  "Linear growth of the Rayleigh-Taylor instability, dx = 1/80, periodic sides: "
                  "a(t) = A e^(nt) + B e^(-nt) fitted to the amplitude at x = 0.25 (`mlpgr-postproc amplitude`, "
                  "`growth`) over 0.2 <= t <= 1.2. Acceptance: n within 5 % of the viscous linear rate 1.14463.", ""]
    runs = latest(jobs, "rayleigh-taylor-linear", lambda c: -c["particles"]["spacing"], lambda c: 1.2)
    if not runs:
        sec.not_run("dx = 1/80", "growth rate within 5 %")
        return
    j = runs[-1]
    if not j.complete:
        sec.lines += run_table([(j, f"1/{round(1 / j.spacing)}")], "dx") + [""]
        sec.accept("growth rate within 5 %", False, f"run stopped at t = {j.time:.4g}")
        return
    amp = j.scratch("amplitude.csv")
    postproc_text("amplitude", j.run, "--x", "0.25", "--out", amp)
    n = float(postproc("growth", amp, "--from", "0.2", "--to", "1.2")[0]["rate"])
    err = n / 1.14463 - 1
    ok = abs(err) <= 0.05 and j.complete
    sec.accept("growth rate within 5 %", ok)
    sec.lines += ["| quantity | reference | mlpgr | error | state | wall time (s) | pass |",
                  "| --- | --- | --- | --- | --- | --- | --- |",
                  f"| growth rate n | 1.14463 | {n:.5f} | {pct(err)} | {j.state} | {j.wall:.0f} | {verdict(ok)} |", ""]


def rt(jobs, sec):
    sec.lines += ["## rayleigh-taylor", "",
                  "60 x 120 and 120 x 240 particles to t = 5. Acceptance: both runs reach t = 5; the spike (lowest) "
                  "and bubble (highest) interface particle heights (`mlpgr-postproc extremes`) at t = 1, 3, 5 differ "
                  "by less than 0.05 between the two resolutions.", ""]
    runs = latest(jobs, "rayleigh-taylor", lambda c: -c["particles"]["spacing"], lambda c: 5.0)
    if not runs:
        sec.not_run("60 x 120 and 120 x 240", "both resolutions to t = 5, tips within 0.05")
        return
    sec.lines += ["| particles | state | reached t | last max speed | wall time (s) | spike / bubble at t = 1 | t = 3 | t = 5 |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    tips, plots = {}, []
    for j in runs:
        n = round(1 / j.spacing)
        ext = j.scratch("extremes.csv")
        try:
            rows = postproc_csv(ext, "extremes", j.run)
        except RuntimeError as e:
            sec.lines.append(f"| {n} x {2 * n} | {j.state} | {j.time:.4g} | n/a | {j.wall:.0f} | {e} |  |  |")
            continue
        at = {}
        for target in (1.0, 3.0, 5.0):
            best = min(rows, key=lambda r: abs(float(r["time"]) - target))
            if abs(float(best["time"]) - target) <= 0.03:
                at[target] = (float(best["y_min"]), float(best["y_max"]))
        tips[j.spacing] = at
        last = max(float(r["time"]) for r in rows)
        times = [str(x) for x in (1.0, 3.0, 5.0) if x <= last] + ([str(last)] if last < 5.0 else [])
        d = figure_dir(os.path.dirname(sec.out_path), j)
        postproc_text("plot", "rayleigh-taylor", "--extremes", ext, "--run", j.run, "--times", *times, "--out", d)
        plots.append(image(sec.out_path, os.path.join(d, "rayleigh_taylor_particles.png"), j.name))
        cells = [f"{at[k][0]:.4f} / {at[k][1]:.4f}" if k in at else "not reached" for k in (1.0, 3.0, 5.0)]
        speed = float(j.history[-1]["max_speed"]) if j.history else float("nan")
        sec.lines.append(f"| {n} x {2 * n} | {j.state} | {j.time:.4g} | {fmt(speed, 3)} | {j.wall:.0f} | " +
                         " | ".join(cells) + " |")
        if j.state != "done" and j.message:
            sec.lines.append(f"|  | {j.message.replace('|', '/')} |  |  |  |  |  |  |")
    for n in sorted({60, 120} - {round(1 / j.spacing) for j in runs}):
        sec.lines.append(f"| {n} x {2 * n} | not run |  |  |  |  |  |  |")
    all_ok = len(runs) == 2 and all(j.complete for j in runs)
    if len(tips) == 2:
        coarse, fine = (tips[k] for k in sorted(tips, reverse=True))
        sec.lines += ["", "| t | spike difference | bubble difference | pass |", "| --- | --- | --- | --- |"]
        for k in (1.0, 3.0, 5.0):
            if k in coarse and k in fine:
                ds, db = abs(coarse[k][0] - fine[k][0]), abs(coarse[k][1] - fine[k][1])
                all_ok = all_ok and max(ds, db) < 0.05
                sec.lines.append(f"| {k:g} | {ds:.4f} | {db:.4f} | {verdict(max(ds, db) < 0.05)} |")
            else:
                all_ok = False
                sec.lines.append(f"| {k:g} | n/a | n/a | FAIL (not reached) |")
    sec.accept("both resolutions to t = 5, tips within 0.05", all_ok)
    sec.lines += ["", "Particle phases at the snapshots nearest to t = 1, 3, 5 (the last one where the run stopped "
                  "earlier):", ""] + plots + [""]


def wall_lines(work):
    lines = []
    for path in sorted(glob.glob(os.path.join(work, "wall_seconds*"))):
        fields = open(path).read().split()
        if not fields:
            continue
        queue = "queue" if os.path.basename(path) == "wall_seconds" else "queue-" + os.path.basename(path)[13:]
        when = f", finished {fields[1]}" if len(fields) > 1 else ""
        what = f" ({' '.join(fields[2:])})" if len(fields) > 2 else ""
        lines.append(f"- `{queue}`{what}: {fields[0]} s{when}")
    return lines


def prune_figures(out_path, keep):
    """Drops the figure folders of runs not reported (only folders holding nothing but PNGs)."""
    root = os.path.join(os.path.dirname(out_path), "validation")
    if not os.path.isdir(root):
        return
    for d in os.listdir(root):
        p = os.path.join(root, d)
        if d in keep or not os.path.isdir(p):
            continue
        if all(f.endswith(".png") for f in os.listdir(p)):
            shutil.rmtree(p)


def main():
    global POSTPROC, SCRATCH
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", required=True, help="build directory (bin/mlpgr-postproc)")
    ap.add_argument("--work", required=True, help="validate.sh's directory: queues WORK/queue*, wall times")
    ap.add_argument("--out", required=True, help="the report (figures go to validation/ beside it)")
    ap.add_argument("--reference", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                                        "shared", "reference"),
                    help="../shared/reference (Hysing's curve for the bubble plots)")
    a = ap.parse_args()
    POSTPROC = os.path.join(a.build, "bin", "mlpgr-postproc")
    SCRATCH = os.path.join(a.work, "report")
    os.makedirs(SCRATCH, exist_ok=True)
    jobs = collect(a.work)
    sections = [("square-droplet", droplet), ("capillary-wave", capillary),
                ("bubble-hysing-tc1", lambda j, s: bubble(j, s, a.reference)),
                ("rayleigh-taylor-linear", rt_linear), ("rayleigh-taylor", rt),
                ("two-layer-hydrostatic", hydrostatic)]
    done = []
    for name, fn in sections:
        sec = Section(name, a.out)
        try:
            fn(jobs, sec)
        except (OSError, RuntimeError, ValueError, KeyError, ZeroDivisionError) as e:
            sec.lines += [f"Could not measure ({type(e).__name__}: {e}).", ""]
            sec.accept("measurement", False, "see the section")
        done.append(sec)
    lines = ["# Validation", "",
             "Generated by `scripts/validate.sh` (do not edit by hand). Cases and acceptance: "
             "`../shared/spec/validation.md`; every number is measured from the runs through `mlpgr-postproc`. "
             "For each variant the most recently added job of the queues under the validation directory is shown; "
             "runs that failed or stopped early are listed with the time they reached and why.", "",
             "Wall time of the last `queue run` of each queue (2 jobs side by side on this machine):", ""]
    lines += wall_lines(a.work) or ["- none recorded"]
    lines += ["", "## Summary", "", "| case | acceptance | result |", "| --- | --- | --- |"]
    for sec in done:
        for item, result in sec.items:
            lines.append(f"| {sec.case} | {item} | {result} |")
    lines.append("")
    for sec in done:
        lines += sec.lines
    with open(a.out, "w") as f:
        f.write("\n".join(lines))
    prune_figures(a.out, FIGURES)


if __name__ == "__main__":
    sys.exit(main())

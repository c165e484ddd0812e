#!/usr/bin/python3
"""Extracts the rising-bubble metrics from an interFoam run of make_case.py.

usage: post.py CASE [--quiet]

Writes CASE/metrics.csv, one row per time step, in the columns of `mlpgr-postproc metrics`
(time,area,centroid_x,centroid_y,velocity_x,velocity_y,circularity,max_speed), from the function
objects of make_case.py: area = the volume integral of alpha over the cell thickness, centroid and
velocity = alpha-weighted means, circularity = 2 sqrt(pi area) / the integral of |grad alpha|,
max_speed = max |U|. Writes CASE/contour.csv (time,area,perimeter,circularity) from the alpha
snapshots: the perimeter is the length of the alpha = 0.5 iso-line (marching squares over the cell
centres), the circularity Hysing et al.'s (2009), which is the one bench.sh reports.
Prints a short summary; a row of t = 0 (the initial state) starts metrics.csv.
"""
import json
import math
import os
import re
import sys

import numpy as np

NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def fail(msg):
    sys.exit(f"post.py: {msg}")


def load_function_object(case, name):
    """Rows of numbers of postProcessing/NAME/*/*.dat, in time order, and the last header line."""
    root = os.path.join(case, "postProcessing", name)
    rows, header = [], ""
    if not os.path.isdir(root):
        return np.zeros((0, 0)), header
    starts = sorted(os.listdir(root), key=lambda s: float(s) if NUMBER.fullmatch(s) else math.inf)
    for start in starts:
        d = os.path.join(root, start)
        for fn in sorted(os.listdir(d)):
            if not fn.endswith(".dat"):
                continue
            for line in open(os.path.join(d, fn)):
                if line.startswith("#"):
                    header = line
                    continue
                nums = [float(x) for x in NUMBER.findall(line)]
                if nums:
                    rows.append(nums)
    if not rows:
        return np.zeros((0, 0)), header
    width = min(len(r) for r in rows)
    a = np.array([r[:width] for r in rows])
    # A restarted run writes a new start directory that repeats times: keep the last of each.
    _, last = np.unique(a[::-1, 0], return_index=True)
    return a[::-1][last], header


def max_speed_column(header):
    """Index, among the numbers of a fieldMinMax row, of the max: the header names the columns; a
    word column (the field name) has no number, a location (x y z) three."""
    cols = header.lstrip("#").split()
    index = 0
    for c in cols:
        if c == "max":
            return index
        if c == "field":
            continue
        index += 3 if c.startswith("location") else 1
    return None


def read_alpha(fn, n):
    txt = open(fn).read()
    m = re.search(r"internalField\s+nonuniform\s+List<scalar>\s*(\d+)\s*\(", txt)
    if m is None:
        u = re.search(r"internalField\s+uniform\s+(\S+);", txt)
        return np.full(n, float(u.group(1))) if u else None
    count = int(m.group(1))
    values = np.array(txt[m.end():].split(None, count)[:count], dtype=float)
    return values if values.size == n else None


def contour_length(f, h):
    """Length of the zero line of f (ny x nx, cell centres h apart) by marching squares; a saddle
    square is split by the sign of its mean."""
    c = [f[:-1, :-1], f[:-1, 1:], f[1:, 1:], f[1:, :-1]]  # counter-clockwise corners
    corner = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    pos = [ci > 0 for ci in c]
    pts = []  # per edge: crossing point (x, y) or nan
    for k in range(4):
        k2 = (k + 1) % 4
        crosses = pos[k] != pos[k2]
        (x0, y0), (x1, y1) = corner[k], corner[k2]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = c[k] / (c[k] - c[k2])
            pts.append((np.where(crosses, x0 + r * (x1 - x0), np.nan),
                        np.where(crosses, y0 + r * (y1 - y0), np.nan)))
    n_cross = sum((pos[k] != pos[(k + 1) % 4]).astype(int) for k in range(4))

    def dist(a, b):
        return np.hypot(pts[a][0] - pts[b][0], pts[a][1] - pts[b][1])

    total = 0.0
    two = n_cross == 2
    if two.any():
        # The two crossed edges: the sum of the six pairwise distances where both exist is the one.
        for a in range(4):
            for b in range(a + 1, 4):
                d = dist(a, b)
                total += np.nansum(np.where(two, d, np.nan))
    four = n_cross == 4
    if four.any():
        centre_pos = (c[0] + c[1] + c[2] + c[3]) > 0
        same = centre_pos == pos[0]
        d_a = dist(0, 3) + dist(1, 2)
        d_b = dist(0, 1) + dist(2, 3)
        total += np.sum(np.where(four & same, d_a, 0.0)) + np.sum(np.where(four & ~same, d_b, 0.0))
    return float(total) * h


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    quiet = "--quiet" in sys.argv
    if len(args) != 1:
        fail("usage: post.py CASE [--quiet]")
    case = args[0]
    try:
        info = json.load(open(os.path.join(case, "bench-case.json")))
    except OSError as e:
        fail(f"{case}: not a case of make_case.py ({e})")
    h, nx, ny = info["thickness"], info["cells_x"], info["cells_y"]

    mean, _ = load_function_object(case, "bubbleMean")  # t, Cx, Cy, (Ux Uy Uz)
    vol, _ = load_function_object(case, "bubbleVol")  # t, int alpha
    per, _ = load_function_object(case, "perimeter")  # t, int |grad alpha|
    mm, mm_header = load_function_object(case, "maxSpeed")
    if mean.size == 0 or vol.size == 0:
        fail(f"{case}: no function-object output (postProcessing/bubbleMean, bubbleVol): did interFoam run?")
    times = mean[:, 0]

    def on(a, col):
        if a.size == 0 or col is None or a.shape[1] <= col:
            return np.full(times.size, np.nan)
        return np.interp(times, a[:, 0], a[:, col])

    area = on(vol, 1) / h
    perimeter = on(per, 1) / h
    circ = 2.0 * np.sqrt(math.pi * area) / perimeter
    speed_col = max_speed_column(mm_header)
    max_speed = on(mm, speed_col)
    # weightedVolAverage of (Cx Cy U): t, Cx, Cy, Ux, Uy, Uz
    table = np.c_[times, area, mean[:, 1], mean[:, 2], mean[:, 3], mean[:, 4], circ, max_speed]
    # The initial state: the centroid and area of the cut-cell alpha field at the first step.
    first = np.array([[0.0, area[0], mean[0, 1], mean[0, 2], 0.0, 0.0, np.nan, 0.0]])
    table = np.r_[first, table]
    with open(os.path.join(case, "metrics.csv"), "w") as f:
        f.write("time,area,centroid_x,centroid_y,velocity_x,velocity_y,circularity,max_speed\n")
        for row in table:
            f.write(",".join("" if not np.isfinite(v) else f"{v:.10g}" for v in row) + "\n")

    snaps = []
    for d in os.listdir(case):
        if not NUMBER.fullmatch(d):
            continue
        fn = os.path.join(case, d, info["alpha"])
        if not os.path.isfile(fn):
            continue
        a = read_alpha(fn, nx * ny)
        if a is None:
            continue
        field = a.reshape(ny, nx)
        cell = info["dx"]
        area_s = a.sum() * cell * cell
        length = contour_length(field - 0.5, cell)
        snaps.append((float(d), area_s, length, 2.0 * math.sqrt(math.pi * area_s) / length if length > 0 else math.nan))
    snaps.sort()
    with open(os.path.join(case, "contour.csv"), "w") as f:
        f.write("time,area,perimeter,circularity\n")
        for s in snaps:
            f.write(",".join(f"{v:.10g}" for v in s) + "\n")

    if not quiet:
        iv = int(np.argmax(table[:, 5]))
        print(f"{case}: {times.size} time steps to t = {times[-1]:.6g}")
        print(f"  centroid y(t = {table[-1, 0]:.6g}) = {table[-1, 3]:.5f}")
        print(f"  max rise velocity {table[iv, 5]:.5f} at t = {table[iv, 0]:.4f}")
        if len(snaps) > 1:
            ic = 1 + int(np.nanargmin([s[3] for s in snaps[1:]]))
            print(f"  min circularity (alpha = 0.5 contour, {len(snaps)} snapshots) {snaps[ic][3]:.4f} at t = {snaps[ic][0]:.4g}")
        ig = int(np.nanargmin(table[:, 6]))
        print(f"  min circularity (integral of |grad alpha|, every step) {table[ig, 6]:.4f} at t = {table[ig, 0]:.4g}")


if __name__ == "__main__":
    main()

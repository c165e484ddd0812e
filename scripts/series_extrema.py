"""The extremum of a sampled time series, located between its samples.

A run's metrics come every snapshot (0.01 apart for the Hysing bubble), so the largest sample puts
the time of the max rise velocity on that grid of 0.01, while the validation compares resolutions
whose times differ by less. The extremum is the vertex of the least-squares parabola through the
samples within `window` of the extreme sample (21 samples at 0.01, +-0.1: measured on the Hysing
bubble at dx = 1/40, 1/60, 1/80, windows of 0.05 to 0.15 moved the time by at most 0.005). Used by
validate_report.py, bench_case.py and quickstart.sh, for mlpgr and interFoam alike.
"""
import math


def extremum(times, values, kind="max", window=0.1):
    """(value, time) of the vertex of the parabola fitted around the largest (kind "max") or smallest
    ("min") finite sample. The extreme sample itself when fewer than 5 samples fall in the window,
    the fit is not concave (convex for "min"), or its vertex falls outside the window."""
    sign = 1.0 if kind == "max" else -1.0
    pairs = [(t, sign * v) for t, v in zip(times, values) if math.isfinite(t) and math.isfinite(v)]
    if not pairs:
        raise ValueError("no finite sample")
    t0, v0 = max(pairs, key=lambda p: p[1])
    near = [(t - t0, v) for t, v in pairs if abs(t - t0) <= window]
    if len(near) < 5:
        return sign * v0, t0
    # Normal equations of v = a + b s + c s^2 (s = t - t0, small and centred: well conditioned).
    m = [[0.0] * 3 for _ in range(3)]
    r = [0.0] * 3
    for s, v in near:
        p = (1.0, s, s * s)
        for i in range(3):
            r[i] += p[i] * v
            for j in range(3):
                m[i][j] += p[i] * p[j]
    a, b, c = _solve3(m, r)
    if not c < 0.0:
        return sign * v0, t0
    s = -b / (2.0 * c)
    if abs(s) > window:
        return sign * v0, t0
    return sign * (a + b * s + c * s * s), t0 + s


def _solve3(m, r):
    """Gaussian elimination with partial pivoting for a 3 x 3 system."""
    a = [row[:] + [r[i]] for i, row in enumerate(m)]
    for k in range(3):
        p = max(range(k, 3), key=lambda i: abs(a[i][k]))
        a[k], a[p] = a[p], a[k]
        for i in range(k + 1, 3):
            f = a[i][k] / a[k][k]
            for j in range(k, 4):
                a[i][j] -= f * a[k][j]
    x = [0.0] * 3
    for i in (2, 1, 0):
        x[i] = (a[i][3] - sum(a[i][j] * x[j] for j in range(i + 1, 3))) / a[i][i]
    return x

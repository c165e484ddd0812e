"""scripts/series_extrema.py against exact answers: the vertex of a sampled parabola, a sampled
non-parabolic peak (a Gaussian, whose vertex estimate has a known small bias), the minimum, and the
fallbacks to the extreme sample. Run by ctest (label unit); exits non-zero on a failure."""
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "scripts"))
from series_extrema import extremum  # noqa: E402

failures = []


def check(name, got, want, tol):
    ok = abs(got - want) <= tol
    print(f"{'ok  ' if ok else 'FAIL'} {name}: {got:.9g} (exact {want:.9g}, tolerance {tol:g})")
    if not ok:
        failures.append(name)


# A parabola sampled every 0.01 with its vertex between samples: recovered to round-off.
t = [0.01 * k for k in range(301)]
v = [0.2417 - 3.0 * (x - 0.92134) ** 2 for x in t]
val, at = extremum(t, v, "max")
check("parabola: time", at, 0.92134, 1e-9)
check("parabola: value", val, 0.2417, 1e-12)
# The largest sample is at 0.92; the vertex is 0.00134 away, which the sample grid cannot show.
check("parabola: largest sample", t[max(range(len(v)), key=v.__getitem__)], 0.92, 1e-12)

# A Gaussian peak of width w = 0.3: the parabola over +-0.1 also fits its fourth-order term. The
# window is centred on the largest sample (1.23), d = 0.0045 from the peak, so that term moves the
# vertex by about d (window / w)^2 / 3 = 1.7e-4 (measured 1.6e-4), and the value by O((window/w)^2)
# of the peak's curvature term.
g = [1.0 + 0.5 * math.exp(-((x - 1.2345) / 0.3) ** 2) for x in t]
val, at = extremum(t, g, "max")
check("gaussian: time", at, 1.2345, 3e-4)
check("gaussian: value", val, 1.5, 2e-3)

# Minimum of an upward parabola, with noise of 1e-5 on the samples: time within the noise's reach
# (noise / (curvature x window^2) x window ~ 1e-5 / (2 x 0.01) x 0.1).
noise = [1e-5 * math.sin(37.0 * k) for k in range(len(t))]
c = [0.9013 + 2.0 * (x - 1.9041) ** 2 + e for x, e in zip(t, noise)]
val, at = extremum(t, c, "min")
check("noisy minimum: time", at, 1.9041, 1e-3)
check("noisy minimum: value", val, 0.9013, 2e-5)

# Fallbacks: too few samples in the window, or the extreme at the end of a rising series.
val, at = extremum([0.0, 0.5, 1.0], [1.0, 3.0, 2.0], "max")
check("three samples: the sample itself", at, 0.5, 0.0)
rising = [x for x in t]
val, at = extremum(t, rising, "max")
check("rising series: the last sample", at, 3.0, 1e-12)
try:
    extremum([0.0, 1.0], [math.nan, math.nan])
    failures.append("no finite sample: no error")
    print("FAIL no finite sample: no error")
except ValueError:
    print("ok   no finite sample: ValueError")

sys.exit(1 if failures else 0)

#!/usr/bin/python3
"""PNG figures of mlpgr-postproc's CSV output, with reference curves (called by `mlpgr-postproc plot`;
run with Debian's /usr/bin/python3, which has python3-matplotlib).

  plot.py bubble --metrics M.csv [--reference hysing_c1g3l4.txt] --out DIR
  plot.py capillary-wave --amplitude A.csv [--reference R.csv] --out DIR
  plot.py droplet --profile P.csv [--jump DP] [--metrics M.csv] --out DIR
  plot.py rayleigh-taylor --extremes E.csv [--particles T1=F1.csv ...] --out DIR

Units are the case's own (SI for the validation cases), written on the axes.
"""
import argparse
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        sys.exit(f"plot.py: {path}: empty")
    head = [h.strip() for h in rows[0]]
    cols = {h: [] for h in head}
    for r in rows[1:]:
        if not r:
            continue
        for h, v in zip(head, r):
            cols[h].append(float(v))
    return cols


def read_table(path):
    """Whitespace table, '#' comments; list of columns."""
    cols = None
    with open(path) as f:
        for line in f:
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            vals = [float(v) for v in s.split()]
            if cols is None:
                cols = [[] for _ in vals]
            for c, v in zip(cols, vals):
                c.append(v)
    return cols


def save(fig, out, name):
    path = os.path.join(out, name)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(path)


def bubble(a):
    m = read_csv(a.metrics)
    ref = read_table(a.reference) if a.reference else None
    # Hysing et al. (2009) file columns: t, area, circularity, centroid y, rise velocity.
    for key, col, label, name in [("centroid_y", 3, "centroid height $y_c$ [m]", "bubble_centroid.png"),
                                  ("velocity_y", 4, "rise velocity $v_c$ [m/s]", "bubble_rise_velocity.png"),
                                  ("circularity", 2, "circularity [-]", "bubble_circularity.png")]:
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(m["time"], m[key], "o-", ms=3, label="mlpgr")
        if ref:
            ax.plot(ref[0], ref[col], "k--", lw=1.2, label="Hysing et al. 2009 (MooNMD, level 4)")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend()
        save(fig, a.out, name)


def capillary_wave(a):
    m = read_csv(a.amplitude)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(m["time"], m["amplitude"], "o", ms=3, label="mlpgr")
    if a.reference:
        r = read_csv(a.reference)
        ax.plot(r["time"], r["amplitude"], "k-", lw=1.2, label="Prosperetti (1981)")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("amplitude a [m]")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.grid(alpha=0.3)
    ax.legend()
    save(fig, a.out, "capillary_wave_amplitude.png")


def droplet(a):
    p = read_csv(a.profile)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(p["s"], p["value"], "o-", ms=3, label="mlpgr")
    if a.jump is not None:
        finite = [v for v in p["value"] if v == v]
        outside = min(finite)
        ax.axhline(outside + a.jump, color="k", ls="--", lw=1.2, label=f"Laplace: outside + sigma/R = {outside + a.jump:.4g}")
    ax.set_xlabel("distance along the profile s [m]")
    ax.set_ylabel("pressure p [Pa]")
    ax.grid(alpha=0.3)
    ax.legend()
    save(fig, a.out, "droplet_pressure_profile.png")
    if a.metrics:
        m = read_csv(a.metrics)
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.semilogy(m["time"], m["max_speed"], "-", label="max particle speed (parasitic currents)")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel("max speed |u| [m/s]")
        ax.grid(alpha=0.3, which="both")
        ax.legend()
        save(fig, a.out, "droplet_max_speed.png")


def rayleigh_taylor(a):
    e = read_csv(a.extremes)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(e["time"], e["y_max"], "-", label="bubble tip (highest interface point)")
    ax.plot(e["time"], e["y_min"], "--", label="spike tip (lowest interface point)")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("tip height y [m]")
    ax.grid(alpha=0.3)
    ax.legend()
    save(fig, a.out, "rayleigh_taylor_tips.png")
    if a.particles:
        n = len(a.particles)
        fig, axes = plt.subplots(1, n, figsize=(3 * n, 5), squeeze=False)
        for ax, spec in zip(axes[0], a.particles):
            t, path = spec.split("=", 1)
            p = read_csv(path)
            sc = ax.scatter(p["x"], p["y"], c=p["phase"], s=1.5, cmap="coolwarm", vmin=0, vmax=1)
            ax.set_aspect("equal")
            ax.set_title(f"t = {float(t):.4g} s")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
        cb = fig.colorbar(sc, ax=list(axes[0]), shrink=0.8)
        cb.set_label("phase index (alphabetical fluid order)")
        fig.savefig(os.path.join(a.out, "rayleigh_taylor_particles.png"), dpi=120, bbox_inches="tight")
        plt.close(fig)
        print(os.path.join(a.out, "rayleigh_taylor_particles.png"))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="kind", required=True)
    b = sub.add_parser("bubble")
    b.add_argument("--metrics", required=True)
    b.add_argument("--reference")
    c = sub.add_parser("capillary-wave")
    c.add_argument("--amplitude", required=True)
    c.add_argument("--reference")
    d = sub.add_parser("droplet")
    d.add_argument("--profile", required=True)
    d.add_argument("--jump", type=float)
    d.add_argument("--metrics")
    r = sub.add_parser("rayleigh-taylor")
    r.add_argument("--extremes", required=True)
    r.add_argument("--particles", nargs="*", default=[])
    for p in (b, c, d, r):
        p.add_argument("--out", required=True)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    {"bubble": bubble, "capillary-wave": capillary_wave, "droplet": droplet, "rayleigh-taylor": rayleigh_taylor}[a.kind](a)


if __name__ == "__main__":
    main()

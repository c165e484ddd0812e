#!/usr/bin/python3
"""Writes an OpenFOAM interFoam case for a rising-bubble manifest of mlpgr (cases/bubble-hysing-tc1.json).

usage: make_case.py CASE.json --cells N --end T --out DIR [--snapshot-interval S] [--cap-factor F]

Every physical parameter comes from the manifest: the domain and its boundaries (no-slip -> noSlip,
slip -> slip), gravity, the two fluids' densities and viscosities, the surface tension, the
fill (a box of one fluid covering the domain, then a circle of the other: the bubble) and the
Courant number (time.cfl -> maxCo and maxAlphaCo). The mesh is N cells across x, square cells,
one cell thick in z (empty front and back).

Numerics (the same as the set-up that produced the interFoam numbers of issue 8): MULES with
2 alpha correctors, PIMPLE with the momentum predictor, 2 outer and 2 pressure correctors, Euler
in time, linearUpwind for momentum, vanLeer for alpha, GAMG for p_rgh; the time step is adjusted
to maxCo and bounded by F times the capillary limit sqrt(rho_mean dx^3 / (2 pi sigma)) of
Brackbill et al. (1992).

Function objects record, every time step, the bubble's volume, its alpha-weighted mean height and
velocity, the integral of |grad alpha| (a perimeter) and the largest |U|; alpha is written every S
of simulated time for the contour circularity of post.py.
"""
import argparse
import json
import math
import os
import sys


def fail(msg):
    sys.exit(f"make_case.py: {msg}")


def read_manifest(path):
    try:
        with open(path) as f:
            case = json.load(f)
    except (OSError, ValueError) as e:
        fail(f"{path}: {e}")
    dom = case["domain"]
    (x0, y0), (x1, y1) = dom["min"], dom["max"]
    fill = case.get("fill", [])
    if len(fill) != 2 or "box" not in fill[0]["region"] or "circle" not in fill[1]["region"]:
        fail(f"{path}: /fill: expected a box of one fluid then a circle of the other (a bubble)")
    box = fill[0]["region"]["box"]
    if box["min"] != dom["min"] or box["max"] != dom["max"]:
        fail(f"{path}: /fill/0: the box must cover the domain")
    outer, bubble = fill[0]["fluid"], fill[1]["fluid"]
    if outer == bubble or any(e.get("velocity") for e in fill):
        fail(f"{path}: /fill: two different fluids at rest expected")
    fluids = {}
    for name in (outer, bubble):
        fl = case["fluids"][name]
        rho = float(fl["density"])
        nu = float(fl["kinematic_viscosity"]) if "kinematic_viscosity" in fl else float(fl["viscosity"]) / rho
        fluids[name] = (rho, nu)
    circle = fill[1]["region"]["circle"]
    bc = dom["boundaries"]
    for side in ("left", "right", "bottom", "top"):
        if bc[side] not in ("slip", "no-slip"):
            fail(f"{path}: /domain/boundaries/{side}: {bc[side]!r} is not supported here (slip, no-slip)")
    return dict(name=case.get("name", "case"), x0=x0, y0=y0, x1=x1, y1=y1, bc=bc,
                gravity=case.get("gravity", [0.0, 0.0]), sigma=float(case.get("surface_tension", 0.0)),
                outer=outer, bubble=bubble, fluids=fluids,
                centre=circle["center"], radius=float(circle["radius"]),
                cfl=float(case.get("time", {}).get("cfl", 0.25)))


def header(cls, obj, loc):
    return (f"FoamFile\n{{\n    version 2.0;\n    format ascii;\n    class {cls};\n"
            f"    location \"{loc}\";\n    object {obj};\n}}\n")


def g(v):
    return f"{v:.12g}"


def write_case(m, cells, end, out, snapshot_interval, cap_factor):
    lx, ly = m["x1"] - m["x0"], m["y1"] - m["y0"]
    nx = cells
    dx = lx / nx
    ny = round(ly / dx)
    if abs(ny * dx - ly) > 1e-9 * ly:
        fail(f"--cells {cells}: the domain height {ly} is not a whole number of cells {dx}")
    rho_o, nu_o = m["fluids"][m["outer"]]
    rho_b, nu_b = m["fluids"][m["bubble"]]
    sigma = m["sigma"]
    dt_cap = math.sqrt(0.5 * (rho_o + rho_b) * dx**3 / (2 * math.pi * sigma)) if sigma > 0 else math.inf
    max_dt = cap_factor * dt_cap if sigma > 0 else 0.01 * end
    alpha = f"alpha.{m['bubble']}"
    x0, y0, x1, y1, h = m["x0"], m["y0"], m["x1"], m["y1"], dx
    sides = ["bottom", "top", "left", "right"]
    files = {}
    files["system/blockMeshDict"] = header("dictionary", "blockMeshDict", "system") + f"""
convertToMeters 1;
vertices
(
    ({g(x0)} {g(y0)} 0) ({g(x1)} {g(y0)} 0) ({g(x1)} {g(y1)} 0) ({g(x0)} {g(y1)} 0)
    ({g(x0)} {g(y0)} {g(h)}) ({g(x1)} {g(y0)} {g(h)}) ({g(x1)} {g(y1)} {g(h)}) ({g(x0)} {g(y1)} {g(h)})
);
blocks ( hex (0 1 2 3 4 5 6 7) ({nx} {ny} 1) simpleGrading (1 1 1) );
edges ();
boundary
(
    bottom {{ type wall; faces ((0 1 5 4)); }}
    top    {{ type wall; faces ((3 7 6 2)); }}
    left   {{ type wall; faces ((0 4 7 3)); }}
    right  {{ type wall; faces ((1 2 6 5)); }}
    frontAndBack {{ type empty; faces ((0 3 2 1) (4 5 6 7)); }}
);
mergePatchPairs ();
"""
    files["constant/transportProperties"] = header("dictionary", "transportProperties", "constant") + f"""
phases ({m['bubble']} {m['outer']});   // {alpha} = 1 inside the bubble
{m['bubble']} {{ transportModel Newtonian; nu {g(nu_b)}; rho {g(rho_b)}; }}
{m['outer']} {{ transportModel Newtonian; nu {g(nu_o)}; rho {g(rho_o)}; }}
sigma {g(sigma)};
"""
    gx, gy = m["gravity"]
    files["constant/g"] = header("uniformDimensionedVectorField", "g", "constant") + f"""
dimensions [0 1 -2 0 0 0 0];
value ({g(gx)} {g(gy)} 0);
"""
    files["constant/turbulenceProperties"] = header("dictionary", "turbulenceProperties", "constant") + \
        "\nsimulationType laminar;\n"

    def boundary_field(per_side):
        s = "boundaryField\n{\n"
        for side in sides:
            s += f"    {side} {{ {per_side(side)} }}\n"
        return s + "    frontAndBack { type empty; }\n}\n"

    velocity_bc = {"no-slip": "type noSlip;", "slip": "type slip;"}
    files["0.orig/U"] = header("volVectorField", "U", "0") + \
        "\ndimensions [0 1 -1 0 0 0 0];\ninternalField uniform (0 0 0);\n" + \
        boundary_field(lambda s: velocity_bc[m["bc"][s]])
    files["0.orig/p_rgh"] = header("volScalarField", "p_rgh", "0") + \
        "\ndimensions [1 -1 -2 0 0 0 0];\ninternalField uniform 0;\n" + \
        boundary_field(lambda s: "type fixedFluxPressure; value uniform 0;")
    files["0.orig/p"] = header("volScalarField", "p", "0") + \
        "\ndimensions [1 -1 -2 0 0 0 0];\ninternalField uniform 0;\n" + \
        boundary_field(lambda s: "type calculated; value uniform 0;")
    files[f"0.orig/{alpha}"] = header("volScalarField", alpha, "0") + \
        "\ndimensions [0 0 0 0 0 0 0];\ninternalField uniform 0;\n" + \
        boundary_field(lambda s: "type zeroGradient;")
    cx, cy = m["centre"]
    # setAlphaField sets the exact cut-cell volume fraction of the cylinder.
    files["system/setAlphaFieldDict"] = header("dictionary", "setAlphaFieldDict", "system") + f"""
field     {alpha};
type      cylinder;
radius    {g(m['radius'])};
direction (0 0 1);
origin    ({g(cx)} {g(cy)} 0);
"""
    fo = 'libs ("libfieldFunctionObjects.so");'
    every_step = "writeControl timeStep; writeInterval 1;"
    files["system/controlDict"] = header("dictionary", "controlDict", "system") + f"""
application     interFoam;
startFrom       startTime;
startTime       0;
stopAt          endTime;
endTime         {g(end)};
deltaT          {min(1e-4, max_dt):.6g};
writeControl    adjustable;
writeInterval   {g(max(end / 6, snapshot_interval))};
purgeWrite      0;
writeFormat     ascii;
writePrecision  10;
writeCompression off;
timeFormat      general;
timePrecision   8;
runTimeModifiable no;
adjustTimeStep  yes;
maxCo           {g(m['cfl'])};
maxAlphaCo      {g(m['cfl'])};
maxDeltaT       {max_dt:.6g};   // {g(cap_factor)} x the capillary limit {dt_cap:.6g}

functions
{{
    readCentres  {{ type readFields; {fo} fields (Cx Cy); }}
    bubbleVol    {{ type volFieldValue; {fo} log false; writeFields false; regionType all;
                   operation volIntegrate; fields ({alpha}); {every_step} }}
    bubbleMean   {{ type volFieldValue; {fo} log false; writeFields false; regionType all;
                   operation weightedVolAverage; weightField {alpha}; fields (Cx Cy U); {every_step} }}
    gradAlpha    {{ type grad; {fo} field {alpha}; result gradAlpha; log false;
                   executeControl timeStep; writeControl writeTime; }}
    magGradAlpha {{ type mag; {fo} field gradAlpha; result magGradAlpha; log false;
                   executeControl timeStep; writeControl writeTime; }}
    perimeter    {{ type volFieldValue; {fo} log false; writeFields false; regionType all;
                   operation volIntegrate; fields (magGradAlpha); {every_step} }}
    maxSpeed     {{ type fieldMinMax; {fo} log false; mode magnitude; fields (U); {every_step} }}
    alphaSnap    {{ type writeObjects; libs ("libutilityFunctionObjects.so");
                   objects ({alpha}); writeOption anyWrite;
                   writeControl runTime; writeInterval {g(snapshot_interval)}; }}
}}
"""
    files["system/fvSchemes"] = header("dictionary", "fvSchemes", "system") + """
ddtSchemes      { default Euler; }
gradSchemes     { default Gauss linear; }
divSchemes
{
    div(rhoPhi,U)    Gauss linearUpwind grad(U);
    div(phi,alpha)   Gauss vanLeer;
    div(phirb,alpha) Gauss linear;
    div(((rho*nuEff)*dev2(T(grad(U))))) Gauss linear;
}
laplacianSchemes     { default Gauss linear corrected; }
interpolationSchemes { default linear; }
snGradSchemes        { default corrected; }
"""
    files["system/fvSolution"] = header("dictionary", "fvSolution", "system") + f"""
solvers
{{
    "{alpha}.*"
    {{
        nAlphaCorr      2;
        nAlphaSubCycles 1;
        cAlpha          1;
        MULESCorr       yes;
        nLimiterIter    5;
        solver          smoothSolver;
        smoother        symGaussSeidel;
        tolerance       1e-8;
        relTol          0;
    }}
    "pcorr.*"   {{ solver PCG; preconditioner DIC; tolerance 1e-8; relTol 0; }}
    p_rgh       {{ solver GAMG; smoother DIC; tolerance 1e-8; relTol 0.01; }}
    p_rghFinal  {{ $p_rgh; relTol 0; }}
    "U.*"       {{ solver smoothSolver; smoother symGaussSeidel; tolerance 1e-8; relTol 0; }}
}}
PIMPLE
{{
    momentumPredictor        yes;
    nOuterCorrectors         2;
    nCorrectors              2;
    nNonOrthogonalCorrectors 0;
    pRefCell                 0;
    pRefValue                0;
}}
relaxationFactors {{ equations {{ ".*" 1; }} }}
"""
    files["system/decomposeParDict"] = header("dictionary", "decomposeParDict", "system") + """
numberOfSubdomains 2;
method simple;
coeffs { n (1 2 1); }
"""
    for rel, text in files.items():
        p = os.path.join(out, rel)
        os.makedirs(os.path.dirname(p), exist_ok=True)
        with open(p, "w") as f:
            f.write(text)
    info = dict(case=m["name"], cells_x=nx, cells_y=ny, cells=nx * ny, dx=dx, thickness=h, end=end,
                alpha=alpha, bubble=m["bubble"], snapshot_interval=snapshot_interval,
                capillary_dt=dt_cap, max_dt=max_dt, max_co=m["cfl"])
    with open(os.path.join(out, "bench-case.json"), "w") as f:
        json.dump(info, f, indent=1)
    print(f"{out}: interFoam, {nx} x {ny} cells, end {g(end)}, capillary dt {dt_cap:.4g}, "
          f"maxDeltaT {max_dt:.4g}, maxCo {g(m['cfl'])}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("manifest")
    ap.add_argument("--cells", type=int, required=True, help="cells across x (square cells)")
    ap.add_argument("--end", type=float, help="end time (default: the manifest's time.end)")
    ap.add_argument("--out", required=True, help="case directory to write (created)")
    ap.add_argument("--snapshot-interval", type=float, default=0.02, help="simulated time between alpha writes")
    ap.add_argument("--cap-factor", type=float, default=1.0, help="maxDeltaT in units of the capillary limit")
    a = ap.parse_args()
    m = read_manifest(a.manifest)
    end = a.end
    if end is None:
        with open(a.manifest) as f:
            end = float(json.load(f)["time"]["end"])
    if a.cells < 4 or not end > 0:
        fail("--cells must be >= 4 and --end > 0")
    write_case(m, a.cells, end, a.out, a.snapshot_interval, a.cap_factor)


if __name__ == "__main__":
    main()

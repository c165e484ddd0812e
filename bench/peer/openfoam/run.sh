#!/usr/bin/env bash
# Meshes and runs a case written by make_case.py: blockMesh, setAlphaField, the cell centres, then
# interFoam under /usr/bin/time -v (wall time and peak memory of the solver alone go to
# CASE/log.time), with MPI on CORES > 1 (decomposePar / reconstructPar around it).
#   bench/peer/openfoam/run.sh CASE [CORES]
# Debian's openfoam package (v1912) installs its binaries in /usr/bin; they need WM_PROJECT_DIR.
# Exit status: interFoam's.
set -euo pipefail
case_dir=$1
cores=${2:-1}
export WM_PROJECT_DIR=${WM_PROJECT_DIR:-/usr/share/openfoam}
cd "$case_dir"
rm -rf 0 [1-9]* 0.[0-9]* postProcessing processor* log.*
cp -r 0.orig 0
blockMesh >log.blockMesh 2>&1
setAlphaField >log.setAlphaField 2>&1
postProcess -func writeCellCentres -time 0 >log.writeCellCentres 2>&1
status=0
if [ "$cores" -gt 1 ]; then
  sed -i "s/^numberOfSubdomains .*/numberOfSubdomains $cores;/; s/^coeffs .*/coeffs { n (1 $cores 1); }/" \
    system/decomposeParDict
  decomposePar >log.decomposePar 2>&1
  /usr/bin/time -v -o log.time mpirun --allow-run-as-root --oversubscribe -np "$cores" interFoam -parallel \
    >log.interFoam 2>&1 || status=$?
  reconstructPar >log.reconstructPar 2>&1 || true
else
  OMP_NUM_THREADS=1 /usr/bin/time -v -o log.time interFoam >log.interFoam 2>&1 || status=$?
fi
exit "$status"

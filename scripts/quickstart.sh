#!/usr/bin/env bash
# Quick start: installs the dependencies, builds mlpgr and runs the main job.
# Until the two-phase solver lands, the main job is the two programs' --version lines.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${MLPGR_BUILD_DIR:-$root/build}

"$root/scripts/install-deps.sh"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j "$(nproc)"

"$build/bin/mlpgr-runner" --version
"$build/bin/mlpgr-postproc" --version

#!/usr/bin/env bash
# Fuzzes the manifest loader with libFuzzer (tests/fuzz/manifest.cpp) for a while. Not part of CI.
#
#   scripts/fuzz.sh [SECONDS] [BUILD_DIR]      default: 300 s, build-fuzz
#
# Builds fuzz_manifest with clang, AddressSanitizer and coverage instrumentation of every library
# (a separate build directory), seeds the corpus with cases/*.json, and runs libFuzzer with a
# dictionary of the schema's keys. Findings (crashes, leaks, timeouts, out-of-memory) are written to
# BUILD_DIR/fuzz/artifacts/; the fuzzer keeps going after each one (-fork=1 -ignore_*).
set -euo pipefail
SECONDS_TO_RUN=${1:-300}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BUILD=${2:-$ROOT/build-fuzz}
JOBS=${JOBS:-2}

command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ is needed (apt-get install clang)" >&2; exit 2; }

cmake -S "$ROOT" -B "$BUILD" -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMLPGR_FUZZ=ON -DMLPGR_BUILD_TESTS=OFF -DMLPGR_BUILD_BENCH=OFF \
  -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link,address -fno-omit-frame-pointer" >/dev/null
cmake --build "$BUILD" -j"$JOBS" --target fuzz_manifest

WORK=$BUILD/fuzz
mkdir -p "$WORK/corpus" "$WORK/artifacts"
cp -n "$ROOT"/cases/*.json "$WORK/corpus/" 2>/dev/null || true
# Dictionary: every quoted key and enum value of the schema, plus JSON punctuation.
{
  grep -o '"[a-z_][a-z0-9_-]*"' "$ROOT/docs/case.schema.json" | sort -u | awk '{printf "k%d=%s\n", NR, $0}'
  cat <<'DICT'
p1="{"
p2="}"
p3="["
p4="]"
p5=":"
p6=","
p7="1e308"
p8="-0.0"
p9="\x0a--set\x0a"
DICT
} >"$WORK/manifest.dict"

echo "fuzz.sh: running fuzz_manifest for ${SECONDS_TO_RUN} s (artifacts in $WORK/artifacts)"
cd "$WORK"
start=$(date +%s)
"$BUILD/bin/fuzz_manifest" -max_total_time="$SECONDS_TO_RUN" -timeout=10 -rss_limit_mb=2048 -max_len=8192 \
  -dict="$WORK/manifest.dict" -artifact_prefix="$WORK/artifacts/" -fork=1 -ignore_crashes=1 -ignore_timeouts=1 \
  -ignore_ooms=1 "$WORK/corpus" >"$WORK/fuzz.log" 2>&1 || true
echo "fuzz.sh: ran $(( $(date +%s) - start )) s; log $WORK/fuzz.log; last status:"
grep -E "^#[0-9]+" "$WORK/fuzz.log" | tail -1 || true
grep -E "^==[0-9]+==ERROR|^SUMMARY|threw something other|Test unit written" "$WORK/fuzz.log" | sort | uniq -c || true
echo "fuzz.sh: findings in $WORK/artifacts:"
ls "$WORK/artifacts"


#!/usr/bin/env bash
# Runs the weights fuzz targets (built by `scripts/build.sh fuzz`) for a
# bounded time and fails on any crash, sanitizer report, leak or timeout.
# Usage: scripts/fuzz.sh [SECONDS]   (default 60; the reader gets SECONDS,
# the safetensors header parser a quarter of it, at least 10 s)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
dir=build/fuzz/tests/fuzz
for bin in fuzz_weights_reader fuzz_safetensors_header; do
  [[ -x $dir/$bin ]] || { echo "fuzz.sh: $dir/$bin missing; run scripts/build.sh fuzz" >&2; exit 1; }
done
[[ -d $dir/seeds/reader ]] || { echo "fuzz.sh: seed corpus missing in $dir/seeds" >&2; exit 1; }
st_seconds=$(( seconds / 4 > 10 ? seconds / 4 : 10 ))
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
run() {
  local bin=$1 secs=$2 seeds=$3
  local corpus=build/fuzz/corpus/$bin
  mkdir -p "$corpus" build/fuzz/artifacts
  echo "fuzz.sh: $bin for ${secs}s"
  # The working corpus persists between runs under build/; seeds are read-only input.
  "$dir/$bin" -max_total_time="$secs" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix=build/fuzz/artifacts/ "$corpus" "$seeds" 2>&1 | tail -n 15
  return "${PIPESTATUS[0]}"
}
run fuzz_weights_reader "$seconds" "$dir/seeds/reader"
run fuzz_safetensors_header "$st_seconds" "$dir/seeds/safetensors"
echo "fuzz.sh: no crashes"

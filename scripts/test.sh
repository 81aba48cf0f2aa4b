#!/usr/bin/env bash
# README command (2): install what is missing, build, and pass every test:
# the release suite (-Werror), the same suite under ASan+UBSan, and a bounded
# libFuzzer run of the weights reader. .ci/run calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}
start=$(date +%s)
stamp() { echo "== [$(( $(date +%s) - start ))s] $*"; }

stamp "setup"
scripts/setup.sh

stamp "release build"
scripts/build.sh release
stamp "release tests"
ctest --test-dir build/release --output-on-failure -j 2 --timeout 600

stamp "asan+ubsan build"
scripts/build.sh asan
stamp "asan+ubsan tests"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build/asan --output-on-failure -j 2 --timeout 900

if [[ -d tests/fuzz ]]; then
  stamp "fuzz build"
  scripts/build.sh fuzz
  stamp "fuzz run"
  scripts/fuzz.sh "${GRASPRT_FUZZ_SECONDS:-60}"
fi
stamp "all tests passed"

#!/usr/bin/env bash
# README command (1): install what is missing, build, and run the main job on
# the shipped default. Output goes to out/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --runtime-only
GRASPRT_BUILD_ARGS=(-DGRASPRT_BUILD_TESTS=OFF -DGRASPRT_BUILD_BENCH=OFF)
scripts/build.sh release "${GRASPRT_BUILD_ARGS[@]}"
bin=build/release/bin/grasprt
mkdir -p out
"$bin" info
"$bin" make-sample -o out/sample.grw
"$bin" inspect out/sample.grw

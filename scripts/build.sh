#!/usr/bin/env bash
# Configures and builds grasprt into build/<flavour>.
# Usage: scripts/build.sh [release|asan|fuzz] [extra cmake args...]
set -euo pipefail
cd "$(dirname "$0")/.."
flavour=${1:-release}
shift || true
jobs=${GRASPRT_JOBS:-$(nproc)}
case "$flavour" in
  release)
    cmake -S . -B build/release -G Ninja -DCMAKE_BUILD_TYPE=Release -DGRASPRT_WERROR=ON \
      -DGRASPRT_BUILD_TESTS=ON -DGRASPRT_BUILD_BENCH=ON -DGRASPRT_BUILD_TOOLS=ON "$@" ;;
  asan)
    # Sanitizer build: tests only, -O1 keeps it fast enough for the suite.
    cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" -DGRASPRT_SANITIZE=ON -DGRASPRT_WERROR=ON \
      -DGRASPRT_BUILD_BENCH=OFF "$@" ;;
  fuzz)
    CC=clang CXX=clang++ cmake -S . -B build/fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DGRASPRT_BUILD_FUZZ=ON -DGRASPRT_BUILD_TESTS=OFF -DGRASPRT_BUILD_BENCH=OFF \
      -DGRASPRT_BUILD_TOOLS=OFF "$@" ;;
  *) echo "unknown flavour '$flavour' (release|asan|fuzz)" >&2; exit 2 ;;
esac
targets=()
# The fuzz targets compile the reader's sources themselves with fuzzer
# instrumentation; building the whole library there would only cost CI time.
[[ $flavour == fuzz ]] && targets=(--target fuzz_weights_reader fuzz_safetensors_header fuzz_seeds)
cmake --build "build/$flavour" -j "$jobs" "${targets[@]}"

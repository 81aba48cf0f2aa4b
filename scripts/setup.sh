#!/usr/bin/env bash
# Installs exactly the Debian packages grasprt needs; safe to run again.
# Usage: scripts/setup.sh [--runtime-only]
#   --runtime-only  skip the test/benchmark oracles (python3-torch, numpy,
#                   OpenBLAS, Open3D).
set -euo pipefail

build_pkgs=(
  cmake ninja-build g++ clang clang-format libclang-rt-14-dev pkg-config
  libeigen3-dev libopencv-dev libsuitesparse-dev libomp-dev libassimp-dev
  nlohmann-json3-dev libgtest-dev libbenchmark-dev
)
# Test-time oracles and the PyTorch/Open3D benchmark anchors; never needed to
# run inference.
oracle_pkgs=(python3-torch python3-numpy libopenblas0-pthread python3-open3d)

pkgs=("${build_pkgs[@]}")
[[ "${1:-}" == "--runtime-only" ]] || pkgs+=("${oracle_pkgs[@]}")

missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [[ ${#missing[@]} -eq 0 ]]; then
  echo "setup: all ${#pkgs[@]} packages present"
  exit 0
fi
echo "setup: installing ${missing[*]}"
sudo_cmd=()
[[ $(id -u) -eq 0 ]] || sudo_cmd=(sudo)
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"

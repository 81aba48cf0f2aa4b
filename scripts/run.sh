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
# Stage 2: shipped mug sketch + instruction -> grasp sketch and attention maps
# (seeded random weights at the default config until a trained model exists).
"$bin" grasp-sketch --sample --out-dir out/diffusion
# Stage 4 on the shipped parametric gripper (the voxel stage that will
# generate the gripper shape is not built yet): write it, then register the
# model onto it and print (R, T, width).
"$bin" make-gripper out/gripper.ply
"$bin" grasp-pose out/gripper.ply | tee out/grasp_pose.json

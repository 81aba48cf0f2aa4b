#!/bin/sh
# Kernel benchmarks pinned to 2 cores, with the PyTorch anchor measured in
# the same run, printed as a table (and as JSON with --json).
#
#   scripts/bench_kernels.sh [--filter REGEX] [--json OUT.json] [--no-torch] [--build DIR]
#                            [--threads 1 --cpu-time] [--machine MACHINE.json]
#
# REGEX selects benchmarks by name, "<op>/<key>=<value>/..." (e.g.
# 'conv2d/.*cin=320', '^linear', 'conv3d_vjp'). Builds nothing: run
# scripts/build.sh release first (DIR defaults to build/release).
# --threads 1 --cpu-time: single-core comparison on main-thread CPU time,
# for a machine that other jobs share (wall times there mean little).
# --machine: reuse a ceiling measured earlier (bench_machine --json) instead
# of measuring it now.
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
filter=.
json=
notorch=
threads=2
cputime=
machine=
build="$root/build/release"
while [ $# -gt 0 ]; do
  case "$1" in
    --filter) filter=$2; shift 2 ;;
    --json) json=$2; shift 2 ;;
    --no-torch) notorch=--no-torch; shift ;;
    --build) build=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --cpu-time) cputime=--cpu-time; shift ;;
    --machine) machine=$2; shift 2 ;;
    *) echo "usage: $0 [--filter REGEX] [--json OUT.json] [--no-torch] [--build DIR] [--threads N] [--cpu-time] [--machine FILE]" >&2; exit 2 ;;
  esac
done
bin="$build/bin"
[ -x "$bin/bench_machine" ] || { echo "error: $bin/bench_machine not built (run scripts/build.sh release)" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if [ -n "$machine" ]; then cp "$machine" "$tmp/machine.json"; else "$bin/bench_machine" --json "$tmp/machine.json" > /dev/null; fi
results=
for b in "$bin"/bench_kernels_*; do
  name=$(basename "$b")
  GRASPRT_BENCH_THREADS=$threads "$b" --benchmark_filter="$filter" --benchmark_format=console --benchmark_out_format=json \
    --benchmark_out="$tmp/$name.json" > "$tmp/$name.log" 2>&1 || { cat "$tmp/$name.log" >&2; exit 1; }
  results="$results $tmp/$name.json"
done
# PyTorch at its best: 2 threads (set in the script), OpenBLAS tuning
# variables unset, glibc heap trimming off, same 2 cores.
cpus=$(/usr/bin/python3 -c 'import os; print(",".join(map(str, sorted(os.sched_getaffinity(0))[:2])))')
set -- --machine "$tmp/machine.json" --threads "$threads"
[ -n "$cputime" ] && set -- "$@" "$cputime"
[ -n "$json" ] && set -- "$@" --json "$json"
[ -n "$notorch" ] && set -- "$@" "$notorch"
# shellcheck disable=SC2086
env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE MALLOC_TOP_PAD_=536870912 OMP_NUM_THREADS="$threads" \
  taskset -c "$cpus" /usr/bin/python3 "$root/bench/kernel_table.py" "$@" $results

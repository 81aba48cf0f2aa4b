// Registration helpers for the kernel benchmarks (bench/bench_kernels_*.cpp).
//
// Every kernel benchmark is named "<op>/<key>=<value>/..." (e.g.
// "conv2d/n=1/cin=320/cout=320/h=32/w=32/k=3/s=1/p=1"). bench/kernel_table.py
// parses that name, asks the PyTorch anchor module for the same op and
// parameters (bench/anchors/torch_*.py), and prints GFLOP/s or GB/s, % of the
// measured machine peak and the ratio to PyTorch. Each benchmark reports the
// FLOPs and bytes of ONE call as the counters "flops" and "bytes" so the
// table can turn the median time into rates; GFLOP/s is also shown directly.
//
// Runs: the process is pinned to 2 cores with 2 threads (GRASPRT_BENCH_THREADS
// overrides the thread count, e.g. 1 for CPU-time runs); one untimed call
// plus a short warm-up, then 3 repetitions of >= 50 ms whose median the table uses.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace grasprt::bench {

struct KernelBenchSpec {
  std::string op;                                       // anchor key, e.g. "conv2d"
  std::vector<std::pair<std::string, int64_t>> params;  // name order = name order
  double flops = 0;                                     // per call (2 per multiply-add)
  double bytes = 0;                                     // per call, compulsory traffic
};

// Builds the closure that runs one call; invoked only if the benchmark is
// selected, so unselected shapes allocate nothing.
using KernelSetup = std::function<std::function<void()>()>;

std::string kernel_bench_name(const KernelBenchSpec& spec);
void register_kernel_bench(const KernelBenchSpec& spec, KernelSetup setup);

// Pins, parses Google Benchmark flags, runs the selected benchmarks.
int kernel_bench_main(int argc, char** argv);

}  // namespace grasprt::bench

#include "bench/common/kernel_bench.hpp"

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>

#include "engine/threads.hpp"

#include "bench/common/machine.hpp"

namespace grasprt::bench {

std::string kernel_bench_name(const KernelBenchSpec& spec) {
  std::string n = spec.op;
  for (const auto& [k, v] : spec.params) n += "/" + k + "=" + std::to_string(v);
  return n;
}

void register_kernel_bench(const KernelBenchSpec& spec, KernelSetup setup) {
  const double flops = spec.flops, bytes = spec.bytes;
  benchmark::RegisterBenchmark(kernel_bench_name(spec).c_str(),
                               [setup, flops, bytes](benchmark::State& state) {
                                 std::function<void()> run = setup();
                                 run();  // untimed first call: page faults, packing caches
                                 for (auto _ : state) run();
                                 state.counters["flops"] = flops;
                                 state.counters["bytes"] = bytes;
                                 state.counters["GFLOP/s"] = benchmark::Counter(
                                     flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
                               })
      ->Unit(benchmark::kMillisecond)
      ->UseRealTime()
      ->MinWarmUpTime(0.02)
      ->MinTime(0.05)
      ->Repetitions(3)
      ->ReportAggregatesOnly(true);
}

int kernel_bench_main(int argc, char** argv) {
  pin_benchmark_process();
  // GRASPRT_BENCH_THREADS=1: single-core runs whose CPU time (the main
  // thread's) is robust against other processes sharing the cores.
  if (const char* t = std::getenv("GRASPRT_BENCH_THREADS")) grasprt::set_num_threads(std::atoi(t));
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

}  // namespace grasprt::bench

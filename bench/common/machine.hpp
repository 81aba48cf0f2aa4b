// The measured machine ceiling every benchmark reports against: FP32 FMA peak
// and stream (triad) bandwidth on 1 and 2 pinned cores. Measured once per
// process, on first use (about a second), by the same code bench_machine runs.
#pragma once

#include <string>

namespace grasprt::bench {

struct MachinePeak {
  double fma_gflops_1core = 0;  // f32 FLOP/s / 1e9, 2 FLOP per FMA lane
  double fma_gflops_2core = 0;
  double stream_gbs_1core = 0;  // triad a = b + s*c, 12 bytes per element (STREAM convention)
  double stream_gbs_2core = 0;
  std::string isa;  // the vector ISA the FMA loop used
};

// Pins the process to 2 cores (first two of its affinity mask) and sets the
// thread count to 2; every benchmark calls this before measuring.
void pin_benchmark_process();

const MachinePeak& machine_peak();

// "12.3 % of peak" helpers for benchmark counters.
double percent_of_fma_peak(double gflops, int cores = 2);
double percent_of_stream(double gbs, int cores = 2);

}  // namespace grasprt::bench

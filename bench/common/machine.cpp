#include "bench/common/machine.hpp"

#include <immintrin.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include "engine/aligned_buffer.hpp"
#include "engine/cpu_features.hpp"
#include "engine/threads.hpp"

namespace grasprt::bench {
namespace {

using Clock = std::chrono::steady_clock;

// 16 independent accumulator chains: enough to cover FMA latency x ports on
// current x86 cores, so the loop is throughput-bound.
__attribute__((target("avx512f"))) float fma_loop_avx512(long iters) {
  __m512 acc[16];
  for (int i = 0; i < 16; ++i) acc[i] = _mm512_set1_ps(static_cast<float>(i) * 1e-3f);
  const __m512 a = _mm512_set1_ps(0.999999f), b = _mm512_set1_ps(1e-7f);
  for (long it = 0; it < iters; ++it) {
    // Unrolled so the accumulators live in registers (a rolled loop keeps
    // them in memory and measures store-forwarding latency, ~40% of peak).
#pragma GCC unroll 16
    for (int i = 0; i < 16; ++i) acc[i] = _mm512_fmadd_ps(acc[i], a, b);
  }
  __m512 s = acc[0];
  for (int i = 1; i < 16; ++i) s = _mm512_add_ps(s, acc[i]);
  alignas(64) float out[16];
  _mm512_store_ps(out, s);
  return out[0] + out[15];
}

__attribute__((target("avx2,fma"))) float fma_loop_avx2(long iters) {
  __m256 acc[12];
  for (int i = 0; i < 12; ++i) acc[i] = _mm256_set1_ps(static_cast<float>(i) * 1e-3f);
  const __m256 a = _mm256_set1_ps(0.999999f), b = _mm256_set1_ps(1e-7f);
  for (long it = 0; it < iters; ++it) {
#pragma GCC unroll 12
    for (int i = 0; i < 12; ++i) acc[i] = _mm256_fmadd_ps(acc[i], a, b);
  }
  __m256 s = acc[0];
  for (int i = 1; i < 12; ++i) s = _mm256_add_ps(s, acc[i]);
  float out[8];
  _mm256_storeu_ps(out, s);
  return out[0] + out[7];
}

// Best-of-5 GFLOP/s of the FMA loop on `threads` threads.
double measure_fma(int threads, bool avx512) {
  const long iters = 20'000'000;
  const double flops_per_iter = avx512 ? 16.0 * 16 * 2 : 12.0 * 8 * 2;
  double best = 0;
  float sink = 0;
  for (int rep = 0; rep < 5; ++rep) {
    const auto t0 = Clock::now();
#pragma omp parallel num_threads(threads)
    {
      const float r = avx512 ? fma_loop_avx512(iters / 4) : fma_loop_avx2(iters / 4);
#pragma omp atomic
      sink += r;
    }
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    best = std::max(best, threads * flops_per_iter * (iters / 4) / s / 1e9);
  }
  // Keeps the loop's result observable so it is not optimised away.
  if (sink == 12345.0f) std::fprintf(stderr, " ");
  return best;
}

// Best-of-5 triad bandwidth over arrays far larger than the last-level cache.
double measure_triad(int threads) {
  const size_t n = size_t{32} << 20;  // 32 Mi floats = 128 MiB per array
  auto a = AlignedBuffer::allocate(n * 4).value(), b = AlignedBuffer::allocate(n * 4).value(),
       c = AlignedBuffer::allocate(n * 4).value();
  auto* pa = reinterpret_cast<float*>(a.data());
  auto* pb = reinterpret_cast<float*>(b.data());
  auto* pc = reinterpret_cast<float*>(c.data());
  const auto nn = static_cast<long>(n);
#pragma omp parallel for num_threads(threads) schedule(static)
  for (long i = 0; i < nn; ++i) {
    pa[i] = 0;
    pb[i] = 1;
    pc[i] = 2;
  }
  double best = 0;
  for (int rep = 0; rep < 5; ++rep) {
    const auto t0 = Clock::now();
#pragma omp parallel for num_threads(threads) schedule(static)
    for (long i = 0; i < nn; ++i) pa[i] = pb[i] + 0.5f * pc[i];
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    best = std::max(best, 12.0 * static_cast<double>(n) / s / 1e9);
  }
  return best;
}

MachinePeak measure() {
  pin_benchmark_process();
  MachinePeak p;
  const bool avx512 = cpu_features().best == Isa::kAvx512;
  p.isa = avx512 ? "avx512" : "avx2";
  p.fma_gflops_1core = measure_fma(1, avx512);
  p.fma_gflops_2core = measure_fma(2, avx512);
  p.stream_gbs_1core = measure_triad(1);
  p.stream_gbs_2core = measure_triad(2);
  return p;
}

}  // namespace

void pin_benchmark_process() {
  if (!pin_to_cores(2)) std::fprintf(stderr, "warning: could not pin to 2 cores\n");
  set_num_threads(2);
}

const MachinePeak& machine_peak() {
  static const MachinePeak peak = measure();
  return peak;
}

double percent_of_fma_peak(double gflops, int cores) {
  const MachinePeak& p = machine_peak();
  return 100.0 * gflops / (cores == 1 ? p.fma_gflops_1core : p.fma_gflops_2core);
}

double percent_of_stream(double gbs, int cores) {
  const MachinePeak& p = machine_peak();
  return 100.0 * gbs / (cores == 1 ? p.stream_gbs_1core : p.stream_gbs_2core);
}

}  // namespace grasprt::bench

// Threading: one API for the thread count and one static, deterministic way to
// split work. OpenMP is underneath; the partition depends only on the range
// and the thread count, never on timing, so the same inputs and thread count
// give bit-identical results (reductions combine partial results in thread
// order).
#pragma once

#include <cstdint>

namespace grasprt {

// Sets the number of threads every later parallel region uses (>= 1).
void set_num_threads(int n);
int num_threads();

// [begin, end) of chunk `i` of `n` equal chunks of [0, total).
struct Range {
  int64_t begin;
  int64_t end;
};
inline Range static_chunk(int64_t total, int chunk, int chunks) {
  return {total * chunk / chunks, total * (chunk + 1) / chunks};
}

// Runs fn(begin, end) on disjoint static chunks of [0, total) in parallel.
// `min_grain` keeps tiny ranges on fewer threads.
template <typename Fn>
void parallel_for(int64_t total, Fn&& fn, int64_t min_grain = 1) {
  if (total <= 0) return;
  int t = num_threads();
  if (min_grain > 1 && total / min_grain < t)
    t = static_cast<int>(total / min_grain > 0 ? total / min_grain : 1);
  if (t <= 1) {
    fn(int64_t{0}, total);
    return;
  }
#pragma omp parallel num_threads(t)
  {
#pragma omp for schedule(static, 1)
    for (int c = 0; c < t; ++c) {
      const Range r = static_chunk(total, c, t);
      if (r.begin < r.end) fn(r.begin, r.end);
    }
  }
}

// Pins the calling process's threads to the first `cores` CPUs of its
// affinity mask (benchmarks use 2). Returns false if the OS refuses.
bool pin_to_cores(int cores);

}  // namespace grasprt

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

namespace detail {
// This thread's rank in the current parallel team and the team's size (0 and
// 1 outside a region).
int team_rank();
int team_size();
}  // namespace detail

// Waits until every thread of the current parallel_region team has reached
// it (no-op outside a region or in a team of one).
void team_barrier();

// Runs fn(begin, end) on disjoint static chunks of [0, total) in parallel.
// `min_grain` keeps tiny ranges on fewer threads (one thread: fn runs inline
// on the caller, no parallel region). Chunk c of t is static_chunk(total, c,
// t), run by team thread c (c mod the team size when the team is smaller,
// e.g. nested inside another region: then one thread runs every chunk in
// order), so what each chunk computes never depends on timing.
// One barrier per call (the region's end): a parallel region costs a few
// microseconds here (2-core EPYC VM, libgomp), which a U-Net pass at 16x16
// pays ~250 times; the former `omp for` inside the region added a second.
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
    const int team = detail::team_size();
    for (int c = detail::team_rank(); c < t; c += team) {
      const Range r = static_chunk(total, c, t);
      if (r.begin < r.end) fn(r.begin, r.end);
    }
  }
}

// Runs fn(rank, team) once on each thread of a team of up to `t` threads
// (team = the size actually granted: 1 when t <= 1 or nested inside another
// region, then fn runs inline on the caller). For kernels that need a
// team_barrier() between two phases inside one region; everything else uses
// parallel_for. fn must split its work by (rank, team) statically.
template <typename Fn>
void parallel_region(int t, Fn&& fn) {
  if (t > num_threads()) t = num_threads();
  if (t <= 1) {
    fn(0, 1);
    return;
  }
#pragma omp parallel num_threads(t)
  fn(detail::team_rank(), detail::team_size());
}

// Pins the calling process's threads to the first `cores` CPUs of its
// affinity mask (benchmarks use 2). Returns false if the OS refuses.
bool pin_to_cores(int cores);

}  // namespace grasprt

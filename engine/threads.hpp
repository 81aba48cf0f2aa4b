// Threading: one API for the thread count and one static, deterministic way to
// split work. A process-wide spin-then-sleep worker pool is underneath
// (engine/thread_pool.hpp: ownership, lifetime, fork behaviour); the
// partition depends only on the range and the thread count, never on
// timing, so the same inputs and thread count give bit-identical results
// (reductions combine partial results in thread order). The one exception,
// parallel_for_claimed, lets a thread that is done take another's items:
// only for items whose results do not depend on who runs them.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <type_traits>

namespace grasprt {

// Sets the number of threads every later parallel region uses (>= 1; the
// pool resizes at the next region). The default is OpenMP's
// (OMP_NUM_THREADS, else the CPUs available), read on first use.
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
using RegionBody = void (*)(const void* ctx, int rank, int team);
// True on any rank of a running region (a region opened there runs inline).
bool in_region();
// Runs body(ctx, rank, team) on a team of up to t >= 2 threads, rank 0 on
// the caller; returns when all ranks have.
void run_team(int t, RegionBody body, const void* ctx);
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
// A U-Net pass at 16x16 opens ~250 regions of a few microseconds each, so a
// region's fork/join must cost well under a microsecond when the workers
// are awake (the pool: a store and a spin, no syscall).
template <typename Fn>
void parallel_for(int64_t total, Fn&& fn, int64_t min_grain = 1) {
  if (total <= 0) return;
  int t = num_threads();
  if (min_grain > 1 && total / min_grain < t)
    t = static_cast<int>(total / min_grain > 0 ? total / min_grain : 1);
  // Never more chunks than items: with total < t the static chunks are the
  // same single items either way, but an empty chunk would hold a whole
  // rank idle at the join (e.g. a 2-D conv's pack over its depth of 1 ran
  // entirely on rank 1 while the caller waited).
  if (total < t) t = static_cast<int>(total);
  if (t <= 1) {
    fn(int64_t{0}, total);
    return;
  }
  struct Job {
    std::remove_reference_t<Fn>* fn;
    int64_t total;
    int chunks;
  };
  const Job job{&fn, total, t};
  auto body = [](const void* ctx, int rank, int team) {
    const Job& j = *static_cast<const Job*>(ctx);
    for (int c = rank; c < j.chunks; c += team) {
      const Range r = static_chunk(j.total, c, j.chunks);
      if (r.begin < r.end) (*j.fn)(r.begin, r.end);
    }
  };
  if (detail::in_region()) {
    body(&job, 0, 1);
    return;
  }
  detail::run_team(t, body, &job);
}

// Runs fn(rank, team) once on each thread of a team of up to `t` threads
// (team = the size actually granted: 1 when t <= 1 or nested inside another
// region, then fn runs inline on the caller). For kernels that need a
// team_barrier() between two phases inside one region; everything else uses
// parallel_for. fn must split its work by (rank, team) statically.
template <typename Fn>
void parallel_region(int t, Fn&& fn) {
  if (t > num_threads()) t = num_threads();
  if (t <= 1 || detail::in_region()) {
    fn(0, 1);
    return;
  }
  detail::run_team(
      t,
      [](const void* ctx, int rank, int team) {
        (*static_cast<std::remove_reference_t<Fn>*>(const_cast<void*>(ctx)))(rank, team);
      },
      &fn);
}

// Runs fn(i, i + 1) for every item of [0, total) on the thread team, for
// work items whose results do not depend on which thread runs them: each thread walks its static
// share front to back (as parallel_for would: consecutive items share input rows and weights in its
// caches), and a thread that has finished takes single items from the back
// of another's share. Every item writes its own outputs in a fixed
// summation order whoever runs it, so results stay bit-identical for any
// thread count and any timing; what changes is that a core slowed by
// something outside the process (an interrupt, a neighbour's time slice,
// the host) no longer holds the whole call at the join. Measured with the
// static split (GRASPRT_REGION_PROFILE, the direct conv 512 -> 512 @64^2): rank 1 busy
// 58.9 ms vs rank 0 52.2 ms per call in one run, 91.0 vs 58.1 in another
// (docs/kernels-conv2d.md, session 8).
template <class Fn>
void parallel_for_claimed(int64_t total, const Fn& fn) {
  constexpr int kMaxTeam = 64;
  const int t = static_cast<int>(std::min<int64_t>(num_threads(), total));
  if (t <= 1 || t > kMaxTeam || total >= (int64_t{1} << 31)) {
    parallel_for(total, fn);
    return;
  }
  // Share r is [front, back) packed as front << 32 | back, one cache line
  // each: its owner takes the front item, thieves the back one.
  struct alignas(64) Share {
    std::atomic<uint64_t> fb;
  };
  Share share[kMaxTeam];
  for (int r = 0; r < t; ++r) {
    const Range c = static_chunk(total, r, t);
    share[r].fb.store(static_cast<uint64_t>(c.begin) << 32 | static_cast<uint64_t>(c.end),
                      std::memory_order_relaxed);
  }
  auto take = [&](int r, bool front, int64_t* item) {
    uint64_t v = share[r].fb.load(std::memory_order_relaxed);
    for (;;) {
      const uint64_t f = v >> 32, b = v & 0xffffffffu;
      if (f >= b) return false;
      const uint64_t w = front ? (f + 1) << 32 | b : f << 32 | (b - 1);
      if (share[r].fb.compare_exchange_weak(v, w, std::memory_order_relaxed)) {
        *item = static_cast<int64_t>(front ? f : b - 1);
        return true;
      }
    }
  };
  parallel_region(t, [&](int rank, int team) {
    // A smaller team than t (nested: one thread) owns shares rank, rank +
    // team, ...; then every thread empties what is left anywhere.
    int64_t i = 0;
    for (int r = rank; r < t; r += team)
      while (take(r, true, &i)) fn(i, i + 1);
    for (int k = 1; k <= t; ++k)
      while (take((rank + k) % t, false, &i)) fn(i, i + 1);
  });
}

// Pins the calling thread to the first `cores` CPUs of its affinity mask
// (benchmarks use 2) and restarts the pool's workers so they inherit it.
// Returns false if the OS refuses.
bool pin_to_cores(int cores);

}  // namespace grasprt

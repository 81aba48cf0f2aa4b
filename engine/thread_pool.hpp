// The worker pool behind parallel_for / parallel_region / team_barrier
// (engine/threads.hpp). Internal to the engine: nothing else includes it.
//
// Spin budgets (measured on the 2-core VM, docs/diffusion.md "Session 5"):
// 200 us of idle spin let workers fall asleep between a kernel benchmark's
// calls and cost the attention VJP 1.5x (wake-up latency and placement);
// 5 ms idle / 20 ms inside a region (the caller at a join) matched libgomp,
// whose own default spin is of the same order.
//
// Why hand-written rather than libgomp: a U-Net pass at the small config
// opens ~250 parallel regions (a guided step ~500) of a few microseconds
// each. On this 2-core VM with KPTI, libgomp pays 3.2-4.9 us per region (a
// fork, a futex_wake syscall per fork, its barriers); this pool pays a
// store and a spin when its workers are awake (numbers in docs/diffusion.md
// "Session 5").
//
// Ownership and lifetime: one process-wide pool, constructed on the first
// parallel region (never at static-initialisation time: a static library
// embedded in a controller starts no thread until it is used), destroyed at
// exit (its workers are told to stop and joined). It holds num_threads() - 1
// workers; set_num_threads resizes it at the next region. Workers spin for
// kSpinNs after their last job (a fork/join without a syscall) and then
// sleep on a futex, so an idle engine burns no core after that.
//
// One region at a time: regions from two application threads are
// serialised by a mutex (each runs with the full team); a region opened
// inside a region (any rank) is a team of one run inline by the caller.
//
// fork(): the child of a fork() has none of the parent's workers; a
// pthread_atfork handler forgets them, and the child's first region starts
// new ones. Forking while another thread of the parent is inside a region
// is not supported (POSIX: only async-signal-safe calls in such a child).
// Linux only (futex).
#pragma once

#include <atomic>
#include <cstdint>
#include <mutex>
#include <vector>

#include <pthread.h>

#include "engine/region_profile.hpp"
#include "engine/threads.hpp"

namespace grasprt::detail {

// One rank's body start and end (engine/region_profile.hpp), on its own
// cache line: each rank writes only its own.
struct alignas(64) RankTimes {
  int64_t begin = 0;
  int64_t end = 0;
};
bool region_profile_requested();
void region_profile_record(const void* site, int team, int64_t publish, int64_t caller_end,
                           const RankTimes* ranks, int64_t join_done);

class ThreadPool {
 public:
  // How long an idle worker (or a waiting rank) spins before it sleeps;
  // the second when the team has more threads than the CPUs it may use.
  static constexpr int64_t kSpinNs = 5'000'000;
  static constexpr int64_t kOversubscribedSpinNs = 2'000;
  // Inside a running region (the caller at the join, a rank at a barrier)
  // the team is busy, not idle: spin much longer, so an imbalance of a few
  // hundred microseconds does not cost a futex sleep plus a wake-up.
  static constexpr int64_t kInRegionSpinNs = 20'000'000;

  static ThreadPool& instance();

  // Runs body(ctx, rank, team) for rank 0..team-1, rank 0 on the calling
  // thread; returns when every rank has returned. The pool first resizes
  // to `workers` (num_threads() - 1); team = min(t, 1 + the workers this
  // process could start). t >= 2.
  void run(int t, int workers, RegionBody body, const void* ctx);

  // The size of the team the calling thread runs in (0 outside a region).
  static int current_team();

  // Waits until `team` ranks of the running region have arrived.
  void barrier(int team);

  // Joins the workers; the next region starts new ones (they inherit the
  // affinity of the thread that opens it: pin_to_cores uses this).
  void restart();

  // True when region profiling is on (fixed at construction).
  bool profiling() const { return profile_; }

  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

 private:
  ThreadPool() : profile_(region_profile_requested()) {}
  static void* worker_entry(void* arg);
  void worker_loop(int rank, uint32_t seen);
  void resize_locked(int workers);
  void stop_locked();
  static void forget_after_fork();

  std::mutex region_mutex_;  // one region at a time
  std::vector<pthread_t> workers_;
  bool atfork_registered_ = false;

  // The job: written by the caller before it publishes generation_.
  RegionBody body_ = nullptr;
  const void* ctx_ = nullptr;
  std::atomic<bool> stop_{false};
  int64_t spin_ns_ = kSpinNs;  // set when the workers start
  int64_t busy_spin_ns_ = kInRegionSpinNs;

  // (sequence << 8) | team: a new value starts a region; workers whose rank
  // is >= team skip it without reading the job.
  alignas(64) std::atomic<uint32_t> generation_{0};
  std::atomic<int> generation_sleepers_{0};
  // Ranks 1.. still running the current region.
  alignas(64) std::atomic<uint32_t> remaining_{0};
  std::atomic<int> remaining_sleepers_{0};
  // team_barrier: arrivals in this phase, and the phase counter.
  alignas(64) std::atomic<uint32_t> arrived_{0};
  alignas(64) std::atomic<uint32_t> phase_{0};
  std::atomic<int> phase_sleepers_{0};

  const bool profile_;
  RankTimes rank_times_[kProfiledRanks];
};

}  // namespace grasprt::detail

#include "engine/thread_pool.hpp"

#include <immintrin.h>
#include <linux/futex.h>
#include <sched.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <chrono>
#include <climits>
#include <new>

namespace grasprt::detail {

namespace {
thread_local int tls_team = 0;  // size of the team this thread runs in (0: none)

void futex_wait(std::atomic<uint32_t>* word, uint32_t expected) {
  syscall(SYS_futex, reinterpret_cast<uint32_t*>(word), FUTEX_WAIT_PRIVATE, expected, nullptr,
          nullptr, 0);
}

void futex_wake_all(std::atomic<uint32_t>* word) {
  syscall(SYS_futex, reinterpret_cast<uint32_t*>(word), FUTEX_WAKE_PRIVATE, INT_MAX, nullptr,
          nullptr, 0);
}

int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Waits until done(word's value) holds: spins with _mm_pause for kSpinNs,
// then sleeps on the futex. The waker stores the word (seq_cst) and then
// wakes only when `sleepers` is non-zero; the sleeper raises `sleepers`
// (seq_cst) before it re-reads the word, so one of the two always sees the
// other (no lost wake-up) and an awake team never makes a syscall.
template <typename Done>
uint32_t wait_until(std::atomic<uint32_t>& word, std::atomic<int>& sleepers, int64_t spin_ns,
                    Done done) {
  uint32_t v = word.load(std::memory_order_acquire);
  if (done(v)) return v;
  const int64_t start = now_ns();
  for (int i = 1;; ++i) {
    _mm_pause();
    v = word.load(std::memory_order_acquire);
    if (done(v)) return v;
    if ((i & 63) == 0 && now_ns() - start > spin_ns) break;
  }
  sleepers.fetch_add(1, std::memory_order_seq_cst);
  for (;;) {
    v = word.load(std::memory_order_seq_cst);
    if (done(v)) break;
    futex_wait(&word, v);
  }
  sleepers.fetch_sub(1, std::memory_order_relaxed);
  return v;
}

void wake_if_sleeping(std::atomic<uint32_t>& word, std::atomic<int>& sleepers) {
  if (sleepers.load(std::memory_order_seq_cst) > 0) futex_wake_all(&word);
}

struct WorkerStart {
  ThreadPool* pool;
  int rank;
  uint32_t seen;
};

}  // namespace

ThreadPool& ThreadPool::instance() {
  // Constructed on first use (no thread before the first region), destroyed
  // at exit after joining its workers.
  static ThreadPool pool;
  return pool;
}

ThreadPool::~ThreadPool() {
  // exit() inside a region (here or on another thread): leave the workers be, the
  // process is ending; otherwise stop and join them.
  if (tls_team > 0 || !region_mutex_.try_lock()) return;
  stop_locked();
  region_mutex_.unlock();
}

void ThreadPool::restart() {
  if (tls_team > 0) return;  // inside a region: the team is in use
  std::lock_guard<std::mutex> lock(region_mutex_);
  stop_locked();
}

void ThreadPool::forget_after_fork() {
  // In the child only the forking thread exists: drop the parent's worker
  // handles without joining them and reset the synchronisation state.
  ThreadPool& p = instance();
  new (&p.region_mutex_) std::mutex();
  p.workers_.clear();
  p.stop_.store(false);
  p.generation_sleepers_.store(0);
  p.remaining_.store(0);
  p.remaining_sleepers_.store(0);
  p.arrived_.store(0);
  p.phase_sleepers_.store(0);
}

void ThreadPool::stop_locked() {
  if (workers_.empty()) return;
  stop_.store(true, std::memory_order_relaxed);
  const uint32_t g = generation_.load(std::memory_order_relaxed);
  generation_.store(((g >> 8) + 1) << 8, std::memory_order_seq_cst);  // team 0
  futex_wake_all(&generation_);
  for (pthread_t w : workers_) pthread_join(w, nullptr);
  workers_.clear();
  stop_.store(false, std::memory_order_relaxed);
}

void ThreadPool::resize_locked(int workers) {
  if (static_cast<int>(workers_.size()) == workers) return;
  stop_locked();
  if (!atfork_registered_) {
    pthread_atfork(nullptr, nullptr, &ThreadPool::forget_after_fork);
    atfork_registered_ = true;
  }
  // More threads than CPUs: a spinning thread would hold the CPU that the
  // thread it waits for needs, so wait on the futex almost at once.
  cpu_set_t cpus;
  CPU_ZERO(&cpus);
  const int ncpu = sched_getaffinity(0, sizeof(cpus), &cpus) == 0 ? CPU_COUNT(&cpus) : workers + 1;
  spin_ns_ = workers + 1 <= ncpu ? kSpinNs : kOversubscribedSpinNs;
  busy_spin_ns_ = workers + 1 <= ncpu ? kInRegionSpinNs : kOversubscribedSpinNs;
  const uint32_t seen = generation_.load(std::memory_order_relaxed);
  for (int i = 0; i < workers; ++i) {
    auto* start = new WorkerStart{this, i + 1, seen};
    pthread_t t;
    if (pthread_create(&t, nullptr, &ThreadPool::worker_entry, start) != 0) {
      delete start;  // fewer workers: regions get a smaller team
      break;
    }
    workers_.push_back(t);
  }
}

void* ThreadPool::worker_entry(void* arg) {
  const WorkerStart start = *static_cast<WorkerStart*>(arg);
  delete static_cast<WorkerStart*>(arg);
  start.pool->worker_loop(start.rank, start.seen);
  return nullptr;
}

void ThreadPool::worker_loop(int rank, uint32_t seen) {
  for (;;) {
    const uint32_t g = wait_until(generation_, generation_sleepers_, spin_ns_,
                                  [seen](uint32_t v) { return v != seen; });
    seen = g;
    if (stop_.load(std::memory_order_relaxed)) return;
    const int team = static_cast<int>(g & 0xff);
    if (rank >= team) continue;
    tls_team = team;
    if (profile_ && rank < kProfiledRanks) {
      rank_times_[rank].begin = now_ns();
      body_(ctx_, rank, team);
      rank_times_[rank].end = now_ns();
    } else {
      body_(ctx_, rank, team);
    }
    tls_team = 0;
    if (remaining_.fetch_sub(1, std::memory_order_seq_cst) == 1)
      wake_if_sleeping(remaining_, remaining_sleepers_);
  }
}

int ThreadPool::current_team() {
  return tls_team;
}

void ThreadPool::run(int t, int workers, RegionBody body, const void* ctx) {
  std::lock_guard<std::mutex> lock(region_mutex_);
  resize_locked(workers < t - 1 ? t - 1 : workers);
  int team = 1 + static_cast<int>(workers_.size());
  if (team > t) team = t;
  if (team > 255) team = 255;
  body_ = body;
  ctx_ = ctx;
  const int64_t publish = profile_ ? now_ns() : 0;
  remaining_.store(static_cast<uint32_t>(team - 1), std::memory_order_relaxed);
  arrived_.store(0, std::memory_order_relaxed);
  const uint32_t g = generation_.load(std::memory_order_relaxed);
  generation_.store((((g >> 8) + 1) << 8) | static_cast<uint32_t>(team), std::memory_order_seq_cst);
  wake_if_sleeping(generation_, generation_sleepers_);
  tls_team = team;
  if (profile_) rank_times_[0].begin = now_ns();
  body(ctx, 0, team);
  if (profile_) rank_times_[0].end = now_ns();
  tls_team = 0;
  wait_until(remaining_, remaining_sleepers_, busy_spin_ns_, [](uint32_t v) { return v == 0; });
  if (profile_)
    region_profile_record(reinterpret_cast<const void*>(reinterpret_cast<uintptr_t>(body)), team,
                          publish, rank_times_[0].end, rank_times_, now_ns());
}

void ThreadPool::barrier(int team) {
  const uint32_t phase = phase_.load(std::memory_order_acquire);
  if (arrived_.fetch_add(1, std::memory_order_acq_rel) + 1 == static_cast<uint32_t>(team)) {
    arrived_.store(0, std::memory_order_relaxed);
    phase_.store(phase + 1, std::memory_order_seq_cst);
    wake_if_sleeping(phase_, phase_sleepers_);
    return;
  }
  wait_until(phase_, phase_sleepers_, busy_spin_ns_, [phase](uint32_t v) { return v != phase; });
}

}  // namespace grasprt::detail

#include "engine/threads.hpp"

#include <omp.h>
#include <sched.h>

#include <atomic>

#include "engine/thread_pool.hpp"

namespace grasprt {

namespace {
// The engine's thread count (0: not read yet).
std::atomic<int> g_threads{0};
}  // namespace

void set_num_threads(int n) {
  if (n < 1) n = 1;
  g_threads.store(n, std::memory_order_relaxed);
  // What is left on OpenMP (Eigen, the bench's machine-ceiling probe)
  // follows the same count.
  omp_set_num_threads(n);
}

int num_threads() {
  int n = g_threads.load(std::memory_order_relaxed);
  if (n > 0) return n;
  n = omp_get_max_threads();
  if (n < 1) n = 1;
  int expected = 0;
  g_threads.compare_exchange_strong(expected, n, std::memory_order_relaxed);
  return g_threads.load(std::memory_order_relaxed);
}

namespace detail {
bool in_region() {
  return ThreadPool::current_team() > 0;
}
void run_team(int t, RegionBody body, const void* ctx) {
  ThreadPool::instance().run(t, num_threads() - 1, body, ctx);
}
}  // namespace detail

void team_barrier() {
  const int team = detail::ThreadPool::current_team();
  if (team > 1) detail::ThreadPool::instance().barrier(team);
}

bool pin_to_cores(int cores) {
  cpu_set_t have;
  CPU_ZERO(&have);
  if (sched_getaffinity(0, sizeof(have), &have) != 0) return false;
  cpu_set_t want;
  CPU_ZERO(&want);
  int picked = 0;
  for (int c = 0; c < CPU_SETSIZE && picked < cores; ++c) {
    if (CPU_ISSET(c, &have)) {
      CPU_SET(c, &want);
      ++picked;
    }
  }
  if (picked != cores || sched_setaffinity(0, sizeof(want), &want) != 0) return false;
  detail::ThreadPool::instance().restart();
  return true;
}

}  // namespace grasprt

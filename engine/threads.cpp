#include "engine/threads.hpp"

#include <omp.h>
#include <sched.h>

namespace grasprt {

void set_num_threads(int n) {
  omp_set_num_threads(n < 1 ? 1 : n);
}

int num_threads() {
  return omp_get_max_threads();
}

namespace detail {
int team_rank() {
  return omp_get_thread_num();
}
int team_size() {
  return omp_get_num_threads();
}
}  // namespace detail

void team_barrier() {
#pragma omp barrier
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
  return picked == cores && sched_setaffinity(0, sizeof(want), &want) == 0;
}

}  // namespace grasprt

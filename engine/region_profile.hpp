// Per-region timing of the worker pool (engine/thread_pool.hpp), for finding
// which parallel regions of a pass are imbalanced or too small to split.
// A debugging and benchmarking aid: off unless the environment variable
// GRASPRT_REGION_PROFILE is set (to anything) when the pool is created; off,
// a region pays one predictable branch per rank (no clock read, no store).
//
// On, each region (one parallel_for / parallel_region call) is keyed by its
// call site (the address of the pool body that parallel_for instantiates per
// caller lambda, so one row per call site in the source) and accumulates,
// in nanoseconds of steady_clock:
//   total    publish -> join done (what the caller's pass pays),
//   busy[r]  time rank r spent in the body (r < kProfiledRanks),
//   join     the caller's wait at the join after its own share,
//   serial   the caller's time between the previous region's join and this
//            region's publish (serial work: tape bookkeeping, the loss, ...).
// Only the thread that opens regions writes the table (under the pool's
// region lock); workers write their own rank's two timestamps, which the
// caller reads after the join.
#pragma once

#include <cstdint>
#include <cstdio>

namespace grasprt {

inline constexpr int kProfiledRanks = 4;

struct RegionSiteStats {
  const void* site = nullptr;  // the region body's code address
  int64_t count = 0;
  int team = 0;  // team size of the last call
  int64_t total_ns = 0;
  int64_t busy_ns[kProfiledRanks] = {};
  int64_t join_ns = 0;
  int64_t serial_ns = 0;
};

// True when GRASPRT_REGION_PROFILE was set at the pool's creation.
bool region_profile_enabled();

// Clears the table (call after warm-up).
void region_profile_reset();

// Copies up to `cap` sites (in first-seen order) into `out`; returns how
// many there are. Empty when the profile is off.
int region_profile_sites(RegionSiteStats* out, int cap);

// Writes one line per site, sorted by total wait (join + the workers' idle
// time inside the region), each divided by `iterations` (the passes run since
// the reset), with the site's symbol and its offset in the binary (for
// `addr2line -f -C -e BINARY OFFSET` when the binary has no dynamic symbols).
void region_profile_write(std::FILE* f, int64_t iterations, const char* label);

}  // namespace grasprt

#include "engine/region_profile.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <cstdlib>

#include "engine/thread_pool.hpp"

namespace grasprt {

namespace {

// Fixed capacity: a U-Net pass has a few dozen distinct call sites; no
// allocation while recording.
constexpr int kMaxSites = 512;

struct Table {
  RegionSiteStats sites[kMaxSites];
  int used = 0;
  int64_t last_join_done = 0;  // 0: no region since the reset
};

Table& table() {
  static Table t;
  return t;
}

RegionSiteStats* find_or_add(Table& t, const void* site) {
  for (int i = 0; i < t.used; ++i)
    if (t.sites[i].site == site) return &t.sites[i];
  if (t.used == kMaxSites) return nullptr;
  RegionSiteStats* s = &t.sites[t.used++];
  *s = RegionSiteStats{};
  s->site = site;
  return s;
}

int64_t idle_ns(const RegionSiteStats& s) {
  int64_t w = s.join_ns;
  const int ranks = std::min(s.team, kProfiledRanks);
  for (int r = 1; r < ranks; ++r) w += s.total_ns - s.busy_ns[r];
  return w;
}

}  // namespace

namespace detail {

bool region_profile_requested() {
  return std::getenv("GRASPRT_REGION_PROFILE") != nullptr;
}

void region_profile_record(const void* site, int team, int64_t publish, int64_t caller_end,
                           const RankTimes* ranks, int64_t join_done) {
  Table& t = table();
  RegionSiteStats* s = find_or_add(t, site);
  if (s == nullptr) return;
  ++s->count;
  s->team = team;
  s->total_ns += join_done - publish;
  const int n = std::min(team, kProfiledRanks);
  for (int r = 0; r < n; ++r) s->busy_ns[r] += ranks[r].end - ranks[r].begin;
  s->join_ns += join_done - caller_end;
  if (t.last_join_done > 0) s->serial_ns += publish - t.last_join_done;
  t.last_join_done = join_done;
}

}  // namespace detail

bool region_profile_enabled() {
  return detail::ThreadPool::instance().profiling();
}

void region_profile_reset() {
  Table& t = table();
  t.used = 0;
  t.last_join_done = 0;
}

int region_profile_sites(RegionSiteStats* out, int cap) {
  const Table& t = table();
  for (int i = 0; i < t.used && i < cap; ++i) out[i] = t.sites[i];
  return t.used;
}

void region_profile_write(std::FILE* f, int64_t iterations, const char* label) {
  if (iterations < 1) iterations = 1;
  static RegionSiteStats sorted[kMaxSites];
  const int n = region_profile_sites(sorted, kMaxSites);
  std::sort(sorted, sorted + n, [](const RegionSiteStats& a, const RegionSiteStats& b) {
    return idle_ns(a) > idle_ns(b);
  });
  const double k = 1e-3 / static_cast<double>(iterations);  // ns -> us per pass
  int64_t regions = 0, total = 0, idle = 0, serial = 0;
  for (int i = 0; i < n; ++i) {
    regions += sorted[i].count;
    total += sorted[i].total_ns;
    idle += idle_ns(sorted[i]);
    serial += sorted[i].serial_ns;
  }
  std::fprintf(f,
               "# region profile: %s, %lld passes; per pass: %.1f regions, in regions %.1f us, "
               "idle (join + workers) %.1f us, serial between regions %.1f us\n",
               label, static_cast<long long>(iterations),
               static_cast<double>(regions) / static_cast<double>(iterations), total * k, idle * k,
               serial * k);
  std::fprintf(f,
               "# calls/pass team total_us busy0_us busy1_us join_us idle_us serial_us "
               "mean_region_us offset symbol\n");
  for (int i = 0; i < n; ++i) {
    const RegionSiteStats& s = sorted[i];
    Dl_info info{};
    const bool have = dladdr(s.site, &info) != 0;
    const auto offset =
        have ? reinterpret_cast<uintptr_t>(s.site) - reinterpret_cast<uintptr_t>(info.dli_fbase)
             : reinterpret_cast<uintptr_t>(s.site);
    std::fprintf(f, "%.2f %d %.1f %.1f %.1f %.1f %.1f %.1f %.2f 0x%llx %s\n",
                 static_cast<double>(s.count) / static_cast<double>(iterations), s.team,
                 s.total_ns * k, s.busy_ns[0] * k, s.busy_ns[1] * k, s.join_ns * k, idle_ns(s) * k,
                 s.serial_ns * k,
                 1e-3 * static_cast<double>(s.total_ns) / static_cast<double>(s.count),
                 static_cast<unsigned long long>(offset),
                 have && info.dli_sname != nullptr ? info.dli_sname : "?");
  }
}

}  // namespace grasprt

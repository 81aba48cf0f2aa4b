// The pool's per-region profile (engine/region_profile.hpp): off by default
// (regions record nothing), and on (GRASPRT_REGION_PROFILE in a child run of
// this binary, since the switch is read when the pool is created) one row per
// call site with busy times, join waits and serial gaps that match what the
// test makes each rank do.
#include <gtest/gtest.h>

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "engine/region_profile.hpp"
#include "engine/threads.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt {
namespace {

void spin_for_us(int us) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::microseconds(us);
  while (std::chrono::steady_clock::now() < end) {
  }
}

// Rank 0 works 3 ms, rank 1 1 ms: the worker idles ~2 ms per call.
void caller_heavy_region() {
  parallel_region(2, [](int rank, int) { spin_for_us(rank == 0 ? 3000 : 1000); });
}
// Rank 0 works 1 ms, rank 1 3 ms: the caller waits ~2 ms at the join.
void worker_heavy_region() {
  parallel_region(2, [](int rank, int) { spin_for_us(rank == 0 ? 1000 : 3000); });
}

TEST(RegionProfile, OffRecordsNothing) {
  if (std::getenv("GRASPRT_REGION_PROFILE") != nullptr) GTEST_SKIP() << "the child run";
  set_num_threads(2);
  caller_heavy_region();
  ASSERT_FALSE(region_profile_enabled());
  region_profile_reset();
  for (int i = 0; i < 10; ++i) caller_heavy_region();
  RegionSiteStats s[4];
  EXPECT_EQ(region_profile_sites(s, 4), 0);
}

// Runs this binary again with the profile on, filtered to RecordsPerSite.
TEST(RegionProfile, OnInAChildRun) {
  if (std::getenv("GRASPRT_REGION_PROFILE") != nullptr) GTEST_SKIP() << "the child run";
  char self[4096];
  const ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
  ASSERT_GT(n, 0);
  self[n] = '\0';
  std::string out;
  const int rc = testing::run_command(std::string("GRASPRT_REGION_PROFILE=1 '") + self +
                                          "' --gtest_filter=RegionProfile.RecordsPerSite 2>&1",
                                      &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("[  PASSED  ] 1 test"), std::string::npos) << out;
}

// Only meaningful with the profile on: run by OnInAChildRun, skipped in a
// plain run.
TEST(RegionProfile, RecordsPerSite) {
  if (std::getenv("GRASPRT_REGION_PROFILE") == nullptr) GTEST_SKIP() << "needs the child run";
  set_num_threads(2);
  if (!pin_to_cores(2)) GTEST_SKIP() << "needs 2 CPUs";
  caller_heavy_region();  // warm: workers started
  ASSERT_TRUE(region_profile_enabled());
  region_profile_reset();
  constexpr int kCalls = 5;
  for (int i = 0; i < kCalls; ++i) {
    caller_heavy_region();
    spin_for_us(500);  // serial work on the caller between regions
    worker_heavy_region();
  }
  RegionSiteStats s[8];
  ASSERT_EQ(region_profile_sites(s, 8), 2);
  const RegionSiteStats& a = s[0];  // first seen: caller_heavy_region
  const RegionSiteStats& b = s[1];
  EXPECT_EQ(a.count, kCalls);
  EXPECT_EQ(b.count, kCalls);
  EXPECT_EQ(a.team, 2);
  EXPECT_NE(a.site, b.site);
  const double ms = 1e6 * kCalls;  // ns of 1 ms per call, summed
  // Lower bounds only (spin_for_us runs at least that long; a loaded machine
  // only stretches the times), plus the identities the timestamps imply.
  EXPECT_GE(a.busy_ns[0], 3 * ms);
  EXPECT_GE(a.busy_ns[1], 1 * ms);
  EXPECT_GE(b.busy_ns[0], 1 * ms);
  EXPECT_GE(b.busy_ns[1], 3 * ms);
  for (const RegionSiteStats* r : {&a, &b}) {
    EXPECT_GE(r->total_ns, r->busy_ns[0]);
    EXPECT_GE(r->total_ns, r->busy_ns[1]);
    EXPECT_GE(r->join_ns, 0);
    EXPECT_LE(r->join_ns, r->total_ns - r->busy_ns[0]);
  }
  // The caller finishes its 1 ms and waits for the worker's 3 ms (the
  // worker cannot start before the region is published).
  EXPECT_GE(b.join_ns, b.busy_ns[1] - b.busy_ns[0] - 0.1 * ms);
  EXPECT_GE(b.serial_ns, 0.5 * ms);  // the spin between the two regions
  // The report names both sites.
  char* buf = nullptr;
  size_t len = 0;
  FILE* f = open_memstream(&buf, &len);
  region_profile_write(f, kCalls, "test");
  std::fclose(f);
  const std::string text(buf, len);
  std::free(buf);
  EXPECT_NE(text.find("5 passes"), std::string::npos) << text;
  EXPECT_NE(text.find("2.0 regions"), std::string::npos) << text;
}

}  // namespace
}  // namespace grasprt

// parallel_for's split: the same static chunks whether the call gets a full
// team, runs nested inside another region (a team of one) or inline below
// its grain, so per-chunk results never depend on timing.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <mutex>
#include <utility>
#include <vector>

#include "engine/threads.hpp"

namespace grasprt {
namespace {

using Chunks = std::vector<std::pair<int64_t, int64_t>>;

Chunks chunks_of(int64_t total, int64_t grain) {
  Chunks seen;
  std::mutex m;
  parallel_for(
      total,
      [&](int64_t b, int64_t e) {
        std::lock_guard<std::mutex> lock(m);
        seen.emplace_back(b, e);
      },
      grain);
  std::sort(seen.begin(), seen.end());
  return seen;
}

Chunks expected(int64_t total, int t) {
  Chunks c;
  for (int i = 0; i < t; ++i) {
    const Range r = static_chunk(total, i, t);
    if (r.begin < r.end) c.emplace_back(r.begin, r.end);
  }
  return c;
}

TEST(Threads, ChunksAreStaticAtBothSidesOfTheGrain) {
  set_num_threads(2);
  // grain 500: 999 items -> one thread (inline), 1000 -> two
  EXPECT_EQ(chunks_of(999, 500), expected(999, 1));
  EXPECT_EQ(chunks_of(1000, 500), expected(1000, 2));
  EXPECT_EQ(chunks_of(1001, 1), expected(1001, 2));
  set_num_threads(3);
  EXPECT_EQ(chunks_of(1001, 1), expected(1001, 3));
  EXPECT_EQ(chunks_of(1001, 400), expected(1001, 2));
  set_num_threads(2);
}

TEST(Threads, NestedCallRunsTheSameChunksInOrder) {
  set_num_threads(2);
  std::vector<Chunks> inner(2);
  parallel_for(2, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) inner[static_cast<size_t>(i)] = chunks_of(1001, 1);
  });
  // the inner team has one thread: it runs both chunks of a 2-thread split
  for (const Chunks& c : inner) EXPECT_EQ(c, expected(1001, 2));
}

// A reduction whose partial sums depend on the split: bit-identical from
// run to run for a fixed thread count, and equal to the same chunks summed
// on one thread.
TEST(Threads, PerChunkReductionIsBitIdentical) {
  set_num_threads(2);
  std::vector<float> x(100003);
  for (size_t i = 0; i < x.size(); ++i) x[i] = 1.0f / static_cast<float>(i + 1);
  auto reduce = [&] {
    float part[2] = {0, 0};
    parallel_for(static_cast<int64_t>(x.size()), [&](int64_t b, int64_t e) {
      const int c = b == 0 ? 0 : 1;
      for (int64_t i = b; i < e; ++i) part[c] += x[static_cast<size_t>(i)];
    });
    return part[0] + part[1];
  };
  float serial[2] = {0, 0};
  for (int c = 0; c < 2; ++c) {
    const Range r = static_chunk(static_cast<int64_t>(x.size()), c, 2);
    for (int64_t i = r.begin; i < r.end; ++i) serial[c] += x[static_cast<size_t>(i)];
  }
  const float want = serial[0] + serial[1];
  for (int run = 0; run < 20; ++run) {
    const float got = reduce();
    ASSERT_EQ(std::memcmp(&got, &want, sizeof got), 0) << "run " << run;
  }
}

// parallel_region: every rank sees the others' first-phase writes after
// team_barrier(), and a nested region is a team of one run inline.
TEST(Threads, RegionBarrierOrdersThePhases) {
  set_num_threads(2);
  for (int run = 0; run < 200; ++run) {
    int written[2] = {-1, -1}, seen[2] = {-1, -1}, teams[2] = {0, 0};
    parallel_region(2, [&](int rank, int team) {
      teams[rank] = team;
      written[rank] = run + rank;
      team_barrier();
      seen[rank] = written[(rank + 1) % team];
    });
    ASSERT_EQ(teams[0], 2);
    ASSERT_EQ(seen[0], run + 1) << "run " << run;
    ASSERT_EQ(seen[1], run) << "run " << run;
  }
  int inner_team = 0;
  parallel_region(2, [&](int rank, int) {
    if (rank == 0) parallel_region(2, [&](int, int team) { inner_team = team; });
  });
  EXPECT_EQ(inner_team, 1);
}

}  // namespace
}  // namespace grasprt

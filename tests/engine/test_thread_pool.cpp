// The worker pool behind parallel_for / parallel_region (engine/thread_pool):
// the same static chunks as the inline path (bit-identical results), resizing
// through set_num_threads, no lost wake-up over many tiny regions, a clean
// restart with idle (sleeping) workers, and serialised regions from two
// application threads.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <future>
#include <thread>
#include <vector>

#include "engine/thread_pool.hpp"
#include "engine/threads.hpp"

namespace grasprt {
namespace {

// A sum whose float rounding depends on where the chunks split.
float chunked_sum(const std::vector<float>& x, int threads) {
  std::vector<float> part(static_cast<size_t>(threads), 0.0f);
  parallel_for(static_cast<int64_t>(x.size()), [&](int64_t b, int64_t e) {
    int c = 0;
    while (static_chunk(static_cast<int64_t>(x.size()), c, threads).begin != b) ++c;
    for (int64_t i = b; i < e; ++i) part[static_cast<size_t>(c)] += x[static_cast<size_t>(i)];
  });
  float s = 0;
  for (float p : part) s += p;
  return s;
}

TEST(ThreadPool, ChunksMatchTheInlineSplitBitForBit) {
  std::vector<float> x(77777);
  for (size_t i = 0; i < x.size(); ++i) x[i] = 1.0f / static_cast<float>(i % 997 + 1);
  for (int threads : {2, 3}) {
    set_num_threads(threads);
    // The same chunks summed on this thread alone, in chunk order.
    std::vector<float> part(static_cast<size_t>(threads), 0.0f);
    for (int c = 0; c < threads; ++c) {
      const Range r = static_chunk(static_cast<int64_t>(x.size()), c, threads);
      for (int64_t i = r.begin; i < r.end; ++i)
        part[static_cast<size_t>(c)] += x[static_cast<size_t>(i)];
    }
    float want = 0;
    for (float p : part) want += p;
    for (int run = 0; run < 50; ++run) {
      const float got = chunked_sum(x, threads);
      ASSERT_EQ(std::memcmp(&got, &want, sizeof got), 0) << threads << " threads, run " << run;
    }
  }
  set_num_threads(2);
}

// Fewer items than threads: one chunk per item (the same single items as the
// t-way split, so the same bits), never an empty chunk holding a rank idle;
// one item runs inline on the caller (no region).
TEST(ThreadPool, FewerItemsThanThreadsGetOneChunkEach) {
  set_num_threads(2);
  std::thread::id ran_on;
  int calls = 0;
  parallel_for(1, [&](int64_t b, int64_t e) {
    EXPECT_EQ(b, 0);
    EXPECT_EQ(e, 1);
    EXPECT_FALSE(detail::in_region());
    ran_on = std::this_thread::get_id();
    ++calls;
  });
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(ran_on, std::this_thread::get_id());
  set_num_threads(4);
  std::atomic<int> hits[3] = {0, 0, 0};
  std::atomic<int> team{0};
  std::thread::id item0;
  parallel_for(3, [&](int64_t b, int64_t e) {
    EXPECT_EQ(e, b + 1);
    hits[b].fetch_add(1);
    team.store(detail::ThreadPool::current_team());
    if (b == 0) item0 = std::this_thread::get_id();
  });
  for (auto& h : hits) EXPECT_EQ(h.load(), 1);
  EXPECT_EQ(team.load(), 3);                     // a team of 3, not 4 with one idle
  EXPECT_EQ(item0, std::this_thread::get_id());  // item 0 on rank 0, the caller
  set_num_threads(2);
}

TEST(ThreadPool, EachRankRunsOnItsOwnThreadAndResizes) {
  for (int threads : {3, 2, 4, 2}) {
    set_num_threads(threads);
    std::vector<std::thread::id> ids(static_cast<size_t>(threads));
    std::atomic<int> team_seen{0};
    parallel_region(threads, [&](int rank, int team) {
      ids[static_cast<size_t>(rank)] = std::this_thread::get_id();
      team_seen = team;
    });
    ASSERT_EQ(team_seen.load(), threads);
    EXPECT_EQ(ids[0], std::this_thread::get_id());  // rank 0 is the caller
    for (int a = 0; a < threads; ++a)
      for (int b = a + 1; b < threads; ++b) EXPECT_NE(ids[size_t(a)], ids[size_t(b)]);
    // A smaller team than the pool: the spare workers sit it out.
    int small_team = 0;
    parallel_region(2, [&](int rank, int team) {
      if (rank == 0) small_team = team;
    });
    EXPECT_EQ(small_team, 2);
  }
  set_num_threads(1);
  int team1 = 0;
  parallel_region(4, [&](int, int team) { team1 = team; });
  EXPECT_EQ(team1, 1);
  set_num_threads(2);
}

TEST(ThreadPool, NestedRegionsRunInlineOnTheirRank) {
  set_num_threads(2);
  std::thread::id inner_ids[2][2];
  int inner_team[2] = {0, 0};
  parallel_region(2, [&](int rank, int) {
    parallel_region(2, [&](int r, int team) {
      inner_team[rank] = team;
      inner_ids[rank][r] = std::this_thread::get_id();
    });
    // A nested parallel_for runs every chunk of the 2-thread split, in order.
    std::vector<int64_t> begins;
    parallel_for(1001, [&](int64_t b, int64_t) { begins.push_back(b); });
    EXPECT_EQ(begins, (std::vector<int64_t>{0, static_chunk(1001, 1, 2).begin}));
  });
  EXPECT_EQ(inner_team[0], 1);
  EXPECT_EQ(inner_team[1], 1);
  EXPECT_NE(inner_ids[0][0], inner_ids[1][0]);
}

// 10^5 empty regions and barriers in a loop: a lost wake-up would hang
// (the future's timeout fails the test instead).
TEST(ThreadPool, ManyTinyRegionsLoseNoWakeup) {
  set_num_threads(2);
  auto run = std::async(std::launch::async, [] {
    std::atomic<int64_t> count{0};
    for (int i = 0; i < 100000; ++i) {
      parallel_for(2, [&](int64_t b, int64_t e) { count += e - b; });
      if (i % 10 == 0) parallel_region(2, [&](int, int) { team_barrier(); });
      // Now and then let the workers fall asleep between regions.
      if (i % 20000 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return count.load();
  });
  ASSERT_EQ(run.wait_for(std::chrono::seconds(240)), std::future_status::ready)
      << "a region never finished: lost wake-up";
  EXPECT_EQ(run.get(), 200000);
}

TEST(ThreadPool, BarrierPhasesHoldOverManyRounds) {
  set_num_threads(3);
  std::vector<int> v(3, 0);
  std::atomic<int> wrong{0};
  parallel_region(3, [&](int rank, int team) {
    for (int round = 1; round <= 500; ++round) {
      v[static_cast<size_t>(rank)] = round;
      team_barrier();
      for (int r = 0; r < team; ++r)
        if (v[static_cast<size_t>(r)] != round) ++wrong;
      team_barrier();
    }
  });
  EXPECT_EQ(wrong.load(), 0);
  set_num_threads(2);
}

TEST(ThreadPool, RestartsWithSleepingWorkers) {
  set_num_threads(2);
  parallel_for(2, [](int64_t, int64_t) {});
  // Well past the spin budget: the worker is asleep on its futex.
  std::this_thread::sleep_for(std::chrono::nanoseconds(detail::ThreadPool::kSpinNs * 20));
  detail::ThreadPool::instance().restart();  // joins it
  int64_t n = 0;
  std::atomic<int> ranks{0};
  parallel_region(2, [&](int rank, int) {
    ranks += 1 << rank;
    if (rank == 0) n = 1;
  });
  EXPECT_EQ(ranks.load(), 3);
  EXPECT_EQ(n, 1);
}

TEST(ThreadPool, RegionsFromTwoApplicationThreadsAreSerialised) {
  set_num_threads(2);
  std::atomic<int> inside{0}, overlap{0};
  auto work = [&] {
    for (int i = 0; i < 2000; ++i)
      parallel_region(2, [&](int rank, int) {
        if (rank == 0 && inside.fetch_add(1) != 0) ++overlap;
        team_barrier();
        if (rank == 0) inside.fetch_sub(1);
      });
  };
  std::thread other(work);
  work();
  other.join();
  EXPECT_EQ(overlap.load(), 0);
}

}  // namespace
}  // namespace grasprt

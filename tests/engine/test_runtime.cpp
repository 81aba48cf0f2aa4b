#include <gtest/gtest.h>

#include <atomic>
#include <cstring>
#include <vector>

#include "engine/npy.hpp"
#include "engine/rng.hpp"
#include "engine/threads.hpp"
#include "engine/workspace.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt {
namespace {

TEST(Workspace, DisjointLifetimesShareBytes) {
  WorkspacePlanner p;
  const SlotId a = p.request(1000, 0, 1, "a");
  const SlotId b = p.request(1000, 2, 3, "b");  // reuses a's bytes
  const SlotId c = p.request(500, 1, 2, "c");   // overlaps both
  EXPECT_EQ(p.unshared_bytes(), 1024u + 1024u + 512u);
  EXPECT_EQ(p.planned_bytes(), 1024u + 512u);
  Workspace ws = p.build().value();
  EXPECT_EQ(ws.peak_bytes(), 1536u);
  EXPECT_EQ(ws.ptr(a), ws.ptr(b));
  EXPECT_NE(ws.ptr(a), ws.ptr(c));
  EXPECT_EQ(reinterpret_cast<uintptr_t>(ws.ptr(c)) % 64, 0u);
  EXPECT_TRUE(ws.tensor(a, {250}, DType::kF32).is_ok());
  EXPECT_EQ(ws.tensor(a, {251}, DType::kF32).status().code(), ErrorCode::kOutOfRange);
}

// Big blocks start on a 2-MiB boundary (huge pages can back them from the
// first byte), small ones are plain 64-byte aligned buffers; both are one
// engine allocation of at least the requested size, writable to the end.
TEST(Workspace, LargeBlockIsHugePageAlignedFromOneMiB) {
  for (const size_t bytes : {size_t{100}, LargeBlock::kLargeBlockMin - 64,
                             LargeBlock::kLargeBlockMin, size_t{5} << 20}) {
    const int64_t before = aligned_allocation_count();
    LargeBlock b = LargeBlock::allocate(bytes).value();
    EXPECT_EQ(aligned_allocation_count() - before, 1) << bytes;
    EXPECT_EQ(b.size(), bytes);
    const auto at = reinterpret_cast<uintptr_t>(b.data());
    EXPECT_EQ(at % (bytes >= LargeBlock::kLargeBlockMin ? LargeBlock::kHugePage : 64), 0u) << bytes;
    std::memset(b.data(), 0x5a, bytes);
    EXPECT_EQ(static_cast<unsigned char>(b.data()[bytes - 1]), 0x5au);
  }
  EXPECT_EQ(LargeBlock::allocate(0).value().size(), 0u);
  EXPECT_EQ(LargeBlock::allocate(~size_t{0} - 4096).status().code(), ErrorCode::kOutOfMemory);
}

TEST(Workspace, ScratchArenaExhausts) {
  ScratchArena arena(256);
  EXPECT_NE(arena.take(100), nullptr);
  EXPECT_NE(arena.take(100), nullptr);
  EXPECT_EQ(arena.take(100), nullptr);
  arena.reset();
  EXPECT_NE(arena.take(200), nullptr);
  EXPECT_EQ(arena.high_water(), 256u);
}

TEST(Threads, StaticChunksCoverRangeOnce) {
  for (int threads : {1, 2, 3}) {
    set_num_threads(threads);
    std::vector<std::atomic<int>> hits(1001);
    parallel_for(1001, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) hits[static_cast<size_t>(i)]++;
    });
    for (auto& h : hits) ASSERT_EQ(h.load(), 1);
  }
  set_num_threads(2);
}

TEST(Rng, PhiloxKnownAnswer) {
  // Random123's published known-answer test for philox4x32-10 with counter
  // and key all zero.
  Philox p(0, 0);
  const auto w = p.block(0);
  EXPECT_EQ(w[0], 0x6627e8d5u);
  EXPECT_EQ(w[1], 0xe169c58du);
  EXPECT_EQ(w[2], 0xbc57ac4cu);
  EXPECT_EQ(w[3], 0x9b00dbd8u);
}

TEST(Rng, NormalFillIsSeededAndStandard) {
  std::vector<float> a(200000), b(200000), c(200000);
  Philox(7).fill_normal(a.data(), a.size());
  Philox(7).fill_normal(b.data(), b.size());
  Philox(8).fill_normal(c.data(), c.size());
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * 4));
  EXPECT_NE(0, std::memcmp(a.data(), c.data(), a.size() * 4));
  double m = 0, v = 0;
  for (float x : a) m += x;
  m /= a.size();
  for (float x : a) v += (x - m) * (x - m);
  v /= a.size();
  EXPECT_NEAR(m, 0.0, 0.01);  // 3 sigma of the mean at n = 2e5 is 0.007
  EXPECT_NEAR(v, 1.0, 0.01);  // 3 sigma of the variance is 0.0095
}

TEST(Rng, BelowIsInRange) {
  Philox p(3);
  for (int i = 0; i < 1000; ++i) EXPECT_LT(p.below(7), 7u);
}

TEST(Npy, RoundTripThroughNumpy) {
  const std::string dir = testing::temp_dir();
  Tensor t = testing::random_tensor({2, 3, 4}, 9);
  ASSERT_TRUE(write_npy(dir + "/a.npy", t).is_ok());
  std::string out;
  const int rc = testing::run_command(
      std::string(GRASPRT_PYTHON) + " -c \"import numpy as n; a=n.load('" + dir +
          "/a.npy'); n.save('" + dir + "/b.npy', (a*2).astype(n.float64))\"",
      &out);
  ASSERT_EQ(rc, 0) << out;
  Tensor b = read_npy(dir + "/b.npy").value();
  ASSERT_EQ(b.dtype(), DType::kF64);
  ASSERT_EQ(b.shape(), t.shape());
  for (int64_t i = 0; i < t.numel(); ++i) EXPECT_EQ(b.data<double>()[i], 2.0 * t.data<float>()[i]);
}

TEST(Npy, RejectsTruncatedData) {
  const std::string dir = testing::temp_dir();
  Tensor t = testing::random_tensor({64}, 10);
  ASSERT_TRUE(write_npy(dir + "/a.npy", t).is_ok());
  ASSERT_EQ(0, testing::run_command("truncate -s 200 " + dir + "/a.npy"));
  auto r = read_npy(dir + "/a.npy");
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.status().code(), ErrorCode::kCorruptFile);
  EXPECT_NE(r.status().message().find("exceeds the file"), std::string::npos);
}

TEST(Npy, MissingFileIsIoError) {
  EXPECT_EQ(read_npy("/nonexistent/x.npy").status().code(), ErrorCode::kIo);
}

}  // namespace
}  // namespace grasprt

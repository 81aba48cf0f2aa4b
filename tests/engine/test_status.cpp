#include <gtest/gtest.h>

#include <cstring>

#include "engine/c_api_support.hpp"
#include "engine/grasprt.h"
#include "engine/status.hpp"
#include "engine/threads.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt {
namespace {

Result<int> half(int x) {
  if (x % 2) return make_error(ErrorCode::kInvalidArgument, "odd value " + std::to_string(x));
  return x / 2;
}

Result<int> quarter(int x) {
  GRASPRT_ASSIGN_OR_RETURN(int h, half(x));
  return half(h);
}

TEST(Status, ResultPropagatesTheFirstError) {
  EXPECT_EQ(quarter(8).value(), 2);
  const auto r = quarter(6);
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(r.status().to_string(), "invalid_argument: odd value 3");
}

TEST(Status, ContextIsPrepended) {
  Status s = make_error(ErrorCode::kCorruptFile, "bad magic");
  s.with_context("reading 'a.grw': ");
  EXPECT_EQ(s.message(), "reading 'a.grw': bad magic");
  Status ok;
  ok.with_context("ignored: ");
  EXPECT_TRUE(ok.is_ok());
  EXPECT_EQ(ok.message(), "");
}

TEST(CApi, ErrorsFillTheCallersStruct) {
  grasprt_error err{};
  EXPECT_EQ(grasprt_set_num_threads(0, &err), GRASPRT_INVALID_ARGUMENT);
  EXPECT_EQ(err.code, GRASPRT_INVALID_ARGUMENT);
  EXPECT_STREQ(err.message, "thread count must be >= 1, got 0");
  EXPECT_EQ(grasprt_set_num_threads(2, nullptr), GRASPRT_OK);
  EXPECT_STREQ(grasprt_version(), "0.1.0");
}

TEST(CApi, ExceptionsNeverEscape) {
  grasprt_error err{};
  const auto st = c_api_call(&err, []() -> Status { throw std::bad_alloc(); });
  EXPECT_EQ(st, GRASPRT_OUT_OF_MEMORY);
  const auto st2 = c_api_call(&err, []() -> Status { throw std::runtime_error("boom"); });
  EXPECT_EQ(st2, GRASPRT_INTERNAL);
  EXPECT_STREQ(err.message, "boom");
}

TEST(CApi, LongMessagesAreTruncatedSafely) {
  grasprt_error err{};
  to_c_status(make_error(ErrorCode::kIo, std::string(5000, 'x')), &err);
  EXPECT_EQ(std::strlen(err.message), sizeof(err.message) - 1);
}

TEST(Threads, ParallelReductionIsBitIdenticalPerThreadCount) {
  const Tensor t = testing::random_tensor({100003}, 11);
  auto sum_with = [&](int threads) {
    set_num_threads(threads);
    std::vector<float> partial(static_cast<size_t>(threads), 0.0f);
    parallel_for(t.numel(), [&](int64_t b, int64_t e) {
      // Chunk c of T starts at total*c/T: recover c from b for the slot.
      float s = 0;
      for (int64_t i = b; i < e; ++i) s += t.data<float>()[i];
      for (int c = 0; c < threads; ++c)
        if (static_chunk(t.numel(), c, threads).begin == b) partial[static_cast<size_t>(c)] = s;
    });
    float s = 0;
    for (float p : partial) s += p;
    return s;
  };
  for (int threads : {1, 2, 3}) {
    const float a = sum_with(threads), b = sum_with(threads);
    EXPECT_EQ(std::memcmp(&a, &b, 4), 0) << threads;
  }
  set_num_threads(2);
}

}  // namespace
}  // namespace grasprt

// VJP weights (docs/kernels.md "VJP weights"): with VjpWeights::kFromForward
// (kAuto above 1 MiB of weights) with_vjp adds no resident packed weights
// for the direct conv's stride-1 VJP, pointwise convs and linear, the result
// equals the resident pack's bit for bit, and the
// per-call re-pack paths they use instead are right in the regimes the
// harness cases do not reach (grouped dx blocks on many-tile planes).
#include <gtest/gtest.h>

#include <array>
#include <cstring>

#include "kernels/conv.hpp"
#include "kernels/linear.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/common/test_util.hpp"
#include "tests/kernels/conv_case_ops.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;
using kernels::VjpWeights;
using kernels::WeightPrecision;
constexpr VjpWeights kFromForward = VjpWeights::kFromForward;

template <class Op>
void expect_same_vjp(const Op& a, const Op& b, const Tensor& dy, const Shape& xs) {
  Tensor da = Tensor::empty(xs, DType::kF32).value(), db = Tensor::empty(xs, DType::kF32).value();
  ASSERT_TRUE(a.vjp_input(dy, da).is_ok());
  ASSERT_TRUE(b.vjp_input(dy, db).is_ok());
  EXPECT_EQ(std::memcmp(da.raw(), db.raw(), sizeof(float) * static_cast<size_t>(da.numel())), 0);
}

TEST(VjpWeights, DirectConvVjpKeepsNoSecondPack) {
  const Tensor w = case_input({40, 24, 3, 3}, 11, 0.2f), b = case_input({40}, 12);
  auto fwd = kernels::Conv::create(w, b, {1, 1}, KernelPath::kBest, false).value();
  auto vjp = kernels::Conv::create(w, b, {1, 1}, KernelPath::kBest, true, WeightPrecision::kF32,
                                   kFromForward)
                 .value();
  auto res = kernels::Conv::create(w, b, {1, 1}, KernelPath::kBest, true, WeightPrecision::kF32,
                                   VjpWeights::kResident)
                 .value();
  auto dflt = kernels::Conv::create(w, b, {1, 1}).value();  // 34 KiB: kAuto keeps it resident
  EXPECT_EQ(dflt.packed_bytes(), res.packed_bytes());
  EXPECT_GT(res.packed_bytes(), fwd.packed_bytes());
  const Tensor x = case_input({1, 24, 9, 10}, 21);
  expect_same_vjp(vjp, res, case_input(vjp.output_shape(x.shape()).value(), 22), x.shape());
  if (avx512()) {
    EXPECT_TRUE(vjp.vjp_uses_direct());
    EXPECT_EQ(vjp.packed_bytes(), fwd.packed_bytes());
    // One copy: the direct pack of 40 (5 blocks of 8) x 24 x 9 floats.
    EXPECT_EQ(fwd.packed_bytes(), sizeof(float) * 5 * 8 * 24 * 9);
  }
  auto b16 = kernels::Conv::create(w, b, {1, 1}, KernelPath::kBest, true, WeightPrecision::kBf16,
                                   kFromForward)
                 .value();
  auto b16f =
      kernels::Conv::create(w, b, {1, 1}, KernelPath::kBest, false, kernels::WeightPrecision::kBf16)
          .value();
  if (avx512()) {
    EXPECT_EQ(b16.packed_bytes(), b16f.packed_bytes());
  }
  if (b16f.uses_bf16() && b16f.uses_direct()) {
    // One bf16 copy: the direct pack of 5 blocks x 12 channel pairs x 9 taps
    // x 8 (no bf16 GEMM operand beside it since session 7).
    EXPECT_EQ(b16f.packed_bytes(), sizeof(uint32_t) * 5 * 12 * 9 * 8);
  }
}

// A pointwise conv's VJP gathers W^T from the forward's GEMM pack per call
// (threads split dx's channels): no second pack, the reference's result, and
// the same bits at 1 and 2 threads. Cin = 270: A panels straddle the pack's
// K block at 256; Cout = 270: the VJP's second K block starts at 256, inside
// a 12-channel panel of the pack.
class PointwiseVjp : public ::testing::TestWithParam<std::array<int64_t, 2>> {};
INSTANTIATE_TEST_SUITE_P(VjpWeights, PointwiseVjp,
                         ::testing::Values(std::array<int64_t, 2>{44, 270},
                                           std::array<int64_t, 2>{270, 270}));
TEST_P(PointwiseVjp, ConvVjpReadsTheForwardPack) {
  const int64_t cout = GetParam()[0], cin = GetParam()[1];
  const Tensor w = case_input({cout, cin, 1, 1}, 18, 0.1f), x = case_input({2, cin, 9, 13}, 19);
  auto fwd = kernels::Conv::create(w, Tensor(), {1, 0}, KernelPath::kBest, false).value();
  auto fast = kernels::Conv::create(w, Tensor(), {1, 0}, KernelPath::kBest, true,
                                    WeightPrecision::kF32, kFromForward)
                  .value();
  auto res = kernels::Conv::create(w, Tensor(), {1, 0}, KernelPath::kBest, true,
                                   WeightPrecision::kF32, VjpWeights::kResident)
                 .value();
  auto ref = kernels::Conv::create(w, Tensor(), {1, 0}, KernelPath::kReference).value();
  EXPECT_EQ(fast.packed_bytes(), fwd.packed_bytes());
  const Tensor dy = case_input(fast.output_shape(x.shape()).value(), 20);
  Tensor dr = Tensor::empty(x.shape(), DType::kF32).value();
  ASSERT_TRUE(ref.vjp_input(dy, dr).is_ok());
  expect_same_vjp(fast, res, dy, x.shape());
  EXPECT_LE(rel_l2(vjp_in_exact_arena_at_1_and_2_threads(fast, dy, x.shape()), dr), 1e-5);
}

TEST(VjpWeights, LinearVjpKeepsNoSecondPack) {
  const Tensor w = case_input({70, 300}, 13, 0.1f), b = case_input({70}, 14);
  auto fwd = kernels::Linear::create(w, b, KernelPath::kBest, false).value();
  auto vjp =
      kernels::Linear::create(w, b, KernelPath::kBest, true, WeightPrecision::kF32, kFromForward)
          .value();
  auto res = kernels::Linear::create(w, b, KernelPath::kBest, true).value();  // kAuto: 82 KiB
  EXPECT_EQ(vjp.packed_bytes(), fwd.packed_bytes());
  EXPECT_GT(res.packed_bytes(), fwd.packed_bytes());
  // Above kResidentVjpMaxBytes kAuto reads the forward's pack.
  const Tensor big = case_input({600, 480}, 23, 0.1f);  // 1.1 MiB
  EXPECT_EQ(
      kernels::Linear::create(big, Tensor()).value().packed_bytes(),
      kernels::Linear::create(big, Tensor(), KernelPath::kBest, false).value().packed_bytes());
  expect_same_vjp(vjp, res, case_input({37, 70}, 24), Shape{37, 300});
  EXPECT_GE(fwd.packed_bytes(), sizeof(float) * 70 * 300);
}

// Many tiles (34x36: 36 tiles per plane >= 32) and a reduction of 300
// channels: an 8-channel block of the flipped kernel is 9 x 300 x 8 floats
// (86 KiB), so the 20 dx channels run as groups of 2 blocks + 1 partial
// block, each re-packed per call; against the reference, bit-identical at 1
// and 2 threads, and an exactly sized arena suffices.
TEST(VjpWeights, GroupedFlippedRepackMatchesReference) {
  const Tensor w = case_input({300, 20, 3, 3}, 15, 0.05f);
  const Tensor x = case_input({2, 20, 34, 36}, 16);
  auto fast = kernels::Conv::create(w, Tensor(), {1, 1}, KernelPath::kBest, true,
                                    WeightPrecision::kF32, kFromForward)
                  .value();
  auto ref = kernels::Conv::create(w, Tensor(), {1, 1}, KernelPath::kReference).value();
  const Shape os = fast.output_shape(x.shape()).value();
  const Tensor dy = case_input(os, 17);
  Tensor dr = Tensor::empty(x.shape(), DType::kF32).value();
  ASSERT_TRUE(ref.vjp_input(dy, dr).is_ok());
  EXPECT_LE(rel_l2(vjp_in_exact_arena_at_1_and_2_threads(fast, dy, x.shape()), dr), 1e-5);
}

// Lane rows (8 x 8 output) over chunked weights (few-tile per-thread slabs,
// 136 dx channels, 120 dy channels = 64 + 56): the per-call flipped slab
// gives the resident pack's bits and the reference's values, at 1 and 2
// threads, in an exactly sized arena.
TEST(VjpWeights, LaneRowsFromForwardMatchResident) {
  const Tensor w = case_input({120, 136, 3, 3}, 23, 0.05f);
  const Tensor x = case_input({1, 136, 8, 8}, 24);
  auto fast = kernels::Conv::create(w, Tensor(), {1, 1}, KernelPath::kBest, true,
                                    WeightPrecision::kF32, kFromForward)
                  .value();
  auto res = kernels::Conv::create(w, Tensor(), {1, 1}, KernelPath::kBest, true,
                                   WeightPrecision::kF32, VjpWeights::kResident)
                 .value();
  auto ref = kernels::Conv::create(w, Tensor(), {1, 1}, KernelPath::kReference).value();
  const Tensor dy = case_input(fast.output_shape(x.shape()).value(), 25);
  expect_same_vjp(fast, res, dy, x.shape());
  Tensor dr = Tensor::empty(x.shape(), DType::kF32).value();
  ASSERT_TRUE(ref.vjp_input(dy, dr).is_ok());
  EXPECT_LE(rel_l2(vjp_in_exact_arena_at_1_and_2_threads(fast, dy, x.shape()), dr), 1e-5);
}

}  // namespace
}  // namespace grasprt::testing

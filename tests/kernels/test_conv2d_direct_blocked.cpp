// Harness cases for the blocked schedule of the direct kernel on 2-D convs
// (session 5, docs/kernels-conv2d.md): weights in input-channel chunks of 64
// ([Cout/8][Cin/64][taps][64][8], the last chunk shorter), a tile running
// every tap over one chunk before the next; weights above half of L2 run as
// bands of tiles (each output-channel block streamed once per band), and
// their stride-1 VJP re-packs the flipped weights into one shared slab per
// group of blocks and runs the same band schedule. Shapes: Cin and Cout not
// multiples of 64 (136 = 64 + 64 + 8 channels, 68 bf16 pairs = 64 + 4),
// weights above 512 KB (band schedule), a plane whose last band is partial
// (256 channels at 26 x 40: bands of 15 + 12 tiles), stride 2, lane rows
// (8 x 8, 7 x 5: taps outer over the chunked weights), bf16. Plus
// bit-identity across thread counts on the band path.
#include <gtest/gtest.h>

#include "kernels/conv.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/kernels/conv_case_ops.hpp"

namespace grasprt::testing {
namespace {

const std::vector<Conv2dCase>& table() {
  static const std::vector<Conv2dCase> t = {
      {1, 256, 64, 26, 40, 3, 1, 1,
       true},  // band schedule: bands of 15 + 12 tiles; VJP shared slab
      {1, 130, 126, 21, 25, 3, 2, 1, true},  // stride 2 on the band schedule (VJP col2im)
      {1, 136, 120, 8, 8, 3, 1, 1, true},    // lane rows, 2 rows per vector, chunks 64+64+8
      {1, 72, 20, 7, 5, 3, 1, 1, false},     // lane rows 3 rows per vector, chunks 64 + 8
      {2, 80, 12, 6, 19, 3, 1, 1, true},     // small weights (one-tile items), chunks 64 + 16
      {1, 136, 24, 9, 12, 3, 1, 0, false},   // bf16: 68 pairs = 64 + 4; VJP padding 2
      // Session 6: lane rows over chunked weights (the 2-D pack now split by
      // channel across threads): stride 2 (15 x 15 -> 8 x 8) with
      // 144 = 64 + 64 + 16, and a 1 x 1 output (16 rows per vector) with
      // 65 = 64 + 1 channels.
      {1, 144, 24, 15, 15, 3, 2, 1, true},
      {1, 65, 9, 1, 1, 3, 1, 1, true},
  };
  return t;
}

GRASPRT_OP_CASES(conv2d_blocked_cases) {
  return conv2d_cases(table(), 9900, false, "blocked2d");
}

GRASPRT_OP_CASES(conv2d_blocked_bf16_cases) {
  // Session 7: bf16 lane rows over chunked pairs (68 = 64 + 4; stride 2,
  // 72 = 64 + 8).
  return conv2d_cases({table()[4], table()[5], table()[2], table()[6]}, 9950, true, "blocked2d");
}

TEST(Conv2dDirectBlocked, BandPathBitIdenticalAcrossThreadCounts) {
  const Tensor wt = case_input({64, 256, 3, 3}, 11, 0.2f), b = case_input({64}, 12);
  const Tensor x = case_input({1, 256, 26, 40}, 13);
  auto conv = kernels::Conv::create(wt, b, {1, 1}).value();
  expect_conv_and_vjp_same_bits_at_1_and_2_threads(conv, x);
}

// Lane rows over chunked weights (136 = 64 + 64 + 8 channels; VJP
// 120 = 64 + 56), weights above 512 KB.
TEST(Conv2dDirectBlocked, LaneRowsChunkedBitIdenticalAcrossThreadCounts) {
  const Tensor wt = case_input({120, 136, 3, 3}, 16, 0.2f), b = case_input({120}, 17);
  const Tensor x = case_input({1, 136, 8, 8}, 18);
  auto conv = kernels::Conv::create(wt, b, {1, 1}).value();
  expect_conv_and_vjp_same_bits_at_1_and_2_threads(conv, x);
}

// The same in bf16 pairs (session 7: lane rows in bf16; the VJP stays f32).
TEST(Conv2dDirectBlocked, Bf16LaneRowsBitIdenticalAcrossThreadCounts) {
  const Tensor wt = case_input({120, 136, 3, 3}, 19, 0.2f), b = case_input({120}, 20);
  const Tensor x = case_input({1, 136, 8, 8}, 21);
  auto conv = kernels::Conv::create(wt, b, {1, 1}, kernels::KernelPath::kBest, true,
                                    kernels::WeightPrecision::kBf16)
                  .value();
  ASSERT_EQ(conv.runs_direct(x.shape()), conv.uses_direct());
  expect_conv_and_vjp_same_bits_at_1_and_2_threads(conv, x);
}

TEST(Conv2dDirectBlocked, ExactScratchArenaSuffices) {
  expect_forward_fits_exact_arena(case_input({64, 256, 3, 3}, 14, 0.2f),
                                  case_input({1, 256, 26, 40}, 15), 1);
}

}  // namespace
}  // namespace grasprt::testing

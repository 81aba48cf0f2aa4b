// Harness cases for the direct kernel on 2-D convs (kernels/conv3d_direct.hpp
// with depth 1; see docs/kernels-conv2d.md), which kernels::Conv runs for
// 3x3-class 2-D convs on AVX-512: shapes around its tile (3 rows x 16 output
// pixels x 8 output channels): W below, at and above 16 and 32, 7x5 and 1x1
// images (outputs <= 8 wide run the lane-rows mode: several output rows per
// vector), Cin/Cout not multiples of 8/16, stride 2 with odd H/W, padding 0
// and 1 (the stride-1 VJP then runs the kernel with padding 2 and 1), bias on
// and off, batch 2, small images (few tiles: items split over output-channel
// chunks) and larger ones; bf16 variants. Plus: the path is really taken, and
// results are bit-identical across thread counts.
#include <gtest/gtest.h>

#include "engine/cpu_features.hpp"
#include "kernels/conv.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/kernels/conv_case_ops.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;

const std::vector<Conv2dCase>& table() {
  static const std::vector<Conv2dCase> t = {
      {1, 16, 13, 7, 5, 3, 1, 1, true},     // 7x5: lane rows, 3 rows (15 lanes) per vector
      {1, 16, 13, 7, 9, 3, 1, 1, true},     // 7x9 image: 3 + 2 + 2 rows, Cout 8 + 5
      {2, 17, 9, 9, 17, 3, 2, 1, true},     // stride 2, odd H/W, batch 2, OW 9
      {1, 19, 11, 5, 19, 3, 1, 1, false},   // W 19: full + partial vector; VJP Cout' 19
      {1, 16, 24, 11, 33, 3, 1, 0, true},   // no padding (VJP: padding 2), OW 31
      {1, 21, 17, 1, 1, 3, 1, 1, true},     // 1x1 image: only the centre tap (lane rows)
      {1, 24, 20, 8, 8, 3, 1, 1, false},    // 8x8: lane rows, 2 rows per vector, 4 vectors
      {1, 16, 9, 15, 16, 3, 2, 1, true},    // stride 2, output 8x8: strided lane-rows pack
      {1, 17, 12, 9, 7, 3, 1, 0, true},     // OW 5, no padding; VJP: 9x7 lane rows, pad 2
      {1, 24, 10, 13, 40, 3, 2, 1, false},  // stride 2, OW 20: second half-load masked
      {1, 32, 40, 8, 12, 3, 1, 1, true},    // 8x12: 3 tiles, items over Cout chunks
      {1, 20, 30, 16, 16, 3, 1, 1, true},   // W 16: 6 tiles, Cout chunks
      {1, 18, 12, 34, 36, 3, 1, 1, true},   // larger image: tiles x all Cout blocks
      {1, 16, 8, 4, 10, 3, 1, 2, true},     // padding 2 (> k/2): rows of padding only
  };
  return t;
}

GRASPRT_OP_CASES(conv2d_direct_cases) {
  return conv2d_cases(table(), 9500, false, "direct2d");
}

GRASPRT_OP_CASES(conv2d_direct_bf16_cases) {
  // Session 7: bf16 lane rows too (7x5: 3 rows per vector; 1x1 image with
  // 21 channels, the last pair half zero; stride 2 to 8x8; OW 5 unpadded).
  return conv2d_cases({table()[1], table()[2], table()[3], table()[10], table()[12], table()[0],
                       table()[5], table()[7], table()[8]},
                      9700, true, "direct2d");
}

TEST(Conv2dDirect, TakenFor3x3ConvsOnAvx512) {
  const Tensor w3 = case_input({8, 16, 3, 3}, 1, 0.2f), w1 = case_input({8, 16, 1, 1}, 2);
  auto k3 = kernels::Conv::create(w3, Tensor(), {1, 1}).value();
  EXPECT_EQ(k3.uses_direct(), avx512());
  EXPECT_EQ(k3.vjp_uses_direct(), avx512());
  auto s2 = kernels::Conv::create(w3, Tensor(), {2, 1}).value();
  EXPECT_EQ(s2.uses_direct(), avx512());
  auto pw = kernels::Conv::create(w1, Tensor(), {1, 0}).value();
  EXPECT_FALSE(pw.uses_direct());  // pointwise: the GEMM reads x directly
  auto ref = kernels::Conv::create(w3, Tensor(), {1, 1}, KernelPath::kReference).value();
  EXPECT_FALSE(ref.uses_direct());
  // Measured dispatch: Cin < 16 keeps im2col; bf16 outputs at most 8 wide
  // run the lane-rows mode in bf16 pairs (session 7).
  EXPECT_EQ(k3.runs_direct(Shape{1, 16, 5, 9}), avx512());
  EXPECT_EQ(k3.runs_direct(Shape{1, 16, 9, 8}), avx512());    // lane rows
  EXPECT_EQ(s2.runs_direct(Shape{1, 16, 16, 16}), avx512());  // output 8x8
  auto few = kernels::Conv::create(case_input({8, 4, 3, 3}, 3), Tensor(), {1, 1}).value();
  EXPECT_FALSE(few.uses_direct());
  auto b16 = kernels::Conv::create(w3, Tensor(), {1, 1}, KernelPath::kBest, false,
                                   kernels::WeightPrecision::kBf16)
                 .value();
  EXPECT_EQ(b16.runs_direct(Shape{1, 16, 8, 8}), avx512() && b16.uses_bf16());
  EXPECT_EQ(b16.runs_direct(Shape{1, 16, 8, 9}), avx512() && b16.uses_bf16());
}

// One conv per item regime: few tiles (8x12, items over output-channel
// chunks) and many tiles (all output-channel blocks per item).
void expect_bit_identical(int64_t h, int64_t w, int stride) {
  const Tensor wt = case_input({44, 20, 3, 3}, 4, 0.2f), b = case_input({44}, 5);
  const Tensor x = case_input({1, 20, h, w}, 6);
  auto conv = kernels::Conv::create(wt, b, {stride, 1}).value();
  expect_conv_and_vjp_same_bits_at_1_and_2_threads(conv, x);
}

TEST(Conv2dDirect, BitIdenticalAcrossThreadCounts) {
  expect_bit_identical(8, 12, 1);
  expect_bit_identical(30, 37, 1);
  expect_bit_identical(17, 23, 2);
  expect_bit_identical(8, 8, 1);  // lane rows
}

// The arena hands out 64-byte multiples: scratch_bytes() must cover that
// for sizes whose repack is not one (4 channels x 34-float rows).
TEST(Conv2dDirect, ExactScratchArenaSuffices) {
  expect_forward_fits_exact_arena(case_input({24, 4, 3, 3}, 7, 0.2f), case_input({1, 4, 9, 30}, 8),
                                  1);
}

}  // namespace
}  // namespace grasprt::testing

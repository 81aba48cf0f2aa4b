// Harness cases for the direct conv3d kernel (kernels/conv3d_direct.hpp),
// which kernels::Conv runs for non-pointwise 3-D convs on AVX-512: shapes
// around its tile (3 vectors of 16 output pixels x 8 output channels): W
// below, at and above 16 and 32 (partial vectors, several rows per tile),
// Cout not a multiple of 8, D/H/W = 1, 7x5x3, stride 1 and 2, padding 0 and
// 1 (the stride-1 VJP then runs the kernel with padding 2 and 1), bias on and
// off, batch 2; bf16 variants. Plus: the path is really taken, and results
// are bit-identical across thread counts (also with items taken over from
// another thread's share, session 8).
#include <gtest/gtest.h>

#include "engine/cpu_features.hpp"
#include "kernels/conv.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/kernels/conv_case_ops.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;

struct Case3 {
  int64_t n, cin, cout, d, h, w;
  int k, stride, pad;
  bool bias;
};

std::vector<OpCase> cases3(const std::vector<Case3>& table, uint64_t seed, bool bf16) {
  std::vector<OpCase> v;
  for (const Case3& cc : table) {
    OpCase c;
    c.op = "conv";
    c.label = std::string(bf16 ? "direct_bf16_" : "direct_") + "n" + std::to_string(cc.n) + "_ci" +
              std::to_string(cc.cin) + "_co" + std::to_string(cc.cout) + "_" +
              std::to_string(cc.d) + "x" + std::to_string(cc.h) + "x" + std::to_string(cc.w) +
              "_k" + std::to_string(cc.k) + "s" + std::to_string(cc.stride) + "p" +
              std::to_string(cc.pad) + (cc.bias ? "" : "_nobias");
    c.attrs = {{"stride", cc.stride}, {"padding", cc.pad}};
    c.inputs = {case_input({cc.n, cc.cin, cc.d, cc.h, cc.w}, ++seed),
                case_input({cc.cout, cc.cin, cc.k, cc.k, cc.k}, ++seed, 0.2f)};
    if (cc.bias) c.inputs.push_back(case_input({cc.cout}, ++seed));
    c.differentiable = std::vector<bool>(c.inputs.size(), false);
    c.differentiable[0] = true;
    auto o = [&](int64_t s) { return (s + 2 * cc.pad - cc.k) / cc.stride + 1; };
    c.output_shapes = {Shape{cc.n, cc.cout, o(cc.d), o(cc.h), o(cc.w)}};
    c.seed = seed;
    // The larger cases' VJPs are checked against autograd; finite differences
    // (slow in f64) run on the smaller ones.
    c.finite_diff = cc.cin * cc.cout <= 300;
    set_conv_ops(c, kernels::ConvParams{cc.stride, cc.pad}, bf16, cc.cin * cc.k * cc.k * cc.k);
    v.push_back(std::move(c));
  }
  return v;
}

const std::vector<Case3>& table() {
  static const std::vector<Case3> t = {
      {1, 5, 13, 7, 5, 3, 3, 1, 1, true},     // 7x5x3: 5 rows per tile, Cout 8 + 5
      {2, 6, 9, 4, 6, 17, 3, 2, 1, true},     // stride 2, batch 2, OW 9
      {1, 16, 11, 5, 4, 19, 3, 1, 1, false},  // W 19: full + partial vector; direct VJP
      {1, 19, 8, 3, 5, 33, 3, 1, 0, true},    // no padding (VJP: padding 2), OW 31
      {1, 3, 17, 1, 1, 1, 3, 1, 1, true},     // 1x1x1 volume: only the centre tap
      {1, 4, 6, 1, 6, 5, 3, 2, 1, true},      // D = 1, stride 2
      {1, 7, 10, 6, 5, 36, 1, 2, 0, false},   // 1x1x1 kernel, stride 2 (direct)
      {1, 32, 16, 4, 3, 40, 3, 2, 1, true},   // stride 2, OW 20: second half-load masked
      {2, 17, 24, 3, 3, 16, 3, 1, 1, true},   // W 16, batch 2; VJP Cout' = 17
      {1, 16, 8, 2, 2, 2, 3, 1, 2, true},     // padding 2 (> k/2): rows of padding only
      {1, 20, 16, 2, 2, 65, 3, 2, 1, false},  // stride 2, W 65: VJP interleave 2 x 32 + 1
      // Session 8: 7 planes x 5 tiles = 35 items (shares of 18 + 17, the
      // tail of one taken by the other thread when it is done first).
      {1, 16, 20, 7, 15, 5, 3, 1, 1, true},
      {1, 8, 16, 12, 5, 20, 3, 2, 1, true},  // stride 2, OD 6: parity slabs of 4 + 2 planes
      {1, 5, 9, 11, 4, 9, 3, 2, 0, false},   // stride 2, no padding, OD 5: slabs 4 + 1
  };
  return t;
}

GRASPRT_OP_CASES(conv3d_direct_cases) {
  return cases3(table(), 9100, false);
}

GRASPRT_OP_CASES(conv3d_direct_bf16_cases) {
  return cases3({table()[0], table()[1], table()[2], table()[7], table()[8]}, 9300, true);
}

TEST(Conv3dDirect, TakenForNonPointwise3dConvsOnAvx512) {
  const Tensor w3 = case_input({8, 16, 3, 3, 3}, 1, 0.2f), w1 = case_input({8, 16, 1, 1, 1}, 2);
  auto k3 = kernels::Conv::create(w3, Tensor(), {1, 1}).value();
  EXPECT_EQ(k3.uses_direct(), avx512());
  EXPECT_EQ(k3.vjp_uses_direct(), avx512());
  auto s2 = kernels::Conv::create(w3, Tensor(), {2, 1}).value();
  EXPECT_EQ(s2.uses_direct(), avx512());
  EXPECT_EQ(s2.vjp_uses_direct(), avx512());  // 8 parity phases
  auto pw = kernels::Conv::create(w1, Tensor(), {1, 0}).value();
  EXPECT_FALSE(pw.uses_direct());  // pointwise: the GEMM reads x directly
  auto two_d = kernels::Conv::create(case_input({8, 16, 3, 3}, 3), Tensor(), {1, 1}).value();
  EXPECT_EQ(two_d.uses_direct(), avx512());  // 2-D: the same kernel with depth 1
  auto ref = kernels::Conv::create(w3, Tensor(), {1, 1}, KernelPath::kReference).value();
  EXPECT_FALSE(ref.uses_direct());
}

TEST(Conv3dDirect, BitIdenticalAcrossThreadCounts) {
  const Tensor w = case_input({12, 9, 3, 3, 3}, 4, 0.2f), b = case_input({12}, 5);
  const Tensor x = case_input({1, 9, 6, 7, 21}, 6);
  auto conv = kernels::Conv::create(w, b, {1, 1}).value();
  expect_conv_and_vjp_same_bits_at_1_and_2_threads(conv, x);
}

// Session 8: a thread that is done takes items from the back of the other's
// share (parallel_for_claimed): the same bits whichever thread runs an item.
TEST(Conv3dDirect, ClaimedItemsBitIdenticalAcrossThreadCounts) {
  const Tensor w = case_input({20, 16, 3, 3, 3}, 7, 0.2f), b = case_input({20}, 8);
  const Tensor x = case_input({1, 16, 7, 15, 5}, 9);
  auto conv = kernels::Conv::create(w, b, {1, 1}).value();
  expect_conv_and_vjp_same_bits_at_1_and_2_threads(conv, x);
}

}  // namespace
}  // namespace grasprt::testing

// Harness cases for the parity-split rows of the direct conv kernel
// (kernels/conv3d_direct.hpp, session 4): f32 stride-2 convs repack each
// padded input row as its even columns then its odd columns, so a stride-2
// output vector reads one contiguous run per tap. Shapes around it: padded
// widths odd (rounded up) and even, kernels 1, 2, 3 and 5, padding 0 to 2,
// 1 to 3 vector columns, D = 1, batch 2; and 2-D stride-2 shapes next to
// them, which keep two loads + a permute (measured faster in 2-D). Plus:
// bit-identical across thread counts, and an arena of exactly
// scratch_bytes() suffices.
#include <gtest/gtest.h>

#include "kernels/conv.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/kernels/conv_case_ops.hpp"

namespace grasprt::testing {
namespace {

struct PassCase {
  int64_t n, cin, cout, d, h, w;  // d = 0: 2-D
  int k, stride, pad;
  bool bias;
};

std::vector<OpCase> pass_cases(const std::vector<PassCase>& table, uint64_t seed) {
  std::vector<OpCase> v;
  for (const PassCase& cc : table) {
    const bool d3 = cc.d > 0;
    OpCase c;
    c.op = "conv";
    c.label = std::string("parity_") + "n" + std::to_string(cc.n) + "_ci" + std::to_string(cc.cin) +
              "_co" + std::to_string(cc.cout) + "_" + (d3 ? std::to_string(cc.d) + "x" : "") +
              std::to_string(cc.h) + "x" + std::to_string(cc.w) + "_k" + std::to_string(cc.k) +
              "s" + std::to_string(cc.stride) + "p" + std::to_string(cc.pad) +
              (cc.bias ? "" : "_nobias");
    c.attrs = {{"stride", cc.stride}, {"padding", cc.pad}};
    const Shape xs = d3 ? Shape{cc.n, cc.cin, cc.d, cc.h, cc.w} : Shape{cc.n, cc.cin, cc.h, cc.w};
    const Shape ws =
        d3 ? Shape{cc.cout, cc.cin, cc.k, cc.k, cc.k} : Shape{cc.cout, cc.cin, cc.k, cc.k};
    c.inputs = {case_input(xs, ++seed), case_input(ws, ++seed, 0.2f)};
    if (cc.bias) c.inputs.push_back(case_input({cc.cout}, ++seed));
    c.differentiable = std::vector<bool>(c.inputs.size(), false);
    c.differentiable[0] = true;
    auto o = [&](int64_t s) { return (s + 2 * cc.pad - cc.k) / cc.stride + 1; };
    c.output_shapes = {d3 ? Shape{cc.n, cc.cout, o(cc.d), o(cc.h), o(cc.w)}
                          : Shape{cc.n, cc.cout, o(cc.h), o(cc.w)}};
    c.seed = seed;
    // Finite differences (slow in f64) on the small cases; autograd on all.
    c.finite_diff = cc.cin * cc.cout * (d3 ? cc.d : 1) * cc.h * cc.w <= 40000;
    const int64_t taps = (d3 ? cc.k : 1) * cc.k * cc.k;
    set_conv_ops(c, kernels::ConvParams{cc.stride, cc.pad}, false, cc.cin * taps);
    v.push_back(std::move(c));
  }
  return v;
}

GRASPRT_OP_CASES(conv_direct_parity_cases) {
  return pass_cases(
      {
          // Parity-split rows (stride 2, f32).
          {1, 16, 8, 3, 5, 8, 3, 2, 1, true},     // OW 4: padded width 9, rounded up to 10
          {1, 6, 9, 3, 4, 21, 5, 2, 2, true},     // k5 p2: column offsets 0..2 in each half
          {1, 5, 10, 2, 3, 70, 3, 2, 1, false},   // OW 35: 2 full vector columns + 3 pixels
          {1, 9, 7, 4, 4, 18, 3, 2, 0, true},     // no padding: no halo, OW 8
          {1, 8, 12, 4, 6, 11, 2, 2, 0, true},    // k2: taps in both halves, no overlap
          {2, 7, 9, 1, 6, 23, 3, 2, 1, true},     // D = 1 volume, batch 2, OW 12
          {1, 16, 12, 0, 9, 35, 3, 2, 1, true},   // 2-D, OW 18 (wider than lane rows)
          {2, 18, 10, 0, 12, 64, 1, 2, 0, true},  // 2-D k1 s2 (not pointwise), OW 32, batch 2
      },
      9900);
}

// 1 and 2 threads give the same bits (3-D parity rows, 2-D stride 2).
void expect_bit_identical(const Shape& xs, const Shape& ws, int stride) {
  const Tensor wt = case_input(ws, 4, 0.2f), b = case_input({ws[0]}, 5);
  const Tensor x = case_input(xs, 6);
  auto conv = kernels::Conv::create(wt, b, {stride, 1}).value();
  ASSERT_EQ(conv.runs_direct(x.shape()), avx512());
  const Shape os = conv.output_shape(x.shape()).value();
  expect_same_bits_at_1_and_2_threads([&] {
    Tensor y = Tensor::empty(os, DType::kF32).value();
    EXPECT_TRUE(conv.forward(x, y).is_ok());
    return std::vector<Tensor>{y};
  });
}

TEST(ConvDirectParity, BitIdenticalAcrossThreadCounts) {
  expect_bit_identical({1, 300, 8, 8}, {44, 300, 3, 3}, 1);       // 3 channel passes
  expect_bit_identical({1, 20, 5, 9, 37}, {20, 20, 3, 3, 3}, 2);  // parity rows, 3-D
}

// An arena of exactly scratch_bytes() suffices for the parity layout (its
// rows are rounded up to an even width; both padded widths here, 11 and 9,
// are odd).
TEST(ConvDirectParity, ExactScratchArenaSuffices) {
  for (const auto& [xs, ws, stride] :
       {std::tuple{Shape{1, 7, 3, 5, 9}, Shape{16, 7, 3, 3, 3}, 2},
        std::tuple{Shape{2, 5, 4, 6, 7}, Shape{16, 5, 3, 3, 3}, 2}}) {
    expect_forward_fits_exact_arena(case_input(ws, 7, 0.2f), case_input(xs, 8), stride);
  }
}

}  // namespace
}  // namespace grasprt::testing

// Harness cases for conv2d / conv3d (kernels/conv.hpp): kernel 1 and 3,
// stride 1 and 2, padding 0/1, with and without bias; 1x1 and 7x5 images;
// K = Cin*k^d below, equal to, above and a multiple of the 256 K block;
// Cout around the 12/6/4-row tiles; P around the 32/16/8-column tiles and
// across the VJP's column blocks. Plus scratch and argument errors.
#include <gtest/gtest.h>

#include "engine/cpu_features.hpp"
#include "kernels/conv.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/kernels/conv_case_ops.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;

struct ConvCase {
  int64_t n, cin, cout;
  std::vector<int64_t> spatial;  // (D,) H, W
  int k, stride, pad;
  bool bias;
};

Shape make_shape(int64_t a, int64_t b, const std::vector<int64_t>& sp) {
  Shape s = sp.size() == 3 ? Shape{a, b, sp[0], sp[1], sp[2]} : Shape{a, b, sp[0], sp[1]};
  return s;
}

std::vector<OpCase> conv_cases(const std::vector<ConvCase>& table, uint64_t seed) {
  std::vector<OpCase> v;
  for (const ConvCase& cc : table) {
    const int d = static_cast<int>(cc.spatial.size());
    OpCase c;
    c.op = "conv";
    c.label = "n" + std::to_string(cc.n) + "_ci" + std::to_string(cc.cin) + "_co" +
              std::to_string(cc.cout) + "_";
    for (size_t i = 0; i < cc.spatial.size(); ++i)
      c.label += (i ? "x" : "") + std::to_string(cc.spatial[i]);
    c.label += "_k" + std::to_string(cc.k) + "s" + std::to_string(cc.stride) + "p" +
               std::to_string(cc.pad) + (cc.bias ? "" : "_nobias");
    c.attrs = {{"stride", cc.stride}, {"padding", cc.pad}};
    const std::vector<int64_t> ks(static_cast<size_t>(d), cc.k);
    c.inputs = {case_input(make_shape(cc.n, cc.cin, cc.spatial), ++seed),
                case_input(make_shape(cc.cout, cc.cin, ks), ++seed, 0.2f)};
    if (cc.bias) c.inputs.push_back(case_input({cc.cout}, ++seed));
    c.differentiable = std::vector<bool>(c.inputs.size(), false);
    c.differentiable[0] = true;
    std::vector<int64_t> os;
    for (int64_t s : cc.spatial) os.push_back((s + 2 * cc.pad - cc.k) / cc.stride + 1);
    c.output_shapes = {make_shape(cc.n, cc.cout, os)};
    c.seed = seed;
    set_conv_ops(c, kernels::ConvParams{cc.stride, cc.pad}, false, 0);
    v.push_back(std::move(c));
  }
  return v;
}

GRASPRT_OP_CASES(conv2d_cases) {
  return conv_cases(
      {
          {1, 3, 5, {7, 5}, 3, 1, 1, true},      // 7x5 image, tiny channels
          {2, 4, 13, {7, 5}, 3, 2, 1, true},     // stride 2, odd sizes, batch 2
          {1, 6, 12, {1, 1}, 3, 1, 1, true},     // 1x1 image: only the centre tap is inside
          {1, 16, 33, {9, 9}, 1, 1, 0, true},    // pointwise (reads x directly)
          {1, 8, 7, {7, 5}, 1, 2, 0, false},     // 1x1 stride 2
          {1, 28, 12, {6, 7}, 3, 1, 1, true},    // K = 252 < 256
          {1, 256, 11, {3, 4}, 1, 1, 0, true},   // K = 256
          {1, 29, 25, {5, 4}, 3, 2, 0, true},    // K = 261 > 256, no padding
          {1, 57, 6, {4, 5}, 3, 1, 1, false},    // K = 513 (2 blocks + 1)
          {1, 32, 40, {20, 20}, 3, 1, 1, true},  // P = 400: column tiles + thread split
          {1, 64, 24, {18, 18}, 3, 2, 1, true},  // K = 576, P = 81
          {1, 5, 7, {6, 6}, 3, 1, 0, true},      // few input channels: col2im VJP
          {1, 20, 7, {6, 6}, 3, 1, 0, true},     // VJP as conv with padding 2
      },
      7000);
}

GRASPRT_OP_CASES(conv3d_cases) {
  return conv_cases(
      {
          {1, 3, 4, {5, 4, 3}, 3, 1, 1, true},
          {2, 5, 6, {6, 5, 7}, 3, 2, 1, true},
          {1, 7, 13, {4, 3, 5}, 1, 1, 0, true},
          {1, 6, 5, {5, 5, 4}, 1, 2, 0, false},
          {1, 10, 14, {4, 4, 4}, 3, 1, 1, true},  // K = 270
          {1, 1, 3, {1, 1, 1}, 3, 1, 1, true},    // 1x1x1 volume
          {1, 4, 5, {5, 6, 4}, 3, 1, 0, false},   // col2im VJP, no padding
          {1, 16, 5, {4, 5, 4}, 3, 1, 1, true},   // VJP as conv
          {1, 17, 6, {5, 4, 3}, 3, 1, 0, true},   // VJP as conv with padding 2
      },
      8000);
}

// bf16 weights: the AVX-512 path rounds weights and activations to bf16 and
// uses vdpbf16ps (where the CPU has avx512_bf16); the other paths run f32 on
// bf16-rounded weights. Tolerance from the harness's bf16 rule for K terms.
GRASPRT_OP_CASES(conv_bf16_cases) {
  std::vector<OpCase> v = conv_cases(
      {
          {1, 3, 5, {7, 5}, 3, 1, 1, true},
          {1, 29, 25, {5, 4}, 3, 2, 0, true},
          {1, 57, 13, {6, 5}, 3, 1, 1, false},
          {1, 256, 33, {3, 4}, 1, 1, 0, true},
          {1, 32, 40, {20, 20}, 3, 1, 1, true},
          {1, 10, 14, {4, 4, 4}, 3, 1, 1, true},
      },
      7500);
  for (OpCase& c : v) {
    const Tensor& w = c.inputs[1];
    const int64_t k = w.numel() / w.dim(0);
    c.label = "bf16_" + c.label;
    c.tol = bf16_tolerance(k);
    c.vjp = nullptr;
    const kernels::ConvParams params{c.attrs["stride"].get<int>(), c.attrs["padding"].get<int>()};
    c.forward = [params](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      GRASPRT_ASSIGN_OR_RETURN(
          auto conv, kernels::Conv::create(in[1], in.size() > 2 ? in[2] : Tensor(), params, p,
                                           false, kernels::WeightPrecision::kBf16));
      return conv.forward(in[0], out[0]);
    };
  }
  return v;
}

TEST(Conv, Bf16PathIsTakenWhereAvailableAndDiffersFromF32) {
  const Tensor w = case_input({40, 32, 3, 3}, 1, 0.2f), x = case_input({1, 32, 12, 12}, 2);
  auto f32 = kernels::Conv::create(w, Tensor(), {1, 1}).value();
  auto b16 = kernels::Conv::create(w, Tensor(), {1, 1}, KernelPath::kBest, false,
                                   kernels::WeightPrecision::kBf16)
                 .value();
  EXPECT_EQ(b16.uses_bf16(), cpu_features().avx512_bf16 && cpu_features().best == Isa::kAvx512);
  EXPECT_FALSE(f32.uses_bf16());
  Tensor y32 = Tensor::empty({1, 40, 12, 12}, DType::kF32).value(),
         y16 = Tensor::empty({1, 40, 12, 12}, DType::kF32).value();
  ASSERT_TRUE(f32.forward(x, y32).is_ok());
  ASSERT_TRUE(b16.forward(x, y16).is_ok());
  const double err = rel_l2_any(y16, y32);
  EXPECT_GT(err, 1e-5);  // really rounded to bf16
  EXPECT_LT(err, bf16_tolerance(32 * 9));
}

TEST(Conv, ScratchArenaCoversForwardAndVjp) {
  const Tensor w = case_input({10, 6, 3, 3}, 1), x = case_input({1, 6, 11, 9}, 2);
  auto conv = kernels::Conv::create(w, Tensor(), {1, 1}).value();
  const size_t need = conv.scratch_bytes(x.shape());
  ASSERT_GT(need, 0u);
  Tensor y = Tensor::empty(conv.output_shape(x.shape()).value(), DType::kF32).value();
  Tensor dx = Tensor::empty(x.shape(), DType::kF32).value();
  ScratchArena arena(need);
  ASSERT_TRUE(conv.forward(x, y, &arena).is_ok());
  arena.reset();
  ASSERT_TRUE(conv.vjp_input(y, dx, &arena).is_ok());
  EXPECT_LE(arena.high_water(), need);
  ScratchArena tiny(64);
  const Status st = conv.forward(x, y, &tiny);
  EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(st.message().find("scratch arena too small"), std::string::npos) << st.message();
}

TEST(Conv, RejectsBadGeometryAndShapes) {
  const Tensor w = case_input({4, 3, 3, 3}, 1);
  auto bad = kernels::Conv::create(w, Tensor(), {0, 1});
  ASSERT_FALSE(bad.is_ok());
  EXPECT_EQ(bad.status().code(), ErrorCode::kInvalidArgument);
  auto conv = kernels::Conv::create(w, Tensor(), {1, 0}).value();
  const Tensor x_small = case_input({1, 3, 2, 5}, 2);
  auto os = conv.output_shape(x_small.shape());
  ASSERT_FALSE(os.is_ok());
  EXPECT_NE(os.status().message().find("smaller than the kernel"), std::string::npos)
      << os.status().message();
  const Tensor x_ch = case_input({1, 5, 6, 6}, 3);
  Tensor y = Tensor::empty({1, 4, 4, 4}, DType::kF32).value();
  const Status st = conv.forward(x_ch, y);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("input has 5 channels, weight expects 3"), std::string::npos)
      << st.message();
  const Tensor x = case_input({1, 3, 6, 6}, 4);
  Tensor y_bad = Tensor::empty({1, 4, 5, 4}, DType::kF32).value();
  EXPECT_EQ(conv.forward(x, y_bad).code(), ErrorCode::kShapeMismatch);
  auto w_bad = kernels::Conv::create(case_input({4, 3, 3}, 5), Tensor(), {1, 1});
  EXPECT_EQ(w_bad.status().code(), ErrorCode::kShapeMismatch);
}

}  // namespace
}  // namespace grasprt::testing

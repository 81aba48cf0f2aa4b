// Harness cases for kernels/activations.hpp (SiLU, GELU erf/tanh, quick-GELU,
// GEGLU) plus argument-error checks.
#include <gtest/gtest.h>

#include "kernels/activations.hpp"
#include "tests/common/op_harness.hpp"

namespace grasprt::testing {
namespace {

using kernels::Activation;
using kernels::KernelPath;

// Sizes around the 8/16-lane vectors and the 16K-element thread grain.
const std::vector<Shape> kShapes = {{1},  {7},       {8},         {15},   {16},
                                    {17}, {3, 5, 7}, {2, 320, 9}, {70000}};

std::string label_of(const Shape& s) {
  std::string l = "n";
  for (int i = 0; i < s.rank(); ++i) l += (i ? "x" : "") + std::to_string(s[i]);
  return l;
}

std::vector<OpCase> activation_cases(Activation act) {
  std::vector<OpCase> v;
  uint64_t seed = 10 + static_cast<uint64_t>(act) * 100;
  for (const Shape& s : kShapes) {
    OpCase c;
    c.op = kernels::activation_name(act);
    c.label = label_of(s);
    c.inputs = {case_input(s, ++seed, 3.0f)};  // scale 3: reaches the saturated tails
    c.output_shapes = {s};
    c.seed = seed;
    c.forward = [act](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      return kernels::activation(act, in[0], out[0], p);
    };
    c.vjp = [act](std::span<const Tensor> in, std::span<const Tensor>, std::span<const Tensor> cot,
                  std::span<Tensor> g,
                  KernelPath p) { return kernels::activation_vjp(act, in[0], cot[0], g[0], p); };
    v.push_back(std::move(c));
  }
  return v;
}

GRASPRT_OP_CASES(silu_cases) {
  return activation_cases(Activation::kSilu);
}
GRASPRT_OP_CASES(gelu_cases) {
  return activation_cases(Activation::kGelu);
}
GRASPRT_OP_CASES(gelu_tanh_cases) {
  return activation_cases(Activation::kGeluTanh);
}
GRASPRT_OP_CASES(quick_gelu_cases) {
  return activation_cases(Activation::kQuickGelu);
}

GRASPRT_OP_CASES(geglu_cases) {
  std::vector<OpCase> v;
  uint64_t seed = 900;
  for (const Shape& s : std::vector<Shape>{{1, 2}, {3, 14}, {2, 5, 34}, {1, 64, 2560}}) {
    OpCase c;
    c.op = "geglu";
    c.label = label_of(s);
    Shape o = s;
    o[o.rank() - 1] /= 2;
    c.inputs = {case_input(s, ++seed, 2.0f)};
    c.output_shapes = {o};
    c.seed = seed;
    c.forward = [](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      return kernels::geglu(in[0], out[0], p);
    };
    c.vjp = [](std::span<const Tensor> in, std::span<const Tensor>, std::span<const Tensor> cot,
               std::span<Tensor> g,
               KernelPath p) { return kernels::geglu_vjp(in[0], cot[0], g[0], p); };
    v.push_back(std::move(c));
  }
  return v;
}

TEST(Activations, RejectsMismatchedShapes) {
  Tensor x = case_input({4, 5}, 1), y = case_input({4, 6}, 2);
  const Status st = kernels::activation(Activation::kSilu, x, y);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("'y' has shape [4, 6], expected [4, 5]"), std::string::npos)
      << st.message();
}

TEST(Activations, RejectsOddGegluWidthAndIntegerTensors) {
  Tensor x = case_input({2, 5}, 1), y = case_input({2, 2}, 2);
  EXPECT_EQ(kernels::geglu(x, y).code(), ErrorCode::kShapeMismatch);
  Tensor xi = Tensor::zeros({4}, DType::kI32).value(), yi = Tensor::zeros({4}, DType::kI32).value();
  const Status st = kernels::activation(Activation::kGelu, xi, yi);
  EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(st.message().find("must be f32 or f64"), std::string::npos) << st.message();
}

TEST(Activations, InPlaceMatchesOutOfPlace) {
  Tensor x = case_input({1000}, 5), y = Tensor::empty({1000}, DType::kF32).value();
  ASSERT_TRUE(kernels::activation(Activation::kSilu, x, y).is_ok());
  ASSERT_TRUE(kernels::activation(Activation::kSilu, x, x).is_ok());
  EXPECT_EQ(rel_l2_any(x, y), 0.0);
}

}  // namespace
}  // namespace grasprt::testing

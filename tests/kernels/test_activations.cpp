// Harness cases for kernels/activations.hpp (SiLU, GELU erf/tanh, quick-GELU,
// GEGLU) plus argument-error checks.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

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

// Outputs of >= 16 MiB take the non-temporal-store paths: on every fast
// path they must give the bits of the plain-store path, i.e. of the same op
// run on each half of the tensor (8 MiB each, below the threshold); the
// halves' values against the reference are the harness cases' business.
// Odd sizes (a masked tail) and GEGLU rows of 1030 (rows start off the
// 64-byte alignment, so streamed and plain stores mix within the output).
Tensor slice(const Tensor& t, int64_t row0, int64_t rows) {
  return t.narrow(0, row0, rows).value();
}

TEST(Activations, StreamedLargeOutputsGiveThePlainStoreBits) {
  KernelPath fast[3];
  const int nfast = kernels::available_fast_paths(fast);
  const int64_t n = (int64_t{1} << 22) + 13, h0 = n / 2;
  Tensor x = tiled_input({n}, 31, 3.0f), dy = tiled_input({n}, 32);
  Tensor big = Tensor::empty({n}, DType::kF32).value(),
         part = Tensor::empty({n}, DType::kF32).value();
  for (int i = 0; i < nfast; ++i) {
    ASSERT_TRUE(kernels::activation(Activation::kGelu, x, big, fast[i]).is_ok());
    for (auto [r0, rn] : {std::pair{int64_t{0}, h0}, std::pair{h0, n - h0}}) {
      Tensor o = slice(part, r0, rn);
      ASSERT_TRUE(kernels::activation(Activation::kGelu, slice(x, r0, rn), o, fast[i]).is_ok());
    }
    EXPECT_EQ(rel_l2_any(big, part), 0.0) << "gelu path " << i;
    ASSERT_TRUE(kernels::activation_vjp(Activation::kGelu, x, dy, big, fast[i]).is_ok());
    for (auto [r0, rn] : {std::pair{int64_t{0}, h0}, std::pair{h0, n - h0}}) {
      Tensor o = slice(part, r0, rn);
      ASSERT_TRUE(kernels::activation_vjp(Activation::kGelu, slice(x, r0, rn), slice(dy, r0, rn), o,
                                          fast[i])
                      .is_ok());
    }
    EXPECT_EQ(rel_l2_any(big, part), 0.0) << "gelu_vjp path " << i;
  }
  // GEGLU: y of 2053 x 2060 floats = 16.1 MiB (streamed), dx twice that
  const int64_t rows = 2053, hr = rows / 2;
  Tensor gx = tiled_input({rows, 4120}, 33, 2.0f), gdy = tiled_input({rows, 2060}, 34);
  Tensor y0 = Tensor::empty(gdy.shape(), DType::kF32).value();
  Tensor y1 = Tensor::empty(gdy.shape(), DType::kF32).value();
  Tensor d0 = Tensor::empty(gx.shape(), DType::kF32).value();
  Tensor d1 = Tensor::empty(gx.shape(), DType::kF32).value();
  for (int i = 0; i < nfast; ++i) {
    ASSERT_TRUE(kernels::geglu(gx, y0, fast[i]).is_ok());
    ASSERT_TRUE(kernels::geglu_vjp(gx, gdy, d0, fast[i]).is_ok());
    for (auto [r0, rn] : {std::pair{int64_t{0}, hr}, std::pair{hr, rows - hr}}) {
      Tensor yo = slice(y1, r0, rn), dxo = slice(d1, r0, rn);
      ASSERT_TRUE(kernels::geglu(slice(gx, r0, rn), yo, fast[i]).is_ok());
      ASSERT_TRUE(kernels::geglu_vjp(slice(gx, r0, rn), slice(gdy, r0, rn), dxo, fast[i]).is_ok());
    }
    EXPECT_EQ(rel_l2_any(y0, y1), 0.0) << "geglu path " << i;
    EXPECT_EQ(rel_l2_any(d0, d1), 0.0) << "geglu_vjp path " << i;
  }
}

// GELU's derivative shares Phi(x) with the forward and takes phi(x) from
// exp2 with 1/sqrt(2 pi) folded in: its error over the float range (every
// 2^-10 step in [-16, 16], plus the extremes), against f64, on each path.
TEST(Activations, GeluDerivativeAccuracyOverRange) {
  std::vector<float> xs;
  for (int i = -16 * 1024; i <= 16 * 1024; ++i) xs.push_back(static_cast<float>(i) / 1024.0f);
  for (float v : {-1e30f, -1e4f, -100.0f, 100.0f, 1e4f, 1e30f}) xs.push_back(v);
  const int64_t n = static_cast<int64_t>(xs.size());
  Tensor x = Tensor::empty({n}, DType::kF32).value(), dy = Tensor::empty({n}, DType::kF32).value();
  Tensor dx = Tensor::empty({n}, DType::kF32).value();
  for (int64_t i = 0; i < n; ++i) {
    x.data<float>()[i] = xs[static_cast<size_t>(i)];
    dy.data<float>()[i] = 1.0f;
  }
  KernelPath fast[3];
  const int nfast = kernels::available_fast_paths(fast);
  for (int p = 0; p < nfast; ++p) {
    ASSERT_TRUE(kernels::activation_vjp(Activation::kGelu, x, dy, dx, fast[p]).is_ok());
    double max_abs = 0;
    for (int64_t i = 0; i < n; ++i) {
      const double v = xs[static_cast<size_t>(i)];
      const double want = 0.5 * (1 + std::erf(v / std::sqrt(2.0))) +
                          v * std::exp(-0.5 * v * v) * 0.39894228040143267794;
      const double got = dx.data<float>()[i];
      ASSERT_TRUE(std::isfinite(got)) << "x = " << v;
      max_abs = std::max(max_abs, std::abs(got - want));
    }
    // erf's rational fit (< 4e-7 absolute, halved in Phi) dominates
    EXPECT_LE(max_abs, 1e-6) << "path " << p;
  }
}

}  // namespace
}  // namespace grasprt::testing

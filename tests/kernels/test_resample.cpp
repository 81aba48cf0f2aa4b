// Harness cases for average-pool downsampling, nearest x2 upsampling (2-D
// and 3-D) and channel concatenation, plus argument errors.
#include <gtest/gtest.h>

#include "kernels/concat.hpp"
#include "kernels/resample.hpp"
#include "tests/common/op_harness.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;

std::string label_of(const Shape& s) {
  std::string l = "s";
  for (int i = 0; i < s.rank(); ++i) l += (i ? "x" : "") + std::to_string(s[i]);
  return l;
}

Shape scaled(const Shape& s, int64_t down, int64_t up) {
  Shape r = s;
  for (int i = 2; i < s.rank(); ++i) r[i] = s[i] / down * up;
  return r;
}

GRASPRT_OP_CASES(avg_pool_cases) {
  std::vector<OpCase> v;
  uint64_t seed = 9000;
  const std::vector<std::pair<Shape, int>> table = {
      {{1, 3, 7, 5}, 2},    {{2, 5, 8, 8}, 2},    {{1, 2, 2, 2}, 2},   {{1, 4, 9, 7}, 3},
      {{1, 3, 5, 4, 7}, 2}, {{2, 2, 4, 4, 4}, 2}, {{1, 70, 16, 16}, 2}};
  for (const auto& [s, f] : table) {
    OpCase c;
    c.op = "avg_pool_down";
    c.label = label_of(s) + "_f" + std::to_string(f);
    c.attrs = {{"factor", f}};
    c.inputs = {case_input(s, ++seed)};
    c.output_shapes = {scaled(s, f, 1)};
    c.seed = seed;
    const int factor = f;
    c.forward = [factor](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      return kernels::avg_pool_down(in[0], out[0], factor, p);
    };
    c.vjp = [factor](std::span<const Tensor>, std::span<const Tensor>, std::span<const Tensor> cot,
                     std::span<Tensor> g,
                     KernelPath p) { return kernels::avg_pool_down_vjp(cot[0], g[0], factor, p); };
    v.push_back(std::move(c));
  }
  return v;
}

GRASPRT_OP_CASES(upsample_cases) {
  std::vector<OpCase> v;
  uint64_t seed = 9100;
  for (const Shape& s : std::vector<Shape>{
           {1, 3, 7, 5}, {2, 4, 1, 1}, {1, 70, 8, 8}, {1, 2, 3, 5, 4}, {2, 3, 1, 1, 1}}) {
    OpCase c;
    c.op = "upsample_nearest2x";
    c.label = label_of(s);
    c.inputs = {case_input(s, ++seed)};
    c.output_shapes = {scaled(s, 1, 2)};
    c.seed = seed;
    c.forward = [](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      return kernels::upsample_nearest2x(in[0], out[0], p);
    };
    c.vjp = [](std::span<const Tensor>, std::span<const Tensor>, std::span<const Tensor> cot,
               std::span<Tensor> g,
               KernelPath p) { return kernels::upsample_nearest2x_vjp(cot[0], g[0], p); };
    v.push_back(std::move(c));
  }
  return v;
}

GRASPRT_OP_CASES(concat_cases) {
  std::vector<OpCase> v;
  uint64_t seed = 9200;
  const std::vector<std::vector<Shape>> table = {
      {{1, 3, 7, 5}, {1, 5, 7, 5}},
      {{2, 1, 4, 4}, {2, 2, 4, 4}, {2, 3, 4, 4}},
      {{1, 4, 3, 5, 2}, {1, 6, 3, 5, 2}},
      {{3, 7}, {3, 9}},
  };
  for (const auto& parts : table) {
    OpCase c;
    c.op = "concat_channels";
    Shape out = parts[0];
    out[1] = 0;
    c.label = label_of(parts[0]);
    for (const Shape& s : parts) {
      c.inputs.push_back(case_input(s, ++seed));
      out[1] += s[1];
      c.label += "_c" + std::to_string(s[1]);
    }
    c.output_shapes = {out};
    c.seed = seed;
    c.forward = [](std::span<const Tensor> in, std::span<Tensor> o, KernelPath p) {
      return kernels::concat_channels(in, o[0], p);
    };
    c.vjp = [](std::span<const Tensor>, std::span<const Tensor>, std::span<const Tensor> cot,
               std::span<Tensor> g,
               KernelPath p) { return kernels::concat_channels_vjp(cot[0], g, p); };
    v.push_back(std::move(c));
  }
  return v;
}

TEST(Resample, RejectsWrongOutputShapesAndWindows) {
  Tensor x = case_input({1, 2, 6, 6}, 1), y = Tensor::empty({1, 2, 4, 3}, DType::kF32).value();
  Status st = kernels::avg_pool_down(x, y, 2);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("expected [1, 2, 3, 3]"), std::string::npos) << st.message();
  Tensor tiny = case_input({1, 2, 1, 6}, 2), ty = Tensor::empty({1, 2, 0, 3}, DType::kF32).value();
  EXPECT_EQ(kernels::avg_pool_down(tiny, ty, 2).code(), ErrorCode::kInvalidArgument);
  Tensor up = Tensor::empty({1, 2, 12, 11}, DType::kF32).value();
  EXPECT_EQ(kernels::upsample_nearest2x(x, up).code(), ErrorCode::kShapeMismatch);
  Tensor flat = case_input({4, 6}, 3), fy = Tensor::empty({4, 12}, DType::kF32).value();
  EXPECT_EQ(kernels::upsample_nearest2x(flat, fy).code(), ErrorCode::kShapeMismatch);
}

TEST(Concat, RejectsMismatchedInputs) {
  std::vector<Tensor> xs = {case_input({1, 3, 4, 4}, 1), case_input({1, 2, 4, 5}, 2)};
  Tensor y = Tensor::empty({1, 5, 4, 4}, DType::kF32).value();
  Status st = kernels::concat_channels(xs, y);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("input 1 has shape [1, 2, 4, 5]"), std::string::npos) << st.message();
  std::vector<Tensor> ok = {case_input({1, 3, 4, 4}, 1), case_input({1, 3, 4, 4}, 2)};
  st = kernels::concat_channels(ok, y);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("6 channels in total but y has 5"), std::string::npos)
      << st.message();
  EXPECT_EQ(kernels::concat_channels(std::span<const Tensor>(), y).code(),
            ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace grasprt::testing

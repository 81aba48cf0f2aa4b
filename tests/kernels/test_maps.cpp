// Harness cases for Gaussian smoothing of maps and the timestep embedding.
#include <gtest/gtest.h>

#include "kernels/gaussian_smooth.hpp"
#include "kernels/timestep_embedding.hpp"
#include "tests/common/op_harness.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;

GRASPRT_OP_CASES(gaussian_smooth_cases) {
  struct G {
    Shape s;
    int k;
    double sigma;
  };
  std::vector<OpCase> v;
  uint64_t seed = 6000;
  for (const G& g : std::vector<G>{
           {{3, 16, 16}, 3, 0.5}, {{1, 2, 2}, 3, 0.5}, {{2, 7, 5}, 3, 0.5}, {{1, 9, 11}, 5, 1.0}}) {
    OpCase c;
    c.op = "gaussian_smooth";
    c.label = std::to_string(g.s[0]) + "x" + std::to_string(g.s[1]) + "x" + std::to_string(g.s[2]) +
              "_k" + std::to_string(g.k);
    c.inputs = {case_input(g.s, ++seed)};
    c.output_shapes = {g.s};
    c.seed = seed;
    const kernels::GaussianSmoothParams p{g.k, g.sigma, true};
    c.attrs = {{"kernel_size", g.k}, {"sigma", g.sigma}};
    c.forward = [p](std::span<const Tensor> in, std::span<Tensor> out, KernelPath k) {
      return kernels::gaussian_smooth(in[0], p, out[0], k);
    };
    c.vjp = [p](std::span<const Tensor>, std::span<const Tensor>, std::span<const Tensor> cot,
                std::span<Tensor> gr,
                KernelPath k) { return kernels::gaussian_smooth_vjp(p, cot[0], gr[0], k); };
    v.push_back(std::move(c));
  }
  return v;
}

GRASPRT_OP_CASES(timestep_embedding_cases) {
  std::vector<OpCase> v;
  struct E {
    int64_t dim;
    bool flip;
    double shift;
    const char* label;
  };
  for (const E& e : std::vector<E>{{320, true, 0.0, "sd_320_flip"},
                                   {128, false, 1.0, "dim128_shift1"},
                                   {7, true, 1.0, "odd7"}}) {
    OpCase c;
    c.op = "timestep_embedding";
    c.label = e.label;
    Tensor t = Tensor::empty({4}, DType::kF32).value();
    const float ts[4] = {981.f, 1.f, 500.f, 37.5f};
    for (int i = 0; i < 4; ++i) t.data<float>()[i] = ts[i];
    c.inputs = {t};
    c.differentiable = {false};
    c.output_shapes = {{4, e.dim}};
    c.check_nonfinite = false;  // NaN timesteps are not meaningful input
    const kernels::TimestepEmbeddingParams p{e.dim, e.flip, e.shift, 1.0, 10000.0};
    c.attrs = {{"dim", e.dim},
               {"flip", e.flip},
               {"shift", e.shift},
               {"scale", 1.0},
               {"max_period", 10000.0}};
    c.forward = [p](std::span<const Tensor> in, std::span<Tensor> out, KernelPath) {
      return kernels::timestep_embedding(in[0], p, out[0]);
    };
    v.push_back(std::move(c));
  }
  return v;
}

TEST(GaussianSmooth, WeightsMatchAttendAndExcite) {
  const auto w = kernels::gaussian_weights({3, 0.5, true});
  EXPECT_NEAR(w[0], 0.211942, 1e-6);
  EXPECT_NEAR(w[1], 0.576117, 1e-6);
  EXPECT_NEAR(w[2], 0.211942, 1e-6);
  EXPECT_NEAR(w[1] * w[1], 0.33191, 1e-5);  // 2-D centre
  EXPECT_NEAR(w[0] * w[0], 0.04492, 1e-5);  // corner
}

TEST(GaussianSmooth, RejectsMapsTooSmallToReflect) {
  Tensor x = case_input({1, 1, 5}, 1), y = case_input({1, 1, 5}, 2);
  const Status st = kernels::gaussian_smooth(x, {}, y);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("needs H and W > 1"), std::string::npos) << st.message();
}

TEST(TimestepEmbedding, SdLayoutIsCosThenSin) {
  Tensor t = Tensor::empty({1}, DType::kF32).value();
  t.data<float>()[0] = 0.0f;
  Tensor e = Tensor::empty({1, 320}, DType::kF32).value();
  ASSERT_TRUE(kernels::timestep_embedding(t, {}, e).is_ok());
  EXPECT_EQ(e.data<float>()[0], 1.0f);    // cos(0)
  EXPECT_EQ(e.data<float>()[160], 0.0f);  // sin(0)
}

}  // namespace
}  // namespace grasprt::testing

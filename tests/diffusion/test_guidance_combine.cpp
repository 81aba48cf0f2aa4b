#include <gtest/gtest.h>

#include <cmath>

#include "engine/rng.hpp"
#include "models/diffusion/guidance_combine.hpp"

namespace grasprt::diffusion {
namespace {

std::vector<float> normal(size_t n, uint64_t seed) {
  std::vector<float> v(n);
  Philox(seed).fill_normal(v.data(), n);
  return v;
}

TEST(GuidanceCombine, TextCfgMatchesFormulaInDouble) {
  const auto u = normal(1000, 1), t = normal(1000, 2);
  std::vector<float> out(1000);
  ASSERT_TRUE(combine_text_guidance(u, t, 7.5f, out).is_ok());
  for (size_t i = 0; i < out.size(); ++i) {
    const double want = static_cast<double>(u[i]) + 7.5 * (static_cast<double>(t[i]) - u[i]);
    ASSERT_NEAR(out[i], want, 4e-6 * (1 + std::fabs(want)));
  }
  // Each operation rounded on its own, as PyTorch computes it (no fused multiply-add).
  for (size_t i = 0; i < out.size(); ++i) {
    volatile float d = t[i] - u[i];
    volatile float sd = 7.5f * d;
    const float want = u[i] + sd;
    ASSERT_EQ(out[i], want) << i;
  }
  // scale 1 gives the text branch exactly; scale 0 the unconditional one.
  ASSERT_TRUE(combine_text_guidance(u, t, 0.0f, out).is_ok());
  EXPECT_EQ(out, u);
  // in place
  std::vector<float> io = u;
  ASSERT_TRUE(combine_text_guidance(io, t, 2.0f, io).is_ok());
  EXPECT_FLOAT_EQ(io[3], u[3] + 2.0f * (t[3] - u[3]));
}

TEST(GuidanceCombine, Pix2PixThreeWay) {
  const auto t = normal(500, 3), im = normal(500, 4), u = normal(500, 5);
  std::vector<float> out(500);
  ASSERT_TRUE(combine_pix2pix_guidance(t, im, u, 7.5f, 1.5f, out).is_ok());
  for (size_t i = 0; i < out.size(); ++i) {
    const double want = u[i] + 7.5 * (static_cast<double>(t[i]) - im[i]) +
                        1.5 * (static_cast<double>(im[i]) - u[i]);
    ASSERT_NEAR(out[i], want, 4e-6 * (1 + std::fabs(want)));
  }
  // image_scale 1 reduces to text CFG between the text and image-only branches.
  std::vector<float> cfg(500);
  ASSERT_TRUE(combine_pix2pix_guidance(t, im, u, 3.0f, 1.0f, out).is_ok());
  ASSERT_TRUE(combine_text_guidance(im, t, 3.0f, cfg).is_ok());
  for (size_t i = 0; i < out.size(); ++i)
    ASSERT_NEAR(out[i], cfg[i], 2e-6 * (1 + std::fabs(cfg[i])));
  EXPECT_TRUE(pix2pix_guidance_active(7.5f, 1.0f));
  EXPECT_FALSE(pix2pix_guidance_active(1.0f, 1.5f));
  EXPECT_FALSE(text_guidance_active(1.0f));
}

TEST(GuidanceCombine, RejectsSizeMismatch) {
  std::vector<float> a(4), b(5), out(4);
  EXPECT_EQ(combine_text_guidance(a, b, 2.0f, out).code(), ErrorCode::kShapeMismatch);
  EXPECT_EQ(combine_pix2pix_guidance(a, a, b, 2.0f, 1.5f, out).code(), ErrorCode::kShapeMismatch);
}

}  // namespace
}  // namespace grasprt::diffusion

// Classifier-free guidance inside the DDIM run (text CFG and the
// InstructPix2Pix three-way form, combined with the attention-guided steps)
// against the PyTorch oracle (tools/reference/guidance.guided_ddim, float64)
// on the shared diffusers U-Net with the same injected initial latent. 6
// DDIM steps (guided at 0 and 3) keep the float64 oracle fast.
#include <gtest/gtest.h>

#include <filesystem>

#include "models/diffusion/ddim_config.hpp"
#include "models/diffusion/ddim_sampler.hpp"
#include "tests/models/models_test_util.hpp"

namespace grasprt::testing {
namespace {

constexpr int kSteps = 6;

struct CfgCase {
  float scale, image_scale;
  bool guided;
};

void run_case(const CfgCase& c) {
  ASSERT_TRUE(have_torch());
  static weights::WeightsFile file = weights::WeightsFile::open(reference_unet_grw()).value();
  static auto unet = diffusion::UNet2DConditionModel::load(file, "unet");
  ASSERT_TRUE(unet.is_ok()) << unet.status().to_string();
  const nlohmann::json meta = load_json(kDiffusersRef + "meta.json");
  auto cfg = diffusion::parse_ddim_config(meta["ddim"].dump());
  ASSERT_TRUE(cfg.is_ok());
  auto sched = diffusion::DdimScheduler::create(cfg.value(), kSteps);
  ASSERT_TRUE(sched.is_ok());
  const Tensor z0 = load_npy_f32(kDiffusersRef + "ddim_init_latent.npy");
  const Tensor cond = load_npy_f32(kDiffusersRef + "fwd_cond.npy");
  const Tensor ctx = load_npy_f32(kDiffusersRef + "fwd_context.npy");
  const Tensor uncond = random_tensor(ctx.shape(), 77);
  // Not temp_dir(): that would wipe this test's folder, where
  // reference_unet_grw() may just have written the model.
  const std::string dir = reference_unet_grw() + ".cfg_" + std::to_string(c.image_scale);
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(write_npy(dir + "/uncond_context.npy", uncond).is_ok());
  std::string out;
  const int rc =
      run_python("tests/models/cfg_run_oracle.py",
                 {kDiffusersRef, dir, std::to_string(c.scale), std::to_string(c.image_scale),
                  std::to_string(kSteps), c.guided ? "0,3" : "none"},
                 &out);
  ASSERT_EQ(rc, 0) << out;
  diffusion::GuidanceSpec spec;
  spec.key_tokens = meta["key_tokens"].get<std::vector<int>>();
  spec.corner_cells = meta["corner_cells"].get<std::vector<int>>();
  spec.steps = {0, 3};
  spec.loss.lambda = meta["lam"].get<double>();
  diffusion::DdimRunOptions opt;
  opt.guidance = c.guided ? &spec : nullptr;
  opt.guidance_scale = c.scale;
  opt.image_guidance_scale = c.image_scale;
  opt.uncond_context = &uncond;
  auto z = diffusion::ddim_run(*unet.value(), sched.value(), z0, cond, ctx, opt);
  ASSERT_TRUE(z.is_ok()) << z.status().to_string();
  diffusion::DdimRunOptions plain = opt;
  plain.guidance_scale = 1.0f;
  auto z_plain = diffusion::ddim_run(*unet.value(), sched.value(), z0, cond, ctx, plain);
  ASSERT_TRUE(z_plain.is_ok());
  const double err = rel_l2(z.value(), read_npy(dir + "/final.npy").value());
  const double effect = rel_l2(z.value(), z_plain.value());
  std::printf("CFG %.2f / image %.2f%s: rel L2 vs oracle %.3g; vs the run without CFG %.3g\n",
              c.scale, c.image_scale, c.guided ? " + attention guidance" : "", err, effect);
  EXPECT_LE(err, 1e-5);
  EXPECT_GE(effect, 100 * 1e-5);  // CFG changes the result far beyond the tolerance
}

TEST(CfgRun, TextCfgWithAttentionGuidanceMatchesOracle) {
  run_case({3.0f, 1.0f, true});
}

TEST(CfgRun, Pix2PixThreeWayMatchesOracle) {
  run_case({3.0f, 1.5f, false});
}

TEST(CfgRun, RejectsMissingUncondContextAndLowImageScale) {
  diffusion::DdimRunOptions o;
  o.guidance_scale = 2.0f;
  auto m = diffusion::cfg_mode(o, true);
  ASSERT_FALSE(m.is_ok());
  EXPECT_NE(m.status().message().find("unconditional text context"), std::string::npos);
  const Tensor u = random_tensor(Shape{1, 4, 8}, 1);
  o.uncond_context = &u;
  o.image_guidance_scale = 0.5f;
  m = diffusion::cfg_mode(o, true);
  ASSERT_FALSE(m.is_ok());
  EXPECT_EQ(m.status().code(), ErrorCode::kInvalidArgument);
  o.image_guidance_scale = 1.0f;
  EXPECT_EQ(diffusion::cfg_mode(o, true).value(), diffusion::CfgMode::kText);
  o.image_guidance_scale = 1.5f;
  EXPECT_EQ(diffusion::cfg_mode(o, true).value(), diffusion::CfgMode::kPix2Pix);
  EXPECT_EQ(diffusion::cfg_mode(o, false).value(), diffusion::CfgMode::kText);
  o.guidance_scale = 1.0f;
  EXPECT_EQ(diffusion::cfg_mode(o, true).value(), diffusion::CfgMode::kNone);
}

}  // namespace
}  // namespace grasprt::testing

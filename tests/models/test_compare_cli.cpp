// `grasprt compare` end to end on the shared diffusers reference: the CLI's
// U-Net output and guidance gradient equal the reference, and bad inputs
// fail with a message naming what is wrong.
#include <gtest/gtest.h>

#include <fstream>

#include "tests/models/models_test_util.hpp"

namespace grasprt::testing {
namespace {

std::string cli() {
  return GRASPRT_CLI;
}

TEST(CompareCli, UNetAndGuidanceGradMatchDiffusers) {
  const std::string dir = temp_dir();
  const std::string base = cli() + " compare --weights " + reference_unet_grw() + " --out-dir " +
                           dir + " --latent " + kDiffusersRef + "fwd_latent.npy --cond " +
                           kDiffusersRef + "fwd_cond.npy --context " + kDiffusersRef +
                           "fwd_context.npy";
  std::string out;
  ASSERT_EQ(run_command(base + " unet --timestep 333 2>&1", &out), 0) << out;
  const double e = rel_l2(read_npy(dir + "/eps.npy").value(),
                          read_npy(kDiffusersRef + "fwd_eps_f64.npy").value());
  EXPECT_LE(e, 1e-5);
  // The step-0 gradient of the reference's guided run, at its initial latent.
  const std::string g = cli() + " compare guidance-grad --weights " + reference_unet_grw() +
                        " --out-dir " + dir + " --latent " + kDiffusersRef +
                        "ddim_init_latent.npy --cond " + kDiffusersRef + "fwd_cond.npy --context " +
                        kDiffusersRef + "fwd_context.npy --timestep 981 --key-tokens 1,3,4,9 " +
                        "--corner-cells 0,37,128,255 --lambda 0.6 2>&1";
  ASSERT_EQ(run_command(g, &out), 0) << out;
  const double eg = rel_l2(read_npy(dir + "/grad.npy").value(),
                           read_npy(kDiffusersRef + "guided_step00_grad_f64.npy").value());
  EXPECT_LE(eg, 1e-4);
  const nlohmann::json loss = load_json(dir + "/loss.json");
  const double want = load_json(kDiffusersRef + "meta.json")["steps"][0]["L"].get<double>();
  EXPECT_NEAR(loss["L"].get<double>(), want, 1e-5 * want);
  EXPECT_EQ(loss["layers_cross"].get<int>(), 5);
}

TEST(CompareCli, BadInputsAreNamed) {
  const std::string dir = temp_dir();
  std::string out;
  const std::string base =
      cli() + " compare unet --weights " + reference_unet_grw() + " --out-dir " + dir;
  EXPECT_NE(
      run_command(base + " --context " + kDiffusersRef + "fwd_context.npy --timestep 1 2>&1", &out),
      0);
  EXPECT_NE(out.find("--latent"), std::string::npos) << out;
  // The latent alone (4 channels) where the U-Net wants 8.
  EXPECT_NE(run_command(base + " --latent " + kDiffusersRef + "fwd_latent.npy --context " +
                            kDiffusersRef + "fwd_context.npy --timestep 1 2>&1",
                        &out),
            0);
  EXPECT_NE(out.find("U-Net sample must be"), std::string::npos) << out;
  EXPECT_NE(
      run_command(cli() + " compare ddim --weights " + reference_unet_grw() + " --out-dir " + dir +
                      " --latent " + kDiffusersRef + "fwd_latent.npy --cond " + kDiffusersRef +
                      "fwd_cond.npy --context " + kDiffusersRef + "fwd_context.npy 2>&1",
                  &out),
      0);
  EXPECT_NE(out.find("scheduler.config"), std::string::npos) << out;
}

}  // namespace
}  // namespace grasprt::testing

namespace grasprt::testing {
namespace {

TEST(GraspSketchCli, WritesSketchAndMapsAndRejectsEmptyPrompt) {
  const std::string dir = temp_dir();
  std::string out;
  ASSERT_EQ(run_command(std::string(GRASPRT_CLI) + " grasp-sketch --sample --steps 21 --out-dir " +
                            dir + " 2>&1",
                        &out),
            0)
      << out;
  EXPECT_NE(out.find("seeded random weights"), std::string::npos) << out;
  for (const char* f : {"grasp_sketch.png", "object_sketch.png", "summary.json"})
    EXPECT_TRUE(std::ifstream(dir + "/" + f).good()) << f;
  const nlohmann::json s = load_json(dir + "/summary.json");
  ASSERT_EQ(s["steps"].size(), 3u);
  ASSERT_FALSE(s["key_tokens"].empty());
  const int tok = s["key_tokens"][0].get<int>();
  EXPECT_TRUE(std::ifstream(dir + "/attention_token_" + std::to_string(tok) + ".png").good());
  EXPECT_NE(run_command(std::string(GRASPRT_CLI) +
                            " grasp-sketch --sample --instruction ' ' --out-dir " + dir + " 2>&1",
                        &out),
            0);
  EXPECT_NE(out.find("empty"), std::string::npos) << out;
}

}  // namespace
}  // namespace grasprt::testing

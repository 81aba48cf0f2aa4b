// Keeps the PyTorch oracle honest: the plain-PyTorch U-Net / DDIM / guidance
// in tools/reference must reproduce the real diffusers outputs in
// shared/reference/diffusers (one forward, a 50-step DDIM run, the guided
// run's losses, gradients and final latent), and pass its self-checks.
#include <gtest/gtest.h>

#include "tests/diffusion/diffusion_test_util.hpp"

namespace grasprt::diffusion {
namespace {

TEST(ReferenceOracle, ReproducesRealDiffusersOutputs) {
  ASSERT_TRUE(grasprt::testing::have_torch()) << "Debian python3-torch is required";
  std::string out;
  const int rc = grasprt::testing::run_python("tools/reference/verify_diffusers.py",
                                              {testutil::shared_reference_dir()}, &out);
  std::printf("%s", out.c_str());
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("ok   guided 50-step rel L2 vs guided_final_f64"), std::string::npos) << out;
}

TEST(ReferenceOracle, SelfChecks) {
  ASSERT_TRUE(grasprt::testing::have_torch()) << "Debian python3-torch is required";
  std::string out;
  const int rc = grasprt::testing::run_python("tools/reference/selftest.py", {}, &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_EQ(out.find("FAIL"), std::string::npos) << out;
}

}  // namespace
}  // namespace grasprt::diffusion

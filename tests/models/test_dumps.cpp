// Named intermediates (`grasprt compare --dump`, models/diffusion/dump_sink.hpp):
// the listing, the unknown-name error, a dumped per-step latent against the
// run's trajectory, and dumping leaving every result bit-identical (CLI
// output files and the planned U-Net path). The per-module values against
// the PyTorch oracle's forward hooks are in test_model_oracles.cpp.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "models/diffusion/dump_sink.hpp"
#include "models/diffusion/unet2d_condition.hpp"
#include "tests/models/models_test_util.hpp"

namespace grasprt::testing {
namespace {

std::string file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool bit_equal(const Tensor& a, const Tensor& b) {
  return a.shape() == b.shape() && a.dtype() == b.dtype() &&
         std::memcmp(a.raw(), b.raw(), a.nbytes()) == 0;
}

const std::string& unet_base() {
  static const std::string s =
      std::string(GRASPRT_CLI) + " compare unet --weights " + reference_unet_grw();
  return s;
}

TEST(Dumps, ListContainsTheModuleTreeAndUnknownNamesAreRefused) {
  std::string out;  // (unet_base() converts the reference before temp_dir() below)
  ASSERT_EQ(run_command(unet_base() + " --list-dumps 2>&1", &out), 0) << out;
  out = "\n" + out;
  for (const char* n :
       {"conv_in\n", "time_embedding\n", "down_blocks.0.resnets.1\n", "down_blocks.1.resnets.0\n",
        "down_blocks.0.attentions.1\n", "down_blocks.0.attentions.1.transformer_blocks.0\n",
        "down_blocks.0.attentions.1.transformer_blocks.0.attn1\n",
        "down_blocks.0.attentions.1.transformer_blocks.0.attn2.probs\n",
        "down_blocks.1.downsamplers.0\n", "mid_block.attentions.0\n", "mid_block\n",
        "up_blocks.1.upsamplers.0\n", "up_blocks.2.attentions.2\n", "conv_out\n"})
    EXPECT_NE(out.find(std::string("\n") + n), std::string::npos) << n << "\n" << out;
  // The last level has no downsampler, the last up block no upsampler.
  EXPECT_EQ(out.find("down_blocks.2.downsamplers"), std::string::npos);
  EXPECT_EQ(out.find("up_blocks.2.upsamplers"), std::string::npos);

  const std::string dir = temp_dir();
  ASSERT_NE(run_command(unet_base() + " --out-dir " + dir + " --latent " + kDiffusersRef +
                            "fwd_latent.npy --cond " + kDiffusersRef + "fwd_cond.npy --context " +
                            kDiffusersRef + "fwd_context.npy --timestep 333" +
                            " --dump conv_in,down_blocks.0.resnet.1 2>&1",
                        &out),
            0);
  EXPECT_NE(
      out.find("unknown dump name 'down_blocks.0.resnet.1' (nearest: down_blocks.0.resnets.1"),
      std::string::npos)
      << out;
  EXPECT_FALSE(std::ifstream(dir + "/eps.npy").good()) << "nothing runs with a bad name";
}

TEST(Dumps, UNetDumpsLeaveTheOutputBitIdentical) {
  const std::string base = unet_base();  // converts the reference first (it uses temp_dir())
  const std::string tmp = temp_dir(), plain = tmp + "/plain", dumped = tmp + "/dumped";
  std::filesystem::create_directories(plain);
  std::filesystem::create_directories(dumped);
  const std::string in = " --latent " + kDiffusersRef + "fwd_latent.npy --cond " + kDiffusersRef +
                         "fwd_cond.npy --context " + kDiffusersRef +
                         "fwd_context.npy --timestep 333";
  std::string out;
  ASSERT_EQ(run_command(base + " --out-dir " + plain + in + " 2>&1", &out), 0) << out;
  const std::string names =
      "conv_in,down_blocks.0.attentions.1.transformer_blocks.0.attn2.probs,mid_block,"
      "up_blocks.1.upsamplers.0";
  ASSERT_EQ(run_command(base + " --out-dir " + dumped + in + " --dump " + names + " 2>&1", &out), 0)
      << out;
  EXPECT_EQ(file_bytes(plain + "/eps.npy"), file_bytes(dumped + "/eps.npy"));
  const Tensor probs =
      load_npy_f32(dumped + "/down_blocks.0.attentions.1.transformer_blocks.0.attn2.probs.npy");
  ASSERT_EQ(probs.rank(), 3);
  EXPECT_EQ(probs.dim(1), 256);  // 16 x 16 queries
  double row = 0;
  for (int64_t k = 0; k < probs.dim(2); ++k) row += probs.data<float>()[k];
  EXPECT_NEAR(row, 1.0, 1e-5);  // a probability row
  const Tensor up = load_npy_f32(dumped + "/up_blocks.1.upsamplers.0.npy");
  EXPECT_EQ(up.dim(2), 16);
}

TEST(Dumps, StepLatentEqualsTheTrajectory) {
  const std::string grw = reference_unet_grw();  // before temp_dir(): it uses it once
  const std::string dir = temp_dir();
  const std::string sched = dir + "/scheduler.json";
  std::ofstream(sched) << load_json(kDiffusersRef + "meta.json")["ddim"].dump();
  const std::string cmd =
      std::string(GRASPRT_CLI) + " compare guided-ddim --weights " + grw + " --out-dir " + dir +
      " --latent " + kDiffusersRef + "ddim_init_latent.npy --cond " + kDiffusersRef +
      "fwd_cond.npy --context " + kDiffusersRef + "fwd_context.npy --scheduler-config " + sched +
      " --steps 4 --guided-steps 1 --key-tokens 1,3 --corner-cells 0,37";
  std::string out;
  ASSERT_EQ(run_command(cmd + " --list-dumps 2>&1", &out), 0) << out;
  out = "\n" + out;
  EXPECT_NE(out.find("\nstep.1.grad\n"), std::string::npos) << out;
  EXPECT_NE(out.find("\nstep.3.latent\n"), std::string::npos) << out;
  EXPECT_EQ(out.find("step.0.grad"), std::string::npos) << out;
  EXPECT_EQ(out.find("step.4."), std::string::npos) << out;
  ASSERT_EQ(run_command(cmd + " --dump step.2.latent,step.2.noise_pred,step.1.grad,step.1.loss " +
                            "--dump-dir " + dir + "/d 2>&1",
                        &out),
            0)
      << out;
  const Tensor traj = load_npy_f32(dir + "/trajectory.npy");
  const Tensor lat = load_npy_f32(dir + "/d/step.2.latent.npy");
  ASSERT_EQ(traj.dim(0), 4);
  ASSERT_EQ(lat.numel() * 4, traj.numel());
  EXPECT_EQ(std::memcmp(traj.data<float>() + 2 * lat.numel(), lat.data<float>(),
                        static_cast<size_t>(lat.numel()) * sizeof(float)),
            0);
  EXPECT_TRUE(
      bit_equal(load_npy_f32(dir + "/d/step.1.grad.npy"), load_npy_f32(dir + "/grad_step01.npy")));
  const nlohmann::json g = load_json(dir + "/guidance.json");
  const Tensor loss = read_npy(dir + "/d/step.1.loss.npy").value();
  ASSERT_EQ(loss.numel(), 3);
  EXPECT_EQ(loss.data<double>()[0], g["steps"][0]["L"].get<double>());
  EXPECT_EQ(load_npy_f32(dir + "/d/step.2.noise_pred.npy").numel(), lat.numel());
}

TEST(Dumps, PlannedForwardUnchangedByAnEarlierDumpedPass) {
  auto f = weights::WeightsFile::open(reference_unet_grw());
  ASSERT_TRUE(f.is_ok()) << f.status().to_string();
  auto unet = diffusion::UNet2DConditionModel::load(f.value(), "unet");
  ASSERT_TRUE(unet.is_ok()) << unet.status().to_string();
  const Tensor sample = random_tensor(Shape{1, 8, 16, 16}, 21);
  const Tensor ctx = random_tensor(Shape{1, 77, 24}, 22);
  diffusion::DumpSink list = diffusion::DumpSink::listing();
  ASSERT_TRUE((*unet)->forward(sample, 500, ctx, &list).is_ok());
  diffusion::DumpSink all(list.offered());  // every name, probabilities included
  auto dumped = (*unet)->forward(sample, 500, ctx, &all);
  ASSERT_TRUE(dumped.is_ok()) << dumped.status().to_string();
  EXPECT_TRUE(all.missing().empty());
  EXPECT_EQ(all.kept().size(), list.offered().size());
  diffusion::UNetMemory mem;
  Tensor planned = Tensor::empty(dumped->shape(), DType::kF32).value();
  for (int pass = 0; pass < 2; ++pass) {
    ASSERT_TRUE((*unet)->forward(sample, 500, ctx, mem, planned).is_ok());
    EXPECT_TRUE(bit_equal(planned, dumped.value())) << "pass " << pass;
  }
  // The sink kept the conv_out value the pass returned.
  EXPECT_TRUE(bit_equal(all.kept().at("conv_out"), dumped.value()));
}

}  // namespace
}  // namespace grasprt::testing

// `grasprt grasp-sketch` in latent (VAE) mode on the tiny seeded-random latent
// model of `grasprt make-sample --diffusion latent`: the CLI writes the image;
// the sketch's encoded condition equals the PyTorch oracle's VAE latent mean
// (unscaled, InstructPix2Pix); the written image is our VAE decode of the
// run's dumped final latent; a wrongly sized sketch is resized with a note.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "models/diffusion/model_params.hpp"
#include "tests/models/models_test_util.hpp"

namespace grasprt::testing {
namespace {

std::string cli() {
  return GRASPRT_CLI;
}

// The VAE's tensors as OUT/weights/<name>.npy and its config as OUT/config.json,
// for the oracle (tests/models/model_oracle.py vae-npy).
void export_vae(const std::string& grw, const std::string& out) {
  auto f = weights::WeightsFile::open(grw);
  ASSERT_TRUE(f.is_ok()) << f.status().to_string();
  std::filesystem::create_directories(out + "/weights");
  int n = 0;
  for (const auto& t : f->tensors()) {
    if (t.name.rfind("vae.", 0) != 0) continue;
    auto v = f->get(t.name);
    ASSERT_TRUE(v.is_ok());
    ASSERT_TRUE(write_npy(out + "/weights/" + t.name.substr(4) + ".npy", v.value()).is_ok());
    ++n;
  }
  EXPECT_GT(n, 20);
  auto cfg = diffusion::config_json_from_metadata(f.value(), "vae");
  ASSERT_TRUE(cfg.is_ok()) << cfg.status().to_string();
  std::ofstream(out + "/config.json") << cfg.value();
}

TEST(LatentGraspSketch, EncodesDecodesAndResizesTheSketch) {
  ASSERT_TRUE(have_torch());
  const std::string dir = temp_dir();
  const std::string model = dir + "/latent.grw";
  std::string out;
  ASSERT_EQ(
      run_command(cli() + " make-sample --diffusion latent --seed 5 -o " + model + " 2>&1", &out),
      0)
      << out;
  // A 48x40 sketch (not the model's 32x32, not square).
  cv::Mat sk = cv::imread(std::string(GRASPRT_SOURCE_DIR) + "/models/data/sample_mug_sketch.png",
                          cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(sk.empty());
  cv::Mat small;
  cv::resize(sk, small, cv::Size(48, 40), 0, 0, cv::INTER_AREA);
  ASSERT_TRUE(cv::imwrite(dir + "/sketch.png", small));
  const std::string run = cli() + " grasp-sketch --weights " + model + " --sketch " + dir +
                          "/sketch.png --steps 3 --out-dir " + dir + "/out";
  ASSERT_EQ(run_command(run + " --dump vae_input,condition,step.2.latent,decoded,image " +
                            "--dump-dir " + dir + "/d 2>&1",
                        &out),
            0)
      << out;
  EXPECT_NE(out.find("latent (VAE)"), std::string::npos) << out;
  EXPECT_NE(out.find("sketch is 48x40, resized to 256x256"), std::string::npos) << out;
  const nlohmann::json s = load_json(dir + "/out/summary.json");
  EXPECT_EQ(s["mode"], "latent");
  EXPECT_EQ(s["pixel_size"], 32);
  EXPECT_EQ(s["unet_size"], 16);
  ASSERT_EQ(s["steps"].size(), 1u);  // guided step 0 (10 and 20 are past the run)
  EXPECT_NE(s["sketch_note"].get<std::string>().find("48x40"), std::string::npos);

  // The condition is the VAE latent mean of the [-1, 1] sketch, not scaled.
  const Tensor cond = load_npy_f32(dir + "/d/condition.npy");
  ASSERT_EQ(cond.shape(), (Shape{1, 4, 16, 16}));
  const Tensor x = load_npy_f32(dir + "/d/vae_input.npy");
  ASSERT_EQ(x.shape(), (Shape{1, 3, 32, 32}));
  export_vae(model, dir + "/oracle");
  ASSERT_TRUE(write_npy(dir + "/oracle/image.npy", x).is_ok());
  ASSERT_EQ(run_python("tests/models/model_oracle.py",
                       {"vae-npy", dir + "/oracle/config.json", "0", dir + "/oracle"}, &out),
            0)
      << out;
  const double ec = rel_l2(cond, read_npy(dir + "/oracle/mean.npy").value());
  std::printf("latent mode: encoded condition vs oracle VAE mean: rel L2 %.3g\n", ec);
  EXPECT_LE(ec, 1e-5);

  // The image is our decode of the dumped final latent, clamp(x/2 + 0.5, 0, 1).
  ASSERT_EQ(run_command(cli() + " compare vae-decode --weights " + model + " --latent " + dir +
                            "/d/step.2.latent.npy --out-dir " + dir + " 2>&1",
                        &out),
            0)
      << out;
  const Tensor dec = load_npy_f32(dir + "/image.npy");
  const Tensor dumped = load_npy_f32(dir + "/d/decoded.npy");
  ASSERT_EQ(dec.shape(), (Shape{1, 3, 32, 32}));
  ASSERT_EQ(dec.shape(), dumped.shape());
  EXPECT_EQ(std::memcmp(dec.raw(), dumped.raw(), dec.nbytes()), 0);
  const Tensor img = load_npy_f32(dir + "/d/image.npy");
  cv::Mat png = cv::imread(dir + "/out/grasp_sketch.png", cv::IMREAD_COLOR);
  ASSERT_EQ(png.rows, 256);
  ASSERT_EQ(png.channels(), 3);
  int bad = 0;
  double spread = 0;
  for (int c = 0; c < 3; ++c)
    for (int i = 0; i < 32 * 32; ++i) {
      const float v = std::clamp(dec.data<float>()[c * 1024 + i] * 0.5f + 0.5f, 0.0f, 1.0f);
      bad += v != img.data<float>()[c * 1024 + i];
      const int y = i / 32, xx = i % 32;
      const int want = static_cast<int>(v * 255.0f + 0.5f);
      bad += png.at<cv::Vec3b>(y * 8 + 3, xx * 8 + 5)[2 - c] != want;
      spread += std::abs(v - 0.5f);
    }
  EXPECT_EQ(bad, 0);
  EXPECT_GT(spread, 1.0);  // not a constant picture
}

TEST(LatentGraspSketch, PixelModelFileRunsWithoutVae) {
  const std::string dir = temp_dir();
  std::string out;
  ASSERT_EQ(run_command(cli() + " make-sample --diffusion pixel -o " + dir + "/p.grw 2>&1", &out),
            0)
      << out;
  ASSERT_EQ(run_command(cli() + " grasp-sketch --sample --weights " + dir + "/p.grw --steps 2 " +
                            "--out-dir " + dir + " 2>&1",
                        &out),
            0)
      << out;
  EXPECT_EQ(load_json(dir + "/summary.json")["mode"], "pixel");
  EXPECT_NE(run_command(cli() + " make-sample --diffusion cloud -o " + dir + "/x.grw 2>&1", &out),
            0);
  EXPECT_NE(out.find("pixel or latent"), std::string::npos) << out;
  EXPECT_NE(run_command(cli() + " grasp-sketch --sample --weights " + dir + "/p.grw --steps 2 " +
                            "--dump step.1.latnt --out-dir " + dir + " 2>&1",
                        &out),
            0);
  EXPECT_NE(out.find("unknown dump name 'step.1.latnt' (nearest: step.1.latent"), std::string::npos)
      << out;
}

}  // namespace
}  // namespace grasprt::testing

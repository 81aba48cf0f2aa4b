#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "models/diffusion/object_sketch.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt::diffusion {
namespace {

const std::string kCli = GRASPRT_CLI;
const std::string kSrc = GRASPRT_SOURCE_DIR;

TEST(Cli, SketchOfTheSampleMug) {
  const std::string dir = grasprt::testing::temp_dir();
  std::string out;
  const int rc = grasprt::testing::run_command(kCli + " sketch " + kSrc +
                                                   "/models/data/sample_mug.png --out " + dir +
                                                   "/s.png --corners-out " + dir + "/c.json",
                                               &out);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("corner cells:"), std::string::npos) << out;
  auto made = read_image(dir + "/s.png");
  auto shipped = read_image(kSrc + "/models/data/sample_mug_sketch.png");
  ASSERT_TRUE(made.is_ok());
  ASSERT_TRUE(shipped.is_ok());
  EXPECT_EQ(cv::countNonZero(*made != *shipped), 0);
  std::ifstream f(dir + "/c.json");
  const auto j = nlohmann::json::parse(f);
  EXPECT_GE(j["cells"].size(), 4u);
  EXPECT_EQ(j["points"].size(), 8u);
}

TEST(Cli, SketchErrorsAreClear) {
  const std::string dir = grasprt::testing::temp_dir();
  std::string out;
  EXPECT_EQ(grasprt::testing::run_command(kCli + " sketch /nonexistent.png --out " + dir + "/s.png",
                                          &out),
            1);
  EXPECT_NE(out.find("does not exist"), std::string::npos) << out;
  EXPECT_EQ(grasprt::testing::run_command(kCli + " sketch --sample", &out), 2);
  EXPECT_NE(out.find("--out"), std::string::npos) << out;
  EXPECT_EQ(grasprt::testing::run_command(
                kCli + " sketch --sample --out " + dir + "/s.png --blur 2", &out),
            2);
  EXPECT_NE(out.find("blur_kernel"), std::string::npos) << out;
  std::ofstream(dir + "/bad.png") << "not a png";
  EXPECT_EQ(grasprt::testing::run_command(
                kCli + " sketch " + dir + "/bad.png --out " + dir + "/s.png", &out),
            1);
  EXPECT_NE(out.find("could not be decoded"), std::string::npos) << out;
  EXPECT_FALSE(std::filesystem::exists(dir + "/s.png"));
}

TEST(Cli, InstructionPrintsSlotsAndKeyTokens) {
  const std::string data = kSrc + "/tests/diffusion/data/";
  std::string prompt;
  std::ifstream pf(kSrc + "/models/data/sample_instruction.txt");
  std::getline(pf, prompt);
  std::string out;
  const int rc =
      grasprt::testing::run_command(kCli + " instruction \"" + prompt + "\" --vocab " + data +
                                        "bpe_vocab.txt --merges " + data + "bpe_merges.txt",
                                    &out);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("template: 5"), std::string::npos) << out;
  EXPECT_NE(out.find("object: \"mug\""), std::string::npos) << out;
  EXPECT_NE(out.find("orientation: \"upper right\""), std::string::npos) << out;
  EXPECT_NE(out.find("key tokens: 4 "), std::string::npos) << out;  // BOS please grasp the [mug]
  EXPECT_EQ(grasprt::testing::run_command(
                kCli + " instruction \"\" --vocab " + data + "word_vocab.txt", &out),
            2);
  EXPECT_NE(out.find("empty prompt"), std::string::npos) << out;
  EXPECT_EQ(grasprt::testing::run_command(
                kCli + " instruction \"hello\" --vocab " + data + "word_vocab.txt", &out),
            1);
  EXPECT_NE(out.find("unknown word 'hello'"), std::string::npos) << out;
}

}  // namespace
}  // namespace grasprt::diffusion

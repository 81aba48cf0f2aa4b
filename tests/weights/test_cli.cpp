// The weights sub-commands of the `grasprt` CLI, run as a user would.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/common/test_util.hpp"
#include "weights/reader.hpp"

namespace grasprt::weights {
namespace {

using grasprt::testing::run_command;

int cli(const std::string& args, std::string* out) {
  return run_command(std::string(GRASPRT_CLI) + " " + args, out);
}

void flip_byte(const std::string& path, uint64_t at) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(static_cast<std::streamoff>(at));
  char c = 0;
  f.read(&c, 1);
  c = static_cast<char>(c ^ 0x01);
  f.seekp(static_cast<std::streamoff>(at));
  f.write(&c, 1);
}

TEST(WeightsCli, MakeSampleInspectVerify) {
  const std::string dir = grasprt::testing::temp_dir();
  const std::string path = dir + "/sample.grw";
  std::string out;
  ASSERT_EQ(cli("make-sample -o " + path, &out), 0) << out;
  ASSERT_EQ(cli("inspect " + path, &out), 0) << out;
  EXPECT_NE(out.find("format: grw 1.0"), std::string::npos) << out;
  EXPECT_NE(out.find("sample.conv.weight"), std::string::npos);
  EXPECT_NE(out.find("bf16"), std::string::npos);
  EXPECT_NE(out.find("tokenizer.vocab"), std::string::npos);
  EXPECT_NE(out.find("checksums: all 5 tensors ok"), std::string::npos) << out;
  ASSERT_EQ(cli("verify " + path, &out), 0) << out;
  EXPECT_NE(out.find(": ok (header and 5 tensors"), std::string::npos) << out;

  ASSERT_EQ(cli("inspect --json " + path + " 2>/dev/null", &out), 0) << out;
  const auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j["format_version"], "1.0");
  EXPECT_EQ(j["tensors"].size(), 5u);
  EXPECT_EQ(j["tensors"][2]["name"], "sample.conv.weight");
  EXPECT_EQ(j["tensors"][2]["dtype"], "bf16");
  EXPECT_EQ(j["tensors"][2]["shape"], nlohmann::json::parse("[4,3,3,3]"));
  EXPECT_EQ(j["tensors"][2]["checksum"], "ok");
  EXPECT_EQ(j["metadata"]["sample.config.hidden_size"]["value"], 16);
  EXPECT_EQ(j["metadata"]["sample.config.hidden_size"]["type"], "i64");
  EXPECT_EQ(j["checksum_mismatches"], 0);
}

TEST(WeightsCli, VerifyNamesTheFailingTensor) {
  const std::string dir = grasprt::testing::temp_dir();
  const std::string path = dir + "/s.grw";
  std::string out;
  ASSERT_EQ(cli("make-sample -o " + path, &out), 0) << out;
  const uint64_t at =
      WeightsFile::open(path).value().find("sample.token_embedding.weight")->offset + 7;
  flip_byte(path, at);
  EXPECT_EQ(cli("verify " + path, &out), 1) << out;
  EXPECT_NE(out.find("tensor 'sample.token_embedding.weight' checksum mismatch"), std::string::npos)
      << out;
  EXPECT_NE(out.find("1 of 5 tensors FAILED"), std::string::npos) << out;
  EXPECT_EQ(cli("inspect " + path, &out), 1) << out;
  EXPECT_NE(out.find("MISMATCH"), std::string::npos) << out;
  EXPECT_EQ(cli("inspect --no-verify " + path, &out), 0) << out;
  flip_byte(path, at);   // restore
  flip_byte(path, 100);  // inside the header
  EXPECT_EQ(cli("verify " + path, &out), 1) << out;
  EXPECT_NE(out.find("header checksum mismatch"), std::string::npos) << out;
}

TEST(WeightsCli, UsageAndMissingFiles) {
  std::string out;
  EXPECT_EQ(cli("verify", &out), 2) << out;
  EXPECT_EQ(cli("inspect", &out), 2) << out;
  EXPECT_EQ(cli("make-sample", &out), 2) << out;
  EXPECT_EQ(cli("convert", &out), 2) << out;
  EXPECT_EQ(cli("verify /nonexistent.grw", &out), 1) << out;
  EXPECT_NE(out.find("not_found"), std::string::npos) << out;
  EXPECT_EQ(cli("verify --bogus x", &out), 2) << out;
  EXPECT_EQ(cli("convert --list-maps", &out), 0) << out;
  EXPECT_NE(out.find("ldm_vae"), std::string::npos) << out;
}

TEST(WeightsCli, ConvertWithPrefixesAndDtype) {
  const std::string dir = grasprt::testing::temp_dir();
  // A 2-tensor safetensors file written by hand.
  const std::string header = R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                             R"("n":{"dtype":"I32","shape":[1],"data_offsets":[8,12]}})";
  std::string file(8, '\0');
  const uint64_t n = header.size();
  std::memcpy(file.data(), &n, 8);
  const float w[2] = {1.5f, -2.25f};
  const int32_t k = 7;
  file += header + std::string(reinterpret_cast<const char*>(w), 8) +
          std::string(reinterpret_cast<const char*>(&k), 4);
  std::ofstream(dir + "/a.safetensors", std::ios::binary) << file;
  std::ofstream(dir + "/cfg.json") << R"({"hidden_size": 8})";
  std::string out;
  ASSERT_EQ(cli("convert enc=" + dir + "/a.safetensors dec=" + dir + "/a.safetensors -o " + dir +
                    "/m.grw --dtype bf16 --config enc=" + dir + "/cfg.json",
                &out),
            0)
      << out;
  EXPECT_NE(out.find("4 tensors (0 renamed, 2 dtype-converted)"), std::string::npos) << out;
  auto f = WeightsFile::open(dir + "/m.grw", {Verify::kOnLoad}).value();
  EXPECT_EQ(f.find("enc.w")->dtype, FileDType::kBF16);
  EXPECT_EQ(f.find("dec.n")->dtype, FileDType::kI32);
  EXPECT_EQ(f.metadata().get<int64_t>("enc.config.hidden_size").value(), 8);
  EXPECT_EQ(cli("convert " + dir + "/a.safetensors -o " + dir + "/x.grw --dtype i8", &out), 2)
      << out;
  EXPECT_EQ(cli("convert " + dir + "/cfg.json -o " + dir + "/x.grw", &out), 1) << out;
  EXPECT_NE(out.find("cfg.json"), std::string::npos) << out;
}

}  // namespace
}  // namespace grasprt::weights

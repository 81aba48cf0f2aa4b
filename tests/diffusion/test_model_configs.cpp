#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "models/diffusion/clip_text_config.hpp"
#include "models/diffusion/unet_config.hpp"
#include "models/diffusion/vae_config.hpp"
#include "tests/diffusion/diffusion_test_util.hpp"

namespace grasprt::diffusion {
namespace {

using SpecMap = std::map<std::string, std::vector<int64_t>>;

SpecMap to_map(const std::vector<TensorSpec>& specs) {
  SpecMap m;
  for (const auto& s : specs)
    EXPECT_TRUE(m.emplace(s.name, s.shape).second) << "duplicate " << s.name;
  return m;
}

std::string read_text(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Names and shapes from a safetensors header (8-byte LE length + JSON).
SpecMap safetensors_specs(const std::string& path) {
  const std::string bytes = read_text(path);
  EXPECT_GT(bytes.size(), 8u);
  uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  const auto header = nlohmann::json::parse(bytes.substr(8, n));
  SpecMap m;
  for (auto it = header.begin(); it != header.end(); ++it) {
    if (it.key() == "__metadata__") continue;
    m[it.key()] = it.value()["shape"].get<std::vector<int64_t>>();
  }
  return m;
}

TEST(UNetConfig, SharedDiffusersConfigGivesTheRealStateDict) {
  const std::string ref = testutil::shared_reference_dir();
  auto c = parse_unet_config(read_text(ref + "/unet_config.json"));
  ASSERT_TRUE(c.is_ok()) << c.status().to_string();
  EXPECT_EQ(c->in_channels, 8);
  EXPECT_EQ(c->num_heads, (std::vector<int>{4, 4, 4}));
  const SpecMap want = safetensors_specs(ref + "/unet.safetensors");
  const SpecMap got = to_map(unet_tensor_specs(*c));
  EXPECT_EQ(got.size(), want.size());
  for (const auto& [name, shape] : want) {
    auto it = got.find(name);
    ASSERT_NE(it, got.end()) << "missing " << name;
    EXPECT_EQ(it->second, shape) << name;
  }
  // README: the 16x16 layers of this config are down_blocks.0 and up_blocks.2 (5 layers).
  const auto g = unet_grid_attention_layers(*c, 16);
  ASSERT_EQ(g.cross_attention.size(), 5u);
  EXPECT_EQ(g.cross_attention[0], "down_blocks.0.attentions.0.transformer_blocks.0.attn2");
  EXPECT_EQ(g.self_attention[4], "up_blocks.2.attentions.2.transformer_blocks.0.attn1");
  EXPECT_EQ(g.heads, std::vector<int>(5, 4));
}

TEST(ModelConfigs, StateDictsMatchThePytorchReferenceModules) {
  const nlohmann::json unet_sd_like = {
      {"in_channels", 8},
      {"block_out_channels", {32, 64, 64, 64}},
      {"layers_per_block", 1},
      {"attention_head_dim", {2, 4, 4, 4}},
      {"transformer_layers_per_block", 2},
      {"cross_attention_dim", 16},
      {"use_linear_projection", true},
      {"norm_num_groups", 8},
      {"sample_size", 64},
  };
  const nlohmann::json unet_mixed = {
      {"block_out_channels", {16, 24, 32}},
      {"down_block_types", {"DownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D"}},
      {"up_block_types", {"CrossAttnUpBlock2D", "CrossAttnUpBlock2D", "UpBlock2D"}},
      {"layers_per_block", {1, 2, 1}},
      {"num_attention_heads", 2},
      {"cross_attention_dim", 12},
      {"norm_num_groups", 8},
      {"sample_size", 32},
      {"downsample_padding", 0},
  };
  const nlohmann::json vae_small = {
      {"block_out_channels", {16, 32}},
      {"down_block_types", {"DownEncoderBlock2D", "DownEncoderBlock2D"}},
      {"up_block_types", {"UpDecoderBlock2D", "UpDecoderBlock2D"}},
      {"norm_num_groups", 8},
      {"layers_per_block", 2}};
  const nlohmann::json vae_noattn = {
      {"block_out_channels", {8, 16, 16}},
      {"down_block_types", {"DownEncoderBlock2D", "DownEncoderBlock2D", "DownEncoderBlock2D"}},
      {"up_block_types", {"UpDecoderBlock2D", "UpDecoderBlock2D", "UpDecoderBlock2D"}},
      {"norm_num_groups", 4},
      {"latent_channels", 3},
      {"mid_block_add_attention", false}};
  const nlohmann::json clip_small = {{"vocab_size", 1000},       {"hidden_size", 32},
                                     {"intermediate_size", 64},  {"num_hidden_layers", 3},
                                     {"num_attention_heads", 4}, {"bos_token_id", 998},
                                     {"eos_token_id", 999}};
  nlohmann::json spec = nlohmann::json::array();
  spec.push_back({{"kind", "unet"}, {"config", unet_sd_like}});
  spec.push_back({{"kind", "unet"}, {"config", unet_mixed}});
  spec.push_back({{"kind", "vae"}, {"config", vae_small}});
  spec.push_back({{"kind", "vae"}, {"config", vae_noattn}});
  spec.push_back({{"kind", "clip"}, {"config", clip_small}});
  const std::string dir = grasprt::testing::temp_dir();
  std::ofstream(dir + "/spec.json") << spec.dump();
  testutil::run_oracle("tests/diffusion/model_specs_reference.py",
                       {dir + "/spec.json", dir + "/out.json"});
  std::ifstream f(dir + "/out.json");
  const auto ref = nlohmann::json::parse(f);
  ASSERT_EQ(ref.size(), spec.size());
  for (size_t i = 0; i < spec.size(); ++i) {
    SCOPED_TRACE("config " + std::to_string(i));
    const std::string kind = spec[i]["kind"];
    const std::string cfg = spec[i]["config"].dump();
    std::vector<TensorSpec> specs;
    if (kind == "unet") {
      auto c = parse_unet_config(cfg);
      ASSERT_TRUE(c.is_ok()) << c.status().to_string();
      specs = unet_tensor_specs(*c);
      const auto g = unet_grid_attention_layers(*c, c->sample_size);
      EXPECT_EQ(g.self_attention, ref[i]["__grid__"]["self"].get<std::vector<std::string>>());
      EXPECT_EQ(g.cross_attention, ref[i]["__grid__"]["cross"].get<std::vector<std::string>>());
    } else if (kind == "vae") {
      auto c = parse_vae_config(cfg);
      ASSERT_TRUE(c.is_ok()) << c.status().to_string();
      specs = vae_tensor_specs(*c);
    } else {
      auto c = parse_clip_text_config(cfg);
      ASSERT_TRUE(c.is_ok()) << c.status().to_string();
      specs = clip_text_tensor_specs(*c);
    }
    const SpecMap got = to_map(specs);
    size_t n_ref = 0;
    for (auto it = ref[i].begin(); it != ref[i].end(); ++it) {
      if (it.key() == "__grid__") continue;
      ++n_ref;
      auto g = got.find(it.key());
      ASSERT_NE(g, got.end()) << "missing " << it.key();
      EXPECT_EQ(g->second, it.value().get<std::vector<int64_t>>()) << it.key();
    }
    EXPECT_EQ(got.size(), n_ref);
  }
}

TEST(ModelConfigs, BadConfigsNameTheProblem) {
  auto r = parse_unet_config(R"({"block_out_channels": [32, 48], "norm_num_groups": 32})");
  EXPECT_EQ(r.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("down_block_types"), std::string::npos)
      << r.status().message();
  r = parse_unet_config(
      R"({"block_out_channels": [33], "down_block_types": ["DownBlock2D"], "up_block_types": ["UpBlock2D"]})");
  EXPECT_NE(r.status().message().find("norm_num_groups"), std::string::npos);
  r = parse_unet_config(R"({"class_embed_type": "timestep"})");
  EXPECT_EQ(r.status().code(), ErrorCode::kUnsupported);
  EXPECT_NE(r.status().message().find("class_embed_type"), std::string::npos);
  r = parse_unet_config(
      R"({"down_block_types": ["SimpleCrossAttnDownBlock2D", "DownBlock2D", "DownBlock2D", "DownBlock2D"]})");
  EXPECT_EQ(r.status().code(), ErrorCode::kUnsupported);
  r = parse_unet_config(R"({"act_fn": "gelu"})");
  EXPECT_EQ(r.status().code(), ErrorCode::kUnsupported);
  r = parse_unet_config(R"({"attention_head_dim": 7})");  // 320 % 7 != 0
  EXPECT_NE(r.status().message().find("head count 7"), std::string::npos);
  r = parse_unet_config(R"({"layers_per_block": "two"})");
  EXPECT_NE(r.status().message().find("layers_per_block"), std::string::npos);
  auto sd = parse_unet_config("{}");  // diffusers defaults = SD 1.x layout with cross dim 1280
  ASSERT_TRUE(sd.is_ok());
  EXPECT_EQ(unet_tensor_specs(*sd).size(), 686u);
  EXPECT_EQ(parse_vae_config(R"({"block_out_channels": [64, 30]})").status().code(),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(
      parse_vae_config(R"({"down_block_types": ["DownEncoderBlock2D", "X"]})").status().code(),
      ErrorCode::kInvalidArgument);
  EXPECT_EQ(parse_clip_text_config(R"({"hidden_act": "relu"})").status().code(),
            ErrorCode::kUnsupported);
  auto cl = parse_clip_text_config(R"({"hidden_size": 30, "num_attention_heads": 4})");
  EXPECT_NE(cl.status().message().find("not divisible"), std::string::npos);
  auto full = parse_clip_text_config(
      R"({"text_config": {"hidden_size": 768, "num_attention_heads": 12}, "vision_config": {}})");
  ASSERT_TRUE(full.is_ok());
  EXPECT_EQ(full->head_dim(), 64);
  EXPECT_EQ(legacy_vae_attention_name("decoder.mid_block.attentions.0.proj_attn.weight"),
            "decoder.mid_block.attentions.0.to_out.0.weight");
  EXPECT_EQ(legacy_vae_attention_name("encoder.mid_block.attentions.0.query.bias"),
            "encoder.mid_block.attentions.0.to_q.bias");
  EXPECT_EQ(legacy_vae_attention_name("decoder.conv_in.weight"), "decoder.conv_in.weight");
}

}  // namespace
}  // namespace grasprt::diffusion

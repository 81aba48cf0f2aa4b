// Text encoder, VAE and a second U-Net configuration against the plain-
// PyTorch oracles in tools/reference (seeded random weights, never zero;
// oracle outputs in float64), through the safetensors -> .grw converter.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <sstream>

#include "models/diffusion/autoencoder_kl.hpp"
#include "models/diffusion/clip_text_model.hpp"
#include "models/diffusion/unet2d_condition.hpp"
#include "tests/models/models_test_util.hpp"

namespace grasprt::testing {
namespace {

struct OracleRun {
  std::string dir;
  weights::WeightsFile file;
};

// Writes the config, runs the oracle (which reads the inputs already in
// `dir`), converts its weights with the config under `prefix`.
OracleRun run_oracle(const std::string& dir, const std::string& kind, const std::string& config,
                     const std::string& prefix, uint64_t seed, const std::string& hooks = "") {
  OracleRun r;
  r.dir = dir;
  const std::string cfg = dir + "/config.json";
  std::ofstream(cfg) << config;
  std::string out;
  std::vector<std::string> args = {kind, cfg, std::to_string(seed), dir};
  if (!hooks.empty()) args.push_back(hooks);
  const int rc = run_python("tests/models/model_oracle.py", args, &out);
  EXPECT_EQ(rc, 0) << out;
  weights::ConvertOptions o;
  o.inputs.push_back({prefix, dir + "/weights.safetensors"});
  o.configs.push_back({prefix, cfg});
  o.output = dir + "/model.grw";
  auto s = weights::convert_safetensors(o);
  EXPECT_TRUE(s.is_ok()) << s.status().to_string();
  auto f = weights::WeightsFile::open(o.output);
  EXPECT_TRUE(f.is_ok()) << f.status().to_string();
  if (f) r.file = f.value();
  return r;
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> v;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) v.push_back(item);
  return v;
}

// Every dumped intermediate of `sink` against the oracle's forward hook of
// the same name (hook.<name>.npy), fp32 vs float64.
void expect_dumps_match(const diffusion::DumpSink& sink, const std::string& dir,
                        const std::string& names) {
  EXPECT_TRUE(sink.missing().empty());
  for (const std::string& n : split(names)) {
    auto it = sink.kept().find(n);
    ASSERT_NE(it, sink.kept().end()) << n;
    const Tensor want = load_npy_f32(dir + "/hook." + n + ".npy");
    ASSERT_EQ(it->second.shape(), want.shape()) << n;
    const double e = rel_l2(it->second, want);
    std::printf("dump %s vs oracle hook: rel L2 %.3g\n", n.c_str(), e);
    EXPECT_LE(e, 1e-5) << n;
  }
}

constexpr const char* kClipHooks = "text_model.encoder.layers.0,text_model.final_layer_norm";
constexpr const char* kVaeHooks =
    "encoder.down_blocks.0.resnets.0,encoder.down_blocks.0,encoder.mid_block.attentions.0,"
    "decoder.mid_block,decoder.up_blocks.0";
constexpr const char* kUnetHooks =
    "conv_in,time_embedding,down_blocks.0.resnets.0,down_blocks.0.attentions.0,"
    "down_blocks.0.attentions.0.transformer_blocks.0.attn2,"
    "down_blocks.0.attentions.0.transformer_blocks.0.attn2.probs,"
    "down_blocks.0.attentions.0.transformer_blocks.0.attn1.probs,down_blocks.0,mid_block,"
    "up_blocks.0.upsamplers.0,up_blocks.1.attentions.1";

TEST(ModelOracles, ClipTextEncoder) {
  ASSERT_TRUE(have_torch());
  const std::string dir = temp_dir();
  Tensor ids = Tensor::empty(Shape{2, 11}, DType::kI64).value();
  for (int64_t i = 0; i < ids.numel(); ++i) ids.data<int64_t>()[i] = (i * 37 + 5) % 97;
  ASSERT_TRUE(write_npy(dir + "/ids.npy", ids).is_ok());
  const OracleRun r = run_oracle(dir, "clip",
                                 R"({"vocab_size": 97, "hidden_size": 32, "intermediate_size": 64,
                                     "num_hidden_layers": 2, "num_attention_heads": 4,
                                     "max_position_embeddings": 16, "hidden_act": "quick_gelu",
                                     "bos_token_id": 95, "eos_token_id": 96, "pad_token_id": 96})",
                                 "text_encoder", 11, kClipHooks);
  auto m = diffusion::ClipTextModel::load(r.file, "text_encoder");
  ASSERT_TRUE(m.is_ok()) << m.status().to_string();
  diffusion::DumpSink sink(split(kClipHooks));
  auto y = (*m)->forward(ids, &sink);
  ASSERT_TRUE(y.is_ok()) << y.status().to_string();
  const double err = rel_l2(y.value(), read_npy(dir + "/out.npy").value());
  std::printf("CLIP text encoder vs oracle: rel L2 %.3g\n", err);
  EXPECT_LE(err, 1e-5);
  expect_dumps_match(sink, dir, kClipHooks);
  // Bad input: an id outside the vocabulary names its position.
  ids.data<int64_t>()[3] = 97;
  auto bad = (*m)->forward(ids);
  ASSERT_FALSE(bad.is_ok());
  EXPECT_EQ(bad.status().code(), ErrorCode::kOutOfRange);
  EXPECT_NE(bad.status().message().find("position 3"), std::string::npos) << bad.status().message();
}

TEST(ModelOracles, AutoencoderKL) {
  ASSERT_TRUE(have_torch());
  const std::string dir = temp_dir();
  const Tensor image = random_tensor(Shape{1, 3, 16, 16}, 3, 0.5f);
  const Tensor latent = random_tensor(Shape{1, 4, 8, 8}, 4, 0.2f);
  ASSERT_TRUE(write_npy(dir + "/image.npy", image).is_ok());
  ASSERT_TRUE(write_npy(dir + "/latent.npy", latent).is_ok());
  const OracleRun r =
      run_oracle(dir, "vae",
                 R"({"in_channels": 3, "out_channels": 3, "block_out_channels": [16, 32],
                                     "down_block_types": ["DownEncoderBlock2D", "DownEncoderBlock2D"],
                                     "up_block_types": ["UpDecoderBlock2D", "UpDecoderBlock2D"],
                                     "layers_per_block": 1, "latent_channels": 4, "norm_num_groups": 8,
                                     "sample_size": 16, "scaling_factor": 0.18215})",
                 "vae", 12, kVaeHooks);
  auto m = diffusion::AutoencoderKL::load(r.file, "vae");
  ASSERT_TRUE(m.is_ok()) << m.status().to_string();
  diffusion::DumpSink sink(split(kVaeHooks));
  auto mean = (*m)->encode_mean(image, &sink);
  ASSERT_TRUE(mean.is_ok()) << mean.status().to_string();
  const double e1 = rel_l2(mean.value(), read_npy(dir + "/mean.npy").value());
  auto dec = (*m)->decode(latent, &sink);
  ASSERT_TRUE(dec.is_ok()) << dec.status().to_string();
  const double e2 = rel_l2(dec.value(), read_npy(dir + "/decoded.npy").value());
  std::printf("VAE encoder mean vs oracle: rel L2 %.3g; decoder: %.3g\n", e1, e2);
  EXPECT_LE(e1, 1e-5);
  EXPECT_LE(e2, 1e-5);
  expect_dumps_match(sink, dir, kVaeHooks);
  auto bad = (*m)->encode_mean(random_tensor(Shape{1, 3, 15, 16}, 5));
  ASSERT_FALSE(bad.is_ok());
  EXPECT_EQ(bad.status().code(), ErrorCode::kShapeMismatch);
}

TEST(ModelOracles, UNetLinearProjectionTwoLevels) {
  ASSERT_TRUE(have_torch());
  const std::string dir = temp_dir();
  const Tensor sample = random_tensor(Shape{2, 4, 8, 8}, 6);
  const Tensor context = random_tensor(Shape{2, 5, 12}, 7);
  Tensor t = Tensor::empty(Shape{1}, DType::kF64).value();
  t.data<double>()[0] = 517;
  ASSERT_TRUE(write_npy(dir + "/sample.npy", sample).is_ok());
  ASSERT_TRUE(write_npy(dir + "/context.npy", context).is_ok());
  ASSERT_TRUE(write_npy(dir + "/t.npy", t).is_ok());
  const OracleRun r = run_oracle(dir, "unet",
                                 R"({"sample_size": 8, "in_channels": 4, "out_channels": 4,
                                     "block_out_channels": [16, 32], "layers_per_block": 1,
                                     "down_block_types": ["CrossAttnDownBlock2D", "DownBlock2D"],
                                     "up_block_types": ["UpBlock2D", "CrossAttnUpBlock2D"],
                                     "cross_attention_dim": 12, "attention_head_dim": 2,
                                     "norm_num_groups": 4, "use_linear_projection": true,
                                     "freq_shift": 1, "flip_sin_to_cos": false})",
                                 "unet", 13, kUnetHooks);
  auto m = diffusion::UNet2DConditionModel::load(r.file, "unet");
  ASSERT_TRUE(m.is_ok()) << m.status().to_string();
  diffusion::DumpSink sink(split(kUnetHooks));
  auto eps = (*m)->forward(sample, 517, context, &sink);
  ASSERT_TRUE(eps.is_ok()) << eps.status().to_string();
  const double err = rel_l2(eps.value(), read_npy(dir + "/eps.npy").value());
  std::printf("U-Net (linear proj, 2 levels, batch 2) vs oracle: rel L2 %.3g\n", err);
  EXPECT_LE(err, 1e-5);
  expect_dumps_match(sink, dir, kUnetHooks);
  // Dumping changed nothing.
  auto plain = (*m)->forward(sample, 517, context);
  ASSERT_TRUE(plain.is_ok());
  EXPECT_EQ(std::memcmp(plain->raw(), eps->raw(), eps->nbytes()), 0);
  // A wrong context width is rejected with its shape.
  auto bad = (*m)->forward(sample, 517, random_tensor(Shape{2, 5, 11}, 8));
  ASSERT_FALSE(bad.is_ok());
  EXPECT_EQ(bad.status().code(), ErrorCode::kShapeMismatch);
}

TEST(ModelOracles, MissingTensorIsNamed) {
  ASSERT_TRUE(have_torch());
  const std::string dir = temp_dir();
  const OracleRun r =
      run_oracle(dir, "unet", R"({"sample_size": 8, "in_channels": 4, "out_channels": 4,
                                     "block_out_channels": [16, 32], "layers_per_block": 1,
                                     "down_block_types": ["CrossAttnDownBlock2D", "DownBlock2D"],
                                     "up_block_types": ["UpBlock2D", "CrossAttnUpBlock2D"],
                                     "cross_attention_dim": 12, "attention_head_dim": 2,
                                     "norm_num_groups": 4})",
                 "unet", 14);
  // Load it under the wrong block layout: the first tensor that disagrees is named.
  auto cfg = diffusion::parse_unet_config(R"({"sample_size": 8, "in_channels": 4, "out_channels": 4,
      "block_out_channels": [16, 32], "layers_per_block": 2,
      "down_block_types": ["CrossAttnDownBlock2D", "DownBlock2D"],
      "up_block_types": ["UpBlock2D", "CrossAttnUpBlock2D"], "cross_attention_dim": 12,
      "attention_head_dim": 2, "norm_num_groups": 4})");
  ASSERT_TRUE(cfg.is_ok()) << cfg.status().to_string();
  auto m =
      diffusion::UNet2DConditionModel::create(diffusion::ParamSource(&r.file, "unet"), cfg.value());
  ASSERT_FALSE(m.is_ok());
  EXPECT_EQ(m.status().code(), ErrorCode::kNotFound);
  EXPECT_NE(m.status().message().find("unet.down_blocks.0.resnets.1.norm1.weight"),
            std::string::npos)
      << m.status().message();
  auto cfg2 = cfg.value();
  cfg2.layers_per_block = {1, 1};
  cfg2.cross_attention_dim = 16;
  auto m2 = diffusion::UNet2DConditionModel::create(diffusion::ParamSource(&r.file, "unet"), cfg2);
  ASSERT_FALSE(m2.is_ok());
  EXPECT_EQ(m2.status().code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(m2.status().message().find("attn2.to_k.weight"), std::string::npos)
      << m2.status().message();
}

}  // namespace
}  // namespace grasprt::testing

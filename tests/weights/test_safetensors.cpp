#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "tests/common/test_util.hpp"
#include "weights/config_json.hpp"
#include "weights/converter.hpp"
#include "weights/name_maps/name_map.hpp"
#include "weights/reader.hpp"
#include "weights/safetensors.hpp"

namespace grasprt::weights {
namespace {

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// A safetensors file from a JSON header and a data buffer.
std::string safetensors_bytes(const std::string& header, const std::string& buffer) {
  std::string out(8, '\0');
  const uint64_t n = header.size();
  std::memcpy(out.data(), &n, 8);
  return out + header + buffer;
}

Status parse_status(const std::string& file) {
  return parse_safetensors(reinterpret_cast<const std::byte*>(file.data()), file.size(),
                           "x.safetensors")
      .status();
}

void expect_hostile(const std::string& file, ErrorCode code, const std::string& text) {
  const Status s = parse_status(file);
  EXPECT_EQ(s.code(), code) << s.to_string();
  EXPECT_NE(s.message().find(text), std::string::npos) << "message: " << s.message();
}

std::string entry(const std::string& dtype, const std::string& shape, uint64_t b, uint64_t e) {
  return R"({"dtype":")" + dtype + R"(","shape":)" + shape + R"(,"data_offsets":[)" +
         std::to_string(b) + "," + std::to_string(e) + "]}";
}

// The PyTorch-written file (tools/convert_torch.py on a torch.save'd nested
// state_dict) converts and reads back bit-exactly, and the converter's
// f32 -> bf16/f16 and bf16 -> f32 roundings equal torch's.
TEST(Safetensors, TorchCheckpointConvertsBitExactly) {
  ASSERT_TRUE(grasprt::testing::have_torch())
      << "Debian python3-torch is required (/usr/bin/python3)";
  const std::string dir = grasprt::testing::temp_dir();
  std::string out;
  ASSERT_EQ(grasprt::testing::run_python("tests/weights/make_torch_checkpoint.py", {dir}, &out), 0)
      << out;
  const auto manifest = nlohmann::json::parse(read_file(dir + "/manifest.json"));

  ConvertOptions opt;
  opt.inputs = {{"", dir + "/model.safetensors"}};
  opt.output = dir + "/model.grw";
  auto sum = convert_safetensors(opt);
  ASSERT_TRUE(sum.is_ok()) << sum.status().to_string();
  EXPECT_EQ(sum->tensors, manifest.size());
  auto f = WeightsFile::open(opt.output, {Verify::kOnLoad});
  ASSERT_TRUE(f.is_ok()) << f.status().to_string();
  EXPECT_EQ(f->metadata().get<std::string>("safetensors.source").value(), "model.ckpt");
  for (const auto& [name, info] : manifest.items()) {
    const TensorInfo* t = f->find(name);
    ASSERT_NE(t, nullptr) << name;
    std::string st_dtype = safetensors_dtype_name(t->dtype);
    EXPECT_EQ(st_dtype, info[0].get<std::string>()) << name;
    ASSERT_EQ(t->shape.rank(), static_cast<int>(info[1].size())) << name;
    for (int k = 0; k < t->shape.rank(); ++k)
      EXPECT_EQ(t->shape[k], info[1][k].get<int64_t>()) << name;
    const std::string want = read_file(dir + "/expected/" + name + ".bin");
    auto got = f->bytes(name).value();
    ASSERT_EQ(got.size(), want.size()) << name;
    EXPECT_EQ(std::memcmp(got.data(), want.data(), want.size()), 0)
        << name << " differs from torch";
  }

  for (const auto& [target, tag] :
       {std::pair{FileDType::kBF16, "bf16"}, std::pair{FileDType::kF16, "f16"}}) {
    ConvertOptions c = opt;
    c.dtype = target;
    c.output = dir + "/model_" + tag + ".grw";
    auto s = convert_safetensors(c);
    ASSERT_TRUE(s.is_ok()) << s.status().to_string();
    // f32: dense.weight, dense.bias, empty, transposed; f64: scale; and
    // whichever of conv (bf16) / emb (f16) is not already the target.
    EXPECT_EQ(s->converted, 6u);
    auto g = WeightsFile::open(c.output, {Verify::kOnLoad}).value();
    EXPECT_EQ(g.find("dense.weight")->dtype, target);
    EXPECT_EQ(g.find("ids")->dtype, FileDType::kI64) << "integers are never converted";
    const std::string want = read_file(dir + "/expected/dense.weight.as_" + tag + ".bin");
    auto got = g.bytes("dense.weight").value();
    ASSERT_EQ(got.size(), want.size());
    EXPECT_EQ(std::memcmp(got.data(), want.data(), want.size()), 0)
        << "f32 -> " << tag << " rounding differs from torch";
  }
  // tools/convert_torch.py straight to .grw (through `grasprt convert`).
  ASSERT_EQ(grasprt::testing::run_python(
                "tools/convert_torch.py",
                {dir + "/model.ckpt", dir + "/direct.grw", "--grasprt", GRASPRT_CLI}, &out),
            0)
      << out;
  auto direct = WeightsFile::open(dir + "/direct.grw", {Verify::kOnLoad});
  ASSERT_TRUE(direct.is_ok()) << direct.status().to_string();
  for (const auto& [name, info] : manifest.items()) {
    const std::string want = read_file(dir + "/expected/" + name + ".bin");
    auto got = direct->bytes(name).value();
    ASSERT_EQ(got.size(), want.size()) << name;
    EXPECT_EQ(std::memcmp(got.data(), want.data(), want.size()), 0) << name;
  }

  ConvertOptions up = opt;
  up.dtype = FileDType::kF32;
  up.output = dir + "/model_f32.grw";
  ASSERT_TRUE(convert_safetensors(up).is_ok());
  auto u = WeightsFile::open(up.output).value();
  const std::string want = read_file(dir + "/expected/conv.weight.as_f32_from_bf16.bin");
  auto got = u.bytes("conv.weight").value();
  ASSERT_EQ(got.size(), want.size());
  EXPECT_EQ(std::memcmp(got.data(), want.data(), want.size()), 0);
}

// Several inputs merge into one file with prefixes; configs become typed
// metadata; --map renames (and squeezes 1x1 attention convs).
TEST(Safetensors, MergeWithPrefixesMapsAndConfig) {
  const std::string dir = grasprt::testing::temp_dir();
  std::string buf(4 * 4 * 4 + 8, '\0');
  for (size_t i = 0; i < buf.size(); ++i) buf[i] = static_cast<char>(i);
  const std::string vae_header =
      "{\"first_stage_model.decoder.up.0.block.1.nin_shortcut.weight\":" +
      entry("F32", "[2]", 0, 8) +
      ",\"first_stage_model.encoder.mid.attn_1.q.weight\":" + entry("F32", "[4,4,1,1]", 8, 72) +
      "}";
  write_file(dir + "/vae.safetensors", safetensors_bytes(vae_header, buf));
  write_file(dir + "/unet.safetensors",
             safetensors_bytes("{\"conv_in.weight\":" + entry("F32", "[2]", 0, 8) + "}",
                               buf.substr(0, 8)));
  write_file(
      dir + "/unet.json",
      R"({"_class_name":"UNet2DConditionModel","block_out_channels":[320,640],"norm_eps":1e-05,
                 "use_linear_projection":false,"cross_attention_dim":768,"nested":{"a":[1,2.5]},
                 "mixed":[1,"x"],"nothing":null,"names":["a","b"]})");
  ConvertOptions opt;
  opt.inputs = {{"unet", dir + "/unet.safetensors"}, {"vae", dir + "/vae.safetensors"}};
  opt.configs = {{"unet", dir + "/unet.json"}};
  opt.maps = {"ldm_vae"};
  opt.output = dir + "/sd.grw";
  auto sum = convert_safetensors(opt);
  ASSERT_TRUE(sum.is_ok()) << sum.status().to_string();
  EXPECT_EQ(sum->renamed, 2u);
  auto f = WeightsFile::open(opt.output, {Verify::kOnLoad}).value();
  ASSERT_NE(f.find("unet.conv_in.weight"), nullptr);
  ASSERT_NE(f.find("vae.decoder.up_blocks.3.resnets.1.conv_shortcut.weight"), nullptr);
  EXPECT_TRUE(
      f.require("vae.encoder.mid_block.attentions.0.to_q.weight", {4, 4}, DType::kF32).is_ok());
  const Metadata& m = f.metadata();
  EXPECT_EQ(m.get<std::string>("unet.config._class_name").value(), "UNet2DConditionModel");
  EXPECT_EQ(m.get<std::vector<int64_t>>("unet.config.block_out_channels").value(),
            (std::vector<int64_t>{320, 640}));
  EXPECT_EQ(m.get<double>("unet.config.norm_eps").value(), 1e-05);
  EXPECT_EQ(m.get<bool>("unet.config.use_linear_projection").value(), false);
  EXPECT_EQ(m.get<int64_t>("unet.config.cross_attention_dim").value(), 768);
  EXPECT_EQ(m.get<std::vector<double>>("unet.config.nested.a").value(),
            (std::vector<double>{1, 2.5}));
  EXPECT_EQ(m.get<std::string>("unet.config.mixed").value(), "[1,\"x\"]");
  EXPECT_EQ(m.get<std::string>("unet.config.nothing").value(), "null");
  EXPECT_EQ(m.get<std::vector<std::string>>("unet.config.names").value(),
            (std::vector<std::string>{"a", "b"}));

  // Two inputs whose prefixed names collide are refused, naming the tensor.
  ConvertOptions dup = opt;
  dup.inputs = {{"", dir + "/unet.safetensors"}, {"", dir + "/unet.safetensors"}};
  dup.output = dir + "/dup.grw";
  auto d = convert_safetensors(dup);
  EXPECT_EQ(d.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(d.status().message().find("duplicate tensor name 'conv_in.weight'"), std::string::npos);
  opt.maps = {"no_such_map"};
  EXPECT_EQ(convert_safetensors(opt).status().code(), ErrorCode::kNotFound);
}

TEST(Safetensors, NameMapRules) {
  const NameMap& vae = *find_name_map("ldm_vae").value();
  EXPECT_EQ(apply_name_map(vae, "first_stage_model.encoder.down.2.downsample.conv.bias").name,
            "encoder.down_blocks.2.downsamplers.0.conv.bias");
  EXPECT_EQ(apply_name_map(vae, "decoder.up.3.upsample.conv.weight").name,
            "decoder.up_blocks.0.upsamplers.0.conv.weight");
  EXPECT_EQ(apply_name_map(vae, "decoder.mid.block_2.norm1.weight").name,
            "decoder.mid_block.resnets.1.norm1.weight");
  EXPECT_EQ(apply_name_map(vae, "encoder.mid.attn_1.norm.bias").name,
            "encoder.mid_block.attentions.0.group_norm.bias");
  EXPECT_EQ(apply_name_map(vae, "encoder.norm_out.weight").name, "encoder.conv_norm_out.weight");
  const auto proj = apply_name_map(vae, "decoder.mid.attn_1.proj_out.weight");
  EXPECT_EQ(proj.name, "decoder.mid_block.attentions.0.to_out.0.weight");
  EXPECT_TRUE(proj.squeeze_1x1);
  const auto same = apply_name_map(vae, "quant_conv.weight");
  EXPECT_FALSE(same.changed);
  const NameMap& legacy = *find_name_map("diffusers_vae_legacy_attention").value();
  EXPECT_EQ(apply_name_map(legacy, "decoder.mid_block.attentions.0.proj_attn.bias").name,
            "decoder.mid_block.attentions.0.to_out.0.bias");
  EXPECT_EQ(apply_name_map(legacy, "encoder.mid_block.attentions.0.query.weight").name,
            "encoder.mid_block.attentions.0.to_q.weight");
  const NameMap& clip = *find_name_map("ldm_clip_text").value();
  EXPECT_EQ(
      apply_name_map(clip, "cond_stage_model.transformer.text_model.final_layer_norm.weight").name,
      "text_model.final_layer_norm.weight");
  auto missing = find_name_map("nope");
  EXPECT_EQ(missing.status().code(), ErrorCode::kNotFound);
  EXPECT_NE(missing.status().message().find("ldm_vae"), std::string::npos);
}

TEST(Safetensors, HostileHeaders) {
  const std::string buf8(8, '\1');
  const std::string ok = "{\"a\":" + entry("F32", "[2]", 0, 8) + "}";
  EXPECT_TRUE(parse_status(safetensors_bytes(ok, buf8)).is_ok());
  EXPECT_TRUE(parse_status(safetensors_bytes("  " + ok + "    ", buf8)).is_ok())
      << "whitespace padding is allowed";
  EXPECT_TRUE(parse_status(safetensors_bytes("{}", "")).is_ok());

  expect_hostile("1234", ErrorCode::kCorruptFile, "has no header length");
  std::string huge(8, '\0');
  const uint64_t big = 100'000'001;
  std::memcpy(huge.data(), &big, 8);
  expect_hostile(huge + ok, ErrorCode::kOutOfRange, "exceeds the safetensors limit");
  std::string past(8, '\0');
  const uint64_t n = 5000;
  std::memcpy(past.data(), &n, 8);
  expect_hostile(past + ok, ErrorCode::kCorruptFile, "header length 5000 exceeds");
  expect_hostile(safetensors_bytes("[1,2]", ""), ErrorCode::kCorruptFile,
                 "does not start with '{'");
  expect_hostile(safetensors_bytes("{\"a\":", ""), ErrorCode::kCorruptFile, "not valid JSON");
  expect_hostile(safetensors_bytes("{\"a\":" + entry("F32", "[2]", 0, 8) +
                                       ",\"a\":" + entry("F32", "[2]", 0, 8) + "}",
                                   buf8),
                 ErrorCode::kCorruptFile, "duplicate key 'a'");
  expect_hostile(
      safetensors_bytes(
          "{\"a\":{\"dtype\":\"F32\",\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8]}}",
          buf8),
      ErrorCode::kCorruptFile, "duplicate key 'dtype'");
  expect_hostile(safetensors_bytes("{\"a\":" + entry("Q4", "[2]", 0, 8) + "}", buf8),
                 ErrorCode::kCorruptFile, "unknown dtype 'Q4'");
  expect_hostile(safetensors_bytes("{\"a\":" + entry("F8_E4M3", "[8]", 0, 8) + "}", buf8),
                 ErrorCode::kUnsupported, "dtype F8_E4M3");
  expect_hostile(safetensors_bytes("{\"a\":" + entry("F32", "[-2]", 0, 8) + "}", buf8),
                 ErrorCode::kCorruptFile, "non-negative integer");
  expect_hostile(safetensors_bytes("{\"a\":" + entry("F32", "[2.5]", 0, 8) + "}", buf8),
                 ErrorCode::kCorruptFile, "non-negative integer");
  expect_hostile(
      safetensors_bytes("{\"a\":" + entry("F32", "[1,1,1,1,1,1,1,1,2]", 0, 8) + "}", buf8),
      ErrorCode::kUnsupported, "rank 9");
  expect_hostile(
      safetensors_bytes("{\"a\":" + entry("F32", "[4611686018427387904,4]", 0, 8) + "}", buf8),
      ErrorCode::kCorruptFile, "overflows");
  expect_hostile(safetensors_bytes("{\"a\":" + entry("F32", "[2]", 8, 0) + "}", buf8),
                 ErrorCode::kCorruptFile, "end 0 < begin");
  expect_hostile(safetensors_bytes("{\"a\":" + entry("F32", "[3]", 0, 8) + "}", buf8),
                 ErrorCode::kCorruptFile, "spans 8 bytes but F32[3] needs 12");
  expect_hostile(safetensors_bytes("{\"a\":" + entry("F32", "[1]", 0, 4) +
                                       ",\"b\":" + entry("F32", "[1]", 8, 12) + "}",
                                   std::string(12, '\0')),
                 ErrorCode::kCorruptFile, "tensor 'b' starts at buffer byte 8, expected 4 (hole)");
  expect_hostile(safetensors_bytes("{\"a\":" + entry("F32", "[2]", 0, 8) +
                                       ",\"b\":" + entry("F32", "[1]", 4, 8) + "}",
                                   buf8),
                 ErrorCode::kCorruptFile, "(overlap)");
  expect_hostile(safetensors_bytes(ok, buf8 + "x"), ErrorCode::kCorruptFile,
                 "1 bytes of the buffer after the last tensor");
  expect_hostile(safetensors_bytes(ok, "1234"), ErrorCode::kCorruptFile,
                 "past the end of the 4-byte buffer");
  expect_hostile(
      safetensors_bytes("{\"a\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8],\"x\":1}}",
                        buf8),
      ErrorCode::kCorruptFile, "unknown field 'x'");
  expect_hostile(safetensors_bytes("{\"a\":{\"dtype\":\"F32\",\"shape\":[2]}}", buf8),
                 ErrorCode::kCorruptFile, "needs dtype, shape and data_offsets");
  expect_hostile(safetensors_bytes("{\"__metadata__\":{\"k\":1}}", ""), ErrorCode::kCorruptFile,
                 "__metadata__ value of 'k' is not a string");
  expect_hostile(safetensors_bytes("{\"a\":[1]}", ""), ErrorCode::kCorruptFile,
                 "tensor 'a' is not a JSON object");
  expect_hostile(safetensors_bytes("{\"a\xff\":1}", ""), ErrorCode::kCorruptFile, "not valid JSON");
}

TEST(Safetensors, ConfigJsonErrors) {
  Metadata m;
  EXPECT_EQ(embed_json_config("[1]", "c.", &m, "cfg.json").code(), ErrorCode::kCorruptFile);
  EXPECT_EQ(embed_json_config("{\"a b\":1}", "c.", &m, "cfg.json").code(),
            ErrorCode::kInvalidArgument);
  EXPECT_TRUE(embed_json_config("{\"big\":18446744073709551615}", "c.", &m, "cfg.json").is_ok());
  EXPECT_EQ(m.get<uint64_t>("c.big").value(), 18446744073709551615ull);
}

}  // namespace
}  // namespace grasprt::weights

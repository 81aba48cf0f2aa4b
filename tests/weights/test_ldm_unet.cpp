// The generated `ldm_unet` name map: an LDM-named copy of the shared reference
// U-Net (built by tests/weights/make_ldm_unet.py with an independent
// implementation of diffusers' reverse conversion) converts back to exactly
// the reference's diffusers names and bytes; a layers_per_block=1 config needs
// the map's parameters; bad specs fail with their specific errors.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "tests/common/test_util.hpp"
#include "weights/mapped_file.hpp"
#include "weights/name_maps/name_map.hpp"
#include "weights/reader.hpp"
#include "weights/safetensors.hpp"

namespace grasprt::weights {
namespace {

// The shared reference data sits next to the repository (as for tests/diffusion).
const std::string kReference =
    std::string(GRASPRT_SOURCE_DIR) + "/../shared/reference/diffusers/unet.safetensors";

std::string cli(const std::string& args, int* rc) {
  std::string out;
  *rc = grasprt::testing::run_command(std::string(GRASPRT_CLI) + " " + args + " 2>&1", &out);
  return out;
}

class LdmUnet : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(grasprt::testing::temp_dir());
    std::string out;
    ASSERT_EQ(
        grasprt::testing::run_python("tests/weights/make_ldm_unet.py", {kReference, *dir_}, &out),
        0)
        << out;
  }
  static void TearDownTestSuite() { delete dir_; }
  static std::string* dir_;
};
std::string* LdmUnet::dir_ = nullptr;

TEST_F(LdmUnet, ReferenceUnetRoundTripsToDiffusersNames) {
  const std::string grw = *dir_ + "/ref.grw";
  int rc = 0;
  const std::string log =
      cli("convert " + *dir_ + "/ref_ldm.safetensors -o " + grw + " --map ldm_unet", &rc);
  ASSERT_EQ(rc, 0) << log;
  auto ref_file = MappedFile::open(kReference, false);
  ASSERT_TRUE(ref_file) << ref_file.status().message();
  auto ref = parse_safetensors((*ref_file)->data(), (*ref_file)->size(), kReference);
  ASSERT_TRUE(ref) << ref.status().message();
  auto got = WeightsFile::open(grw, {Verify::kOnLoad});
  ASSERT_TRUE(got) << got.status().message();
  ASSERT_EQ(got->tensors().size(), ref->tensors.size());
  ASSERT_EQ(ref->tensors.size(), 496u);
  for (const SafetensorsTensor& t : ref->tensors) {
    const TensorInfo* info = got->find(t.name);
    ASSERT_NE(info, nullptr) << "missing diffusers name " << t.name;
    EXPECT_EQ(info->dtype, t.dtype) << t.name;
    EXPECT_EQ(info->shape, t.shape) << t.name;
    auto bytes = got->bytes(t.name);
    ASSERT_TRUE(bytes);
    ASSERT_EQ(bytes->size(), t.byte_length) << t.name;
    EXPECT_EQ(std::memcmp(bytes->data(), (*ref_file)->data() + t.offset, t.byte_length), 0)
        << t.name;
  }
}

TEST_F(LdmUnet, OneLayerPerBlockNeedsTheParameter) {
  std::ifstream in(*dir_ + "/l1_expected.json");
  const nlohmann::json expected = nlohmann::json::parse(in);
  int rc = 0;
  const std::string grw = *dir_ + "/l1.grw";
  const std::string log = cli("convert " + *dir_ + "/l1_ldm.safetensors -o " + grw +
                                  " --map ldm_unet:layers_per_block=1:levels=2",
                              &rc);
  ASSERT_EQ(rc, 0) << log;
  auto got = WeightsFile::open(grw);
  ASSERT_TRUE(got) << got.status().message();
  ASSERT_EQ(got->tensors().size(), expected.size());
  for (const auto& [ldm, diffusers] : expected.items()) {
    EXPECT_NE(got->find(diffusers.get<std::string>()), nullptr) << ldm << " -> " << diffusers;
  }
  // Spot checks of the arithmetic (L = 1: two LDM blocks per level).
  const NameTable t = make_name_table("ldm_unet:layers_per_block=1:levels=2").value();
  EXPECT_EQ(apply_name_table(t, "model.diffusion_model.input_blocks.2.0.op.weight").name,
            "down_blocks.0.downsamplers.0.conv.weight");
  EXPECT_EQ(apply_name_table(t, "model.diffusion_model.input_blocks.3.0.skip_connection.bias").name,
            "down_blocks.1.resnets.0.conv_shortcut.bias");
  EXPECT_EQ(apply_name_table(t, "model.diffusion_model.output_blocks.1.1.conv.weight").name,
            "up_blocks.0.upsamplers.0.conv.weight");
  EXPECT_EQ(apply_name_table(t, "model.diffusion_model.output_blocks.3.1.norm.bias").name,
            "up_blocks.1.attentions.1.norm.bias");
  // The SD defaults (L = 2, 4 levels): the last level has no downsampler.
  const NameTable sd = make_name_table("ldm_unet").value();
  EXPECT_EQ(
      apply_name_table(sd, "model.diffusion_model.input_blocks.11.0.out_layers.3.weight").name,
      "down_blocks.3.resnets.1.conv2.weight");
  EXPECT_EQ(apply_name_table(sd, "model.diffusion_model.output_blocks.8.2.conv.bias").name,
            "up_blocks.2.upsamplers.0.conv.bias");
  EXPECT_EQ(apply_name_table(sd, "model.diffusion_model.input_blocks.12.0.op.weight").name,
            "input_blocks.12.0.op.weight");
}

TEST(LdmUnetSpec, BadSpecsNameTheProblem) {
  auto unknown = make_name_table("ldm_unet:depth=3");
  EXPECT_EQ(unknown.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(unknown.status().message().find("unknown parameter 'depth' (known: "
                                            "layers_per_block, levels)"),
            std::string::npos)
      << unknown.status().message();
  auto range = make_name_table("ldm_unet:layers_per_block=0");
  EXPECT_EQ(range.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(range.status().message().find("layers_per_block=0 is outside [1, 64]"),
            std::string::npos)
      << range.status().message();
  auto junk = make_name_table("ldm_unet:levels=x");
  EXPECT_EQ(junk.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(junk.status().message().find("'levels=x' needs KEY=INTEGER"), std::string::npos);
  auto fixed = make_name_table("ldm_vae:levels=3");
  EXPECT_EQ(fixed.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(fixed.status().message().find("takes no parameters"), std::string::npos);
  EXPECT_EQ(make_name_table("ldm_unetx").status().code(), ErrorCode::kNotFound);
}

}  // namespace
}  // namespace grasprt::weights

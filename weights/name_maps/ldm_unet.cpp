// Original Stable Diffusion / LDM U-Net names (`model.diffusion_model.*`)
// -> diffusers UNet2DConditionModel names. Facts from diffusers'
// convert_ldm_unet_checkpoint: LDM numbers the encoder's sequential blocks
// `input_blocks.K` (K = 0 is conv_in; level i, layer j is
// K = (L+1)i + j + 1 and the level's downsampler K = (L+1)(i+1), L =
// layers_per_block), the decoder's `output_blocks.K` (K = (L+1)i + j, L+1
// layers per level, the level's upsampler inside its last block), and inside
// each block `.0.` is the resnet, `.1.` the transformer, the upsampler is the
// block's last member (`.1.` without attention, `.2.` with it). The block
// numbering therefore depends on the config, so this table is generated.
#include <string>

#include "weights/name_maps/name_map.hpp"

namespace grasprt::weights {
namespace {

constexpr NameMapParam kParams[] = {
    {"layers_per_block", 2, 1, 64, "resnets per encoder level (diffusers layers_per_block)"},
    {"levels", 4, 1, 16, "resolution levels (len(block_out_channels))"},
};

std::string s(long long v) {
  return std::to_string(v);
}

std::vector<Rename> generate(std::span<const long long> values) {
  const long long layers = values[0];
  const long long levels = values[1];
  std::vector<Rename> r;
  r.push_back({"^model.diffusion_model.", ""});
  r.push_back({"^time_embed.0.", "time_embedding.linear_1."});
  r.push_back({"^time_embed.2.", "time_embedding.linear_2."});
  r.push_back({"^input_blocks.0.0.", "conv_in."});
  r.push_back({"^out.0.", "conv_norm_out."});
  r.push_back({"^out.2.", "conv_out."});
  for (long long i = 0; i < levels; ++i) {
    for (long long j = 0; j < layers; ++j) {
      const std::string in = "^input_blocks." + s((layers + 1) * i + j + 1);
      const std::string down = "down_blocks." + s(i);
      r.push_back({in + ".0.", down + ".resnets." + s(j) + "."});
      r.push_back({in + ".1.", down + ".attentions." + s(j) + "."});
    }
    if (i + 1 < levels) {
      r.push_back({"^input_blocks." + s((layers + 1) * (i + 1)) + ".0.op.",
                   "down_blocks." + s(i) + ".downsamplers.0.conv."});
    }
    for (long long j = 0; j <= layers; ++j) {
      const std::string out = "^output_blocks." + s((layers + 1) * i + j);
      const std::string up = "up_blocks." + s(i);
      if (j == layers && i + 1 < levels) {
        // Before the attention rule: `.1.conv.` is the upsampler of a level
        // without attention, `.2.conv.` of one with it.
        r.push_back({out + ".1.conv.", up + ".upsamplers.0.conv."});
        r.push_back({out + ".2.conv.", up + ".upsamplers.0.conv."});
      }
      r.push_back({out + ".0.", up + ".resnets." + s(j) + "."});
      r.push_back({out + ".1.", up + ".attentions." + s(j) + "."});
    }
  }
  r.push_back({"^middle_block.0.", "mid_block.resnets.0."});
  r.push_back({"^middle_block.1.", "mid_block.attentions.0."});
  r.push_back({"^middle_block.2.", "mid_block.resnets.1."});
  // Inside a resnet (LDM ResBlock's nn.Sequential members).
  r.push_back({".in_layers.0.", ".norm1."});
  r.push_back({".in_layers.2.", ".conv1."});
  r.push_back({".emb_layers.1.", ".time_emb_proj."});
  r.push_back({".out_layers.0.", ".norm2."});
  r.push_back({".out_layers.3.", ".conv2."});
  r.push_back({".skip_connection.", ".conv_shortcut."});
  return r;
}

}  // namespace

const NameMap kLdmUnetMap = {
    "ldm_unet",
    "LDM/original SD U-Net (model.diffusion_model.*) -> diffusers UNet2DConditionModel",
    {},
    kParams,
    generate};

}  // namespace grasprt::weights

// UNet2DConditionModel configuration (diffusers config.json field names and
// defaults), for the block types SD 1.x / InstructPix2Pix use.
#pragma once

#include <string>
#include <vector>

#include "engine/status.hpp"
#include "models/diffusion/tensor_spec.hpp"

namespace grasprt::diffusion {

enum class DownBlockType { kCrossAttnDown, kDown };
enum class UpBlockType { kUp, kCrossAttnUp };

struct UNetConfig {
  int sample_size = 64;
  int in_channels = 4;  // > out_channels: IP2P layout, [noisy latent, condition]
  int out_channels = 4;
  bool center_input_sample = false;
  bool flip_sin_to_cos = true;
  int freq_shift = 0;
  std::vector<DownBlockType> down_block_types = {
      DownBlockType::kCrossAttnDown, DownBlockType::kCrossAttnDown, DownBlockType::kCrossAttnDown,
      DownBlockType::kDown};
  std::vector<UpBlockType> up_block_types = {UpBlockType::kUp, UpBlockType::kCrossAttnUp,
                                             UpBlockType::kCrossAttnUp, UpBlockType::kCrossAttnUp};
  std::vector<int> block_out_channels = {320, 640, 1280, 1280};
  std::vector<int> layers_per_block = {2, 2, 2, 2};              // per level
  std::vector<int> transformer_layers_per_block = {1, 1, 1, 1};  // per level
  std::vector<int> num_heads = {8, 8, 8,
                                8};  // per level (diffusers' legacy attention_head_dim meaning)
  int downsample_padding = 1;
  double mid_block_scale_factor = 1.0;
  int norm_num_groups = 32;
  double norm_eps = 1e-5;
  int cross_attention_dim = 1280;
  bool use_linear_projection = false;
  bool upcast_attention = false;  // float32 softmax either way here
  int conv_in_kernel = 3;
  int conv_out_kernel = 3;

  int levels() const { return static_cast<int>(block_out_channels.size()); }
  int time_embed_dim() const { return block_out_channels.empty() ? 0 : 4 * block_out_channels[0]; }
  // Checks every constraint diffusers' constructor would (names the field).
  Status validate() const;
};

// Parses a diffusers UNet2DConditionModel config.json. Fields that change
// the architecture into something not implemented (class embeddings,
// addition embeddings, other block types, non-SiLU activations, ...) are
// kUnsupported naming the key; malformed values kInvalidArgument.
Result<UNetConfig> parse_unet_config(const std::string& json_text);

// Every state_dict tensor of the config, diffusers names, registration order.
std::vector<TensorSpec> unet_tensor_specs(const UNetConfig& config);

// Names of the attention modules (".attn1" self, ".attn2" cross) whose query
// grid is grid x grid for a latent of latent_hw x latent_hw, in forward
// order: the "16x16 layers" of the guidance loss.
struct GridAttentionLayers {
  std::vector<std::string> self_attention, cross_attention;
  std::vector<int> heads;  // per layer (same order; self and cross share it)
};
GridAttentionLayers unet_grid_attention_layers(const UNetConfig& config, int latent_hw,
                                               int grid = 16);

}  // namespace grasprt::diffusion

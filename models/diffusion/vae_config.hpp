// AutoencoderKL configuration (diffusers config.json field names/defaults).
#pragma once

#include <string>
#include <vector>

#include "engine/status.hpp"
#include "models/diffusion/tensor_spec.hpp"

namespace grasprt::diffusion {

struct VaeConfig {
  int in_channels = 3;
  int out_channels = 3;
  std::vector<int> block_out_channels = {
      64};  // one DownEncoderBlock2D / UpDecoderBlock2D per entry
  int layers_per_block = 1;
  int latent_channels = 4;
  int norm_num_groups = 32;
  int sample_size = 32;
  double scaling_factor = 0.18215;
  bool mid_block_add_attention = true;

  int downscale() const { return 1 << (static_cast<int>(block_out_channels.size()) - 1); }
  Status validate() const;
};

Result<VaeConfig> parse_vae_config(const std::string& json_text);

// diffusers AutoencoderKL state_dict with the current attention names
// (to_q/to_k/to_v/to_out.0); see legacy_vae_attention_name for the old ones.
std::vector<TensorSpec> vae_tensor_specs(const VaeConfig& config);

// Maps an old VAE checkpoint name (mid_block.attentions.0.{query,key,value,
// proj_attn}.{weight,bias}) to the current one; other names are returned
// unchanged. Old 1x1-conv weights (C, C, 1, 1) hold the same values as the
// linear (C, C) ones.
std::string legacy_vae_attention_name(const std::string& name);

}  // namespace grasprt::diffusion

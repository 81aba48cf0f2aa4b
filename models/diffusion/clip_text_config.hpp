// CLIPTextConfig (transformers field names and defaults) of the text encoder.
#pragma once

#include <string>
#include <vector>

#include "engine/status.hpp"
#include "models/diffusion/tensor_spec.hpp"

namespace grasprt::diffusion {

enum class ClipActivation { kQuickGelu, kGelu };

struct ClipTextConfig {
  int vocab_size = 49408;
  int hidden_size = 512;
  int intermediate_size = 2048;
  int num_hidden_layers = 12;
  int num_attention_heads = 8;
  int max_position_embeddings = 77;
  ClipActivation hidden_act = ClipActivation::kQuickGelu;
  double layer_norm_eps = 1e-5;
  int bos_token_id = 49406;
  int eos_token_id = 49407;
  int pad_token_id = 1;

  int head_dim() const { return num_attention_heads > 0 ? hidden_size / num_attention_heads : 0; }
  Status validate() const;
};

// Parses a transformers CLIPTextConfig / CLIPTextModel config.json (a full
// CLIPConfig's "text_config" object also works). kUnsupported for another
// hidden_act; kInvalidArgument for malformed values.
Result<ClipTextConfig> parse_clip_text_config(const std::string& json_text);

// transformers CLIPTextModel state_dict ("text_model." prefix). The
// position_ids buffer some checkpoints carry is not a parameter and not listed.
std::vector<TensorSpec> clip_text_tensor_specs(const ClipTextConfig& config);

}  // namespace grasprt::diffusion

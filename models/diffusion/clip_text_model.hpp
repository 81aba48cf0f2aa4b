// CLIPTextModel (transformers semantics and state_dict names, "text_model."
// prefix inside the model): token + position embeddings, pre-LN encoder
// layers (causal self-attention with q/k/v/out biases, quick-GELU or GELU
// MLP), final LayerNorm. Output: the last hidden state (B, n, hidden_size).
//
// ids: (B, n) int64 or int32 token ids, n <= max_position_embeddings, each in
// [0, vocab_size) (kOutOfRange names the position otherwise).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "kernels/linear.hpp"
#include "models/diffusion/activation_plan.hpp"
#include "models/diffusion/clip_text_config.hpp"
#include "models/diffusion/dump_sink.hpp"
#include "models/diffusion/model_params.hpp"

namespace grasprt::diffusion {

// Reusable memory of repeated encodings (activation_plan.hpp): after the
// first call at an ids shape, encodings allocate nothing.
struct TextEncoderMemory {
  ActivationPlan plan;
};

class ClipTextModel {
 public:
  // Config from "<prefix>.config.*", tensors "<prefix>.text_model.*".
  static Result<std::unique_ptr<ClipTextModel>> load(const weights::WeightsFile& file,
                                                     const std::string& prefix = "text_encoder");
  static Result<std::unique_ptr<ClipTextModel>> create(const ParamSource& params,
                                                       const ClipTextConfig& config);
  const ClipTextConfig& config() const { return config_; }
  // dump (optional): text_model.embeddings, text_model.encoder.layers.i,
  // text_model.final_layer_norm (dump_sink.hpp).
  Result<Tensor> forward(const Tensor& ids, DumpSink* dump = nullptr) const;
  // Planned: writes the hidden states into `out` (the caller's contiguous
  // f32 (B, n, hidden_size) tensor, kShapeMismatch otherwise);
  // bit-identical to forward(ids).
  Status forward(const Tensor& ids, TextEncoderMemory& memory, Tensor& out) const;

 private:
  struct Layer {
    Tensor ln1_w, ln1_b, ln2_w, ln2_b;
    kernels::Linear q, k, v, out, fc1, fc2;
  };
  // out: the result's tensor, or null to allocate it (from `plan` if any).
  Result<Tensor> run(const Tensor& ids, ActivationPlan* plan, Tensor* out, DumpSink* dump) const;
  ClipTextConfig config_;
  Tensor tok_, pos_, final_w_, final_b_;
  std::vector<Layer> layers_;
};

}  // namespace grasprt::diffusion

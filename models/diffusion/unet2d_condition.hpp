// UNet2DConditionModel (diffusers semantics and state_dict names) for the
// block types in unet_config.hpp: noise prediction eps(sample, t, context).
//
// sample: (B, in_channels, H, W) f32 — for in_channels > out_channels the
//   InstructPix2Pix layout [noisy latent, condition] (the caller concatenates,
//   or use forward_ip2p); H and W divisible by 2^(levels - 1).
// context: (B, L, cross_attention_dim) text-encoder hidden states.
// t: the diffusion timestep (same for the whole batch); the sinusoidal
//   embedding is computed in f32 as diffusers does.
// Returns (B, out_channels, H, W). Weights are borrowed from the file (kept
// mapped by the views) and packed once at load.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "models/diffusion/unet_blocks.hpp"
#include "models/diffusion/unet_config.hpp"
#include "weights/reader.hpp"

namespace grasprt::diffusion {

// Reusable memory of repeated U-Net passes (activation_plan.hpp): after the
// first pass at an input signature, passes allocate nothing. One per kind
// of pass (e.g. plain forward, guided taped pass): a pass with another
// signature replans.
struct UNetMemory {
  ActivationPlan plan;
  Tape tape;               // the plain forward's (never records)
  std::vector<Var> skips;  // the skip stack (capacity kept)
};

class UNet2DConditionModel {
 public:
  // Config from the file's "<prefix>.config.*" metadata, tensors
  // "<prefix>.<diffusers name>". Errors name the missing / mis-shaped tensor.
  static Result<std::unique_ptr<UNet2DConditionModel>> load(const weights::WeightsFile& file,
                                                            const std::string& prefix = "unet");
  static Result<std::unique_ptr<UNet2DConditionModel>> create(const ParamSource& params,
                                                              const UNetConfig& config);
  const UNetConfig& config() const { return config_; }

  // Unplanned: every activation is a fresh allocation. `dump` (optional)
  // receives the named module outputs (dump_sink.hpp; list with a listing
  // sink: conv_in, time_embedding, down_blocks.i[.resnets.j|.attentions.j
  // [.transformer_blocks.k[.attn1|.attn2[.probs]]]|.downsamplers.0],
  // mid_block..., up_blocks.i[...|.upsamplers.0], conv_out).
  Result<Tensor> forward(const Tensor& sample, double t, const Tensor& context,
                         DumpSink* dump = nullptr) const;
  // Planned: writes eps into `out` (caller's contiguous f32 tensor of the
  // output shape); bit-identical to the unplanned forward.
  Status forward(const Tensor& sample, double t, const Tensor& context, UNetMemory& memory,
                 Tensor& out) const;
  // The taped pass: gradients flow from the result (or the captured maps)
  // back to whatever `sample` depends on. With capture->stop_after_last the
  // pass ends after the last captured layer and the returned Var is that
  // layer's output (only the maps are meaningful then). With `memory`, the
  // caller brackets the pass (and its backward) in memory->plan.begin/end.
  Result<Var> forward(Tape& tape, const Var& sample, double t, const Tensor& context,
                      AttentionCapture* capture, UNetMemory* memory = nullptr,
                      DumpSink* dump = nullptr) const;
  // The plan key of a pass: the input shapes and a tag for the kind of
  // pass (e.g. plain, guided with n captured layers). Returns its length.
  using PlanKey = std::array<int64_t, 2 * kMaxRank + 1>;
  static size_t plan_key(const Shape& sample, const Shape& context, int64_t tag, PlanKey& key);

 private:
  Status check_inputs(const Shape& sample, const Tensor& context) const;
  UNetConfig config_;
  kernels::Conv conv_in_, conv_out_;
  kernels::Linear time_1_, time_2_;
  Tensor norm_out_w_, norm_out_b_;
  std::vector<UNetLevelBlock> down_, up_;
  UNetLevelBlock mid_;
};

}  // namespace grasprt::diffusion

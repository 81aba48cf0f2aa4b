// AutoencoderKL (diffusers semantics and state_dict names): the encoder's
// latent mean and the decoder, for DownEncoderBlock2D / UpDecoderBlock2D.
// All GroupNorms eps 1e-6; Downsample2D pads (0, 1, 0, 1) then a stride-2
// 3x3 conv; the mid block's attention is single-head (head dim = C) with
// q/k/v/out biases and a residual. Old attention names convert with
// legacy_vae_attention_name (vae_config.hpp) at conversion time.
//
// encode_mean: image (B, in_channels, H, W) in [-1, 1], H, W multiples of
//   downscale() -> mean (B, latent_channels, H/f, W/f), NOT scaled.
// decode: latent * scaling_factor (what the U-Net samples) -> image
//   (B, out_channels, H*f, W*f), not clamped.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "models/diffusion/resnet_block2d.hpp"
#include "models/diffusion/vae_config.hpp"

namespace grasprt::diffusion {

// Reusable memory of repeated VAE decodes (activation_plan.hpp): after the
// first decode at a latent shape, decodes allocate nothing.
struct VaeMemory {
  ActivationPlan plan;
  Tape tape;  // never records
};

class AutoencoderKL {
 public:
  static Result<std::unique_ptr<AutoencoderKL>> load(const weights::WeightsFile& file,
                                                     const std::string& prefix = "vae");
  static Result<std::unique_ptr<AutoencoderKL>> create(const ParamSource& params,
                                                       const VaeConfig& config);
  const VaeConfig& config() const { return config_; }
  // dump (optional, dump_sink.hpp): encoder.conv_in, encoder.down_blocks.i
  // [.resnets.j|.downsamplers.0], encoder.mid_block[.resnets.j|
  // .attentions.0], encoder.conv_out, quant_conv; decode: post_quant_conv,
  // decoder.conv_in, decoder.mid_block..., decoder.up_blocks.i[.resnets.j|
  // .upsamplers.0], decoder.conv_out.
  Result<Tensor> encode_mean(const Tensor& image, DumpSink* dump = nullptr) const;
  Result<Tensor> decode(const Tensor& latent_scaled, DumpSink* dump = nullptr) const;
  // Planned decode into `out` (the caller's contiguous f32 tensor of the
  // output shape, kShapeMismatch otherwise); bit-identical to decode().
  Status decode(const Tensor& latent_scaled, VaeMemory& memory, Tensor& out) const;

 private:
  struct MidAttention {
    Tensor gn_w, gn_b;
    kernels::Linear q, k, v, out;
  };
  struct Stage {
    std::vector<ResnetBlock2D> resnets;
    std::optional<kernels::Conv> resample;  // down: stride-2 conv; up: conv after 2x upsample
  };
  struct Mid {
    ResnetBlock2D r0, r1;
    std::optional<MidAttention> attn;
  };
  static Result<Mid> load_mid(const ParamSource& p, const VaeConfig& c);
  // One down or up block of `resnets` ResNet blocks (cin -> out, then
  // out -> out) and, when `resample` is non-null, the conv it names (3x3 with
  // the given stride and padding).
  static Result<Stage> load_stage(const ParamSource& p, int cin, int out, int resnets, int groups,
                                  const char* resample, int stride, int pad);
  // `name`: "encoder.mid_block" / "decoder.mid_block" (dumps; a view, so
  // that the planned decode allocates no string when nothing is dumped).
  Result<Var> run_mid(UNetPass& pass, const Mid& mid, const Var& x, std::string_view name) const;
  // The decoder on `tape` (not recording) with activations from `plan`
  // (null: fresh allocations); `dump` as decode().
  Result<Var> decode_pass(Tape& tape, ActivationPlan* plan, const Tensor& latent_scaled,
                          DumpSink* dump) const;
  VaeConfig config_;
  kernels::Conv enc_in_, enc_out_, quant_, post_quant_, dec_in_, dec_out_;
  Tensor enc_norm_w_, enc_norm_b_, dec_norm_w_, dec_norm_b_;
  std::vector<Stage> down_, up_;
  Mid enc_mid_, dec_mid_;
};

}  // namespace grasprt::diffusion

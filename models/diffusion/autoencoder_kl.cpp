#include "models/diffusion/autoencoder_kl.hpp"

#include <array>
#include <cstring>

#include "kernels/attention.hpp"
#include "kernels/autodiff.hpp"
#include "kernels/elementwise.hpp"
#include "kernels/norm.hpp"
#include "models/diffusion/taped_layers.hpp"

namespace grasprt::diffusion {
namespace {
constexpr double kEps = 1e-6;

// F.pad(x, (0, 1, 0, 1)): one zero row at the bottom and column at the right.
Result<Tensor> pad_bottom_right(const Tensor& x) {
  const int64_t n = x.dim(0), c = x.dim(1), h = x.dim(2), w = x.dim(3);
  GRASPRT_ASSIGN_OR_RETURN(Tensor y, Tensor::zeros(Shape{n, c, h + 1, w + 1}, DType::kF32));
  const float* src = x.data<float>();
  float* dst = y.data<float>();
  for (int64_t p = 0; p < n * c; ++p)
    for (int64_t r = 0; r < h; ++r)
      std::memcpy(dst + (p * (h + 1) + r) * (w + 1), src + (p * h + r) * w,
                  static_cast<size_t>(w) * sizeof(float));
  return y;
}

// A stage's output; its resampler's output is the same tensor (the last op).
Status dump_stage(DumpSink& dump, const std::string& base, ptrdiff_t index, const char* resample,
                  const Tensor& out) {
  const std::string name = base + std::to_string(index);
  if (resample) GRASPRT_RETURN_IF_ERROR(dump.offer(name + "." + resample, out));
  return dump.offer(name, out);
}
}  // namespace

Result<std::unique_ptr<AutoencoderKL>> AutoencoderKL::load(const weights::WeightsFile& file,
                                                           const std::string& prefix) {
  GRASPRT_ASSIGN_OR_RETURN(std::string json, config_json_from_metadata(file, prefix));
  auto cfg = parse_vae_config(json);
  if (!cfg) {
    Status s = cfg.status();
    return s.with_context(file.source() + ": VAE config '" + prefix + ".config': ");
  }
  return create(ParamSource(&file, prefix), cfg.value());
}

Result<AutoencoderKL::Mid> AutoencoderKL::load_mid(const ParamSource& p, const VaeConfig& c) {
  const int ch = c.block_out_channels.back(), g = c.norm_num_groups;
  GRASPRT_ASSIGN_OR_RETURN(ResnetBlock2D r0,
                           ResnetBlock2D::create(p.sub("resnets.0"), ch, ch, 0, g, kEps));
  GRASPRT_ASSIGN_OR_RETURN(ResnetBlock2D r1,
                           ResnetBlock2D::create(p.sub("resnets.1"), ch, ch, 0, g, kEps));
  Mid m{std::move(r0), std::move(r1), std::nullopt};
  if (c.mid_block_add_attention) {
    const ParamSource a = p.sub("attentions.0");
    MidAttention at;
    GRASPRT_ASSIGN_OR_RETURN(at.gn_w, a.get("group_norm.weight", Shape{ch}));
    GRASPRT_ASSIGN_OR_RETURN(at.gn_b, a.get("group_norm.bias", Shape{ch}));
    GRASPRT_ASSIGN_OR_RETURN(at.q, load_linear(a, "to_q", ch, ch));
    GRASPRT_ASSIGN_OR_RETURN(at.k, load_linear(a, "to_k", ch, ch));
    GRASPRT_ASSIGN_OR_RETURN(at.v, load_linear(a, "to_v", ch, ch));
    GRASPRT_ASSIGN_OR_RETURN(at.out, load_linear(a, "to_out.0", ch, ch));
    m.attn = std::move(at);
  }
  return m;
}

Result<AutoencoderKL::Stage> AutoencoderKL::load_stage(const ParamSource& p, int cin, int out,
                                                       int resnets, int groups,
                                                       const char* resample, int stride, int pad) {
  Stage s;
  for (int r = 0; r < resnets; ++r) {
    GRASPRT_ASSIGN_OR_RETURN(ResnetBlock2D rb,
                             ResnetBlock2D::create(p.sub("resnets." + std::to_string(r)),
                                                   r == 0 ? cin : out, out, 0, groups, kEps));
    s.resnets.push_back(std::move(rb));
  }
  if (resample) {
    GRASPRT_ASSIGN_OR_RETURN(kernels::Conv cv, load_conv(p, resample, out, out, 3, stride, pad));
    s.resample = std::move(cv);
  }
  return s;
}

Result<std::unique_ptr<AutoencoderKL>> AutoencoderKL::create(const ParamSource& root,
                                                             const VaeConfig& c) {
  const ParamSource p = root.inference_only();  // never differentiated: no VJP operands
  GRASPRT_RETURN_IF_ERROR(c.validate());
  auto m = std::make_unique<AutoencoderKL>();
  m->config_ = c;
  const auto& boc = c.block_out_channels;
  const int g = c.norm_num_groups, lc = c.latent_channels;
  const int levels = static_cast<int>(boc.size());
  const ParamSource e = p.sub("encoder"), d = p.sub("decoder");
  GRASPRT_ASSIGN_OR_RETURN(m->enc_in_, load_conv(e, "conv_in", c.in_channels, boc[0], 3, 1, 1));
  int out = boc[0];
  for (int i = 0; i < levels; ++i) {
    const int cin = out;
    out = boc[static_cast<size_t>(i)];
    GRASPRT_ASSIGN_OR_RETURN(
        Stage s, load_stage(e.sub("down_blocks." + std::to_string(i)), cin, out, c.layers_per_block,
                            g, i != levels - 1 ? "downsamplers.0.conv" : nullptr, 2, 0));
    m->down_.push_back(std::move(s));
  }
  GRASPRT_ASSIGN_OR_RETURN(m->enc_mid_, load_mid(e.sub("mid_block"), c));
  GRASPRT_ASSIGN_OR_RETURN(m->enc_norm_w_, e.get("conv_norm_out.weight", Shape{boc.back()}));
  GRASPRT_ASSIGN_OR_RETURN(m->enc_norm_b_, e.get("conv_norm_out.bias", Shape{boc.back()}));
  GRASPRT_ASSIGN_OR_RETURN(m->enc_out_, load_conv(e, "conv_out", boc.back(), 2 * lc, 3, 1, 1));
  GRASPRT_ASSIGN_OR_RETURN(m->quant_, load_conv(p, "quant_conv", 2 * lc, 2 * lc, 1, 1, 0));
  GRASPRT_ASSIGN_OR_RETURN(m->post_quant_, load_conv(p, "post_quant_conv", lc, lc, 1, 1, 0));
  GRASPRT_ASSIGN_OR_RETURN(m->dec_in_, load_conv(d, "conv_in", lc, boc.back(), 3, 1, 1));
  GRASPRT_ASSIGN_OR_RETURN(m->dec_mid_, load_mid(d.sub("mid_block"), c));
  out = boc.back();
  for (int i = 0; i < levels; ++i) {
    const int cin = out;
    out = boc[static_cast<size_t>(levels - 1 - i)];
    GRASPRT_ASSIGN_OR_RETURN(
        Stage s,
        load_stage(d.sub("up_blocks." + std::to_string(i)), cin, out, c.layers_per_block + 1, g,
                   i != levels - 1 ? "upsamplers.0.conv" : nullptr, 1, 1));
    m->up_.push_back(std::move(s));
  }
  GRASPRT_ASSIGN_OR_RETURN(m->dec_norm_w_, d.get("conv_norm_out.weight", Shape{boc[0]}));
  GRASPRT_ASSIGN_OR_RETURN(m->dec_norm_b_, d.get("conv_norm_out.bias", Shape{boc[0]}));
  GRASPRT_ASSIGN_OR_RETURN(m->dec_out_, load_conv(d, "conv_out", boc[0], c.out_channels, 3, 1, 1));
  return m;
}

Result<Var> AutoencoderKL::run_mid(UNetPass& pass, const Mid& mid, const Var& x,
                                   std::string_view name) const {
  Tape& tape = *pass.tape;
  ActivationPlan* plan = pass.plan;
  namespace ad = kernels::ad;
  GRASPRT_ASSIGN_OR_RETURN(Var h, mid.r0.forward(pass, x));
  if (mid.attn) {
    const MidAttention& a = *mid.attn;
    GRASPRT_ASSIGN_OR_RETURN(Tensor nb, layers::buffer(plan, h.value.shape()));
    GRASPRT_ASSIGN_OR_RETURN(
        Var t, ad::group_norm(tape, h, a.gn_w, a.gn_b,
                              kernels::GroupNormParams{config_.norm_num_groups, kEps, false}, nb));
    GRASPRT_ASSIGN_OR_RETURN(t, layers::nchw_to_tokens(tape, plan, t));
    GRASPRT_ASSIGN_OR_RETURN(Var q, layers::linear(tape, plan, a.q, t));
    GRASPRT_ASSIGN_OR_RETURN(Var k, layers::linear(tape, plan, a.k, t));
    GRASPRT_ASSIGN_OR_RETURN(Var v, layers::linear(tape, plan, a.v, t));
    GRASPRT_ASSIGN_OR_RETURN(Tensor ob, layers::buffer(plan, q.value.shape()));
    kernels::AttentionParams ap;
    ap.heads = 1;
    GRASPRT_ASSIGN_OR_RETURN(ad::AttentionVars r,
                             ad::attention(tape, q, k, v, ap, ob, Tensor(),
                                           kernels::KernelPath::kBest, layers::scratch(plan)));
    GRASPRT_ASSIGN_OR_RETURN(Var o, layers::linear(tape, plan, a.out, r.out));
    GRASPRT_ASSIGN_OR_RETURN(o,
                             layers::tokens_to_nchw(tape, plan, o, h.value.dim(2), h.value.dim(3)));
    GRASPRT_ASSIGN_OR_RETURN(Tensor rb, layers::buffer(plan, h.value.shape()));
    GRASPRT_ASSIGN_OR_RETURN(h, ad::binary(tape, kernels::BinaryOp::kAdd, o, h, rb));
    if (pass.dump)
      GRASPRT_RETURN_IF_ERROR(pass.dump->offer(std::string(name) + ".attentions.0", h.value));
  }
  GRASPRT_ASSIGN_OR_RETURN(h, mid.r1.forward(pass, h));
  if (pass.dump) GRASPRT_RETURN_IF_ERROR(pass.dump->offer(std::string(name), h.value));
  return h;
}

Result<Tensor> AutoencoderKL::encode_mean(const Tensor& image, DumpSink* dump) const {
  const int f = config_.downscale();
  if (image.rank() != 4 || image.dim(1) != config_.in_channels || image.dim(2) % f != 0 ||
      image.dim(3) % f != 0 || image.dim(2) < f || image.dim(3) < f ||
      image.dtype() != DType::kF32) {
    return make_error(ErrorCode::kShapeMismatch,
                      "VAE encoder: image must be f32 (B, " + std::to_string(config_.in_channels) +
                          ", H, W) with H, W multiples of " + std::to_string(f) + "; got " +
                          image.describe());
  }
  Tape tape;
  tape.set_recording(false);
  tape.begin();
  UNetPass pass;
  pass.tape = &tape;
  pass.dump = dump;
  ActivationPlan* plan = nullptr;
  GRASPRT_ASSIGN_OR_RETURN(Var h, layers::conv(tape, plan, enc_in_, Var::constant(image)));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("encoder.conv_in", h.value));
  for (const Stage& s : down_) {
    for (const auto& r : s.resnets) {
      GRASPRT_ASSIGN_OR_RETURN(h, r.forward(pass, h));
    }
    if (s.resample) {
      GRASPRT_ASSIGN_OR_RETURN(Tensor padded, pad_bottom_right(h.value));
      GRASPRT_ASSIGN_OR_RETURN(h, layers::conv(tape, plan, *s.resample, Var::constant(padded)));
    }
    if (dump)
      GRASPRT_RETURN_IF_ERROR(dump_stage(*dump, "encoder.down_blocks.", &s - down_.data(),
                                         s.resample ? "downsamplers.0" : nullptr, h.value));
  }
  GRASPRT_ASSIGN_OR_RETURN(h, run_mid(pass, enc_mid_, h, "encoder.mid_block"));
  GRASPRT_ASSIGN_OR_RETURN(Tensor nb, layers::buffer(plan, h.value.shape()));
  GRASPRT_RETURN_IF_ERROR(
      kernels::group_norm(h.value, enc_norm_w_, enc_norm_b_,
                          kernels::GroupNormParams{config_.norm_num_groups, kEps, true}, nb));
  GRASPRT_ASSIGN_OR_RETURN(h, layers::conv(tape, plan, enc_out_, Var::constant(nb)));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("encoder.conv_out", h.value));
  GRASPRT_ASSIGN_OR_RETURN(h, layers::conv(tape, plan, quant_, h));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("quant_conv", h.value));
  GRASPRT_ASSIGN_OR_RETURN(Tensor mean, h.value.narrow(1, 0, config_.latent_channels));
  return mean.clone();
}

Result<Tensor> AutoencoderKL::decode(const Tensor& latent_scaled, DumpSink* dump) const {
  Tape tape;
  tape.set_recording(false);
  tape.begin();
  GRASPRT_ASSIGN_OR_RETURN(Var y, decode_pass(tape, nullptr, latent_scaled, dump));
  return y.value;
}

Status AutoencoderKL::decode(const Tensor& latent_scaled, VaeMemory& memory, Tensor& out) const {
  const std::array<int64_t, 4> key{latent_scaled.rank() == 4 ? latent_scaled.dim(0) : -1,
                                   latent_scaled.rank() == 4 ? latent_scaled.dim(1) : -1,
                                   latent_scaled.rank() == 4 ? latent_scaled.dim(2) : -1,
                                   latent_scaled.rank() == 4 ? latent_scaled.dim(3) : -1};
  GRASPRT_RETURN_IF_ERROR(memory.plan.begin(key));
  memory.tape.set_recording(false);
  memory.tape.begin();
  GRASPRT_ASSIGN_OR_RETURN(Var y, decode_pass(memory.tape, &memory.plan, latent_scaled, nullptr));
  if (out.shape() != y.value.shape() || out.dtype() != DType::kF32 || !out.is_contiguous()) {
    return make_error(ErrorCode::kShapeMismatch, "VAE decoder: output tensor is " + out.describe() +
                                                     ", expected " + y.value.describe());
  }
  GRASPRT_RETURN_IF_ERROR(out.copy_from(y.value));
  return memory.plan.end();
}

Result<Var> AutoencoderKL::decode_pass(Tape& tape, ActivationPlan* plan,
                                       const Tensor& latent_scaled, DumpSink* dump) const {
  if (latent_scaled.rank() != 4 || latent_scaled.dim(1) != config_.latent_channels ||
      latent_scaled.dim(2) < 1 || latent_scaled.dim(3) < 1 ||
      latent_scaled.dtype() != DType::kF32) {
    return make_error(ErrorCode::kShapeMismatch, "VAE decoder: latent must be f32 (B, " +
                                                     std::to_string(config_.latent_channels) +
                                                     ", h, w); got " + latent_scaled.describe());
  }
  UNetPass pass;
  pass.tape = &tape;
  pass.plan = plan;
  pass.dump = dump;
  GRASPRT_ASSIGN_OR_RETURN(Tensor z, layers::buffer(plan, latent_scaled.shape()));
  GRASPRT_RETURN_IF_ERROR(kernels::scale(latent_scaled, 1.0 / config_.scaling_factor, z));
  GRASPRT_ASSIGN_OR_RETURN(Var h, layers::conv(tape, plan, post_quant_, Var::constant(z)));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("post_quant_conv", h.value));
  GRASPRT_ASSIGN_OR_RETURN(h, layers::conv(tape, plan, dec_in_, h));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("decoder.conv_in", h.value));
  GRASPRT_ASSIGN_OR_RETURN(h, run_mid(pass, dec_mid_, h, "decoder.mid_block"));
  for (const Stage& s : up_) {
    for (const auto& r : s.resnets) {
      GRASPRT_ASSIGN_OR_RETURN(h, r.forward(pass, h));
    }
    if (s.resample) {
      GRASPRT_ASSIGN_OR_RETURN(h, layers::upsample2x(tape, plan, h));
      GRASPRT_ASSIGN_OR_RETURN(h, layers::conv(tape, plan, *s.resample, h));
    }
    if (dump)
      GRASPRT_RETURN_IF_ERROR(dump_stage(*dump, "decoder.up_blocks.", &s - up_.data(),
                                         s.resample ? "upsamplers.0" : nullptr, h.value));
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor nb, layers::buffer(plan, h.value.shape()));
  GRASPRT_RETURN_IF_ERROR(
      kernels::group_norm(h.value, dec_norm_w_, dec_norm_b_,
                          kernels::GroupNormParams{config_.norm_num_groups, kEps, true}, nb));
  GRASPRT_ASSIGN_OR_RETURN(h, layers::conv(tape, plan, dec_out_, Var::constant(nb)));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("decoder.conv_out", h.value));
  return h;
}

}  // namespace grasprt::diffusion

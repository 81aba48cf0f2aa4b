#include "models/diffusion/unet2d_condition.hpp"

#include "kernels/activations.hpp"
#include "kernels/autodiff.hpp"
#include "kernels/timestep_embedding.hpp"
#include "models/diffusion/taped_layers.hpp"

namespace grasprt::diffusion {

Result<std::unique_ptr<UNet2DConditionModel>> UNet2DConditionModel::load(
    const weights::WeightsFile& file, const std::string& prefix) {
  GRASPRT_ASSIGN_OR_RETURN(std::string json, config_json_from_metadata(file, prefix));
  auto cfg = parse_unet_config(json);
  if (!cfg) {
    Status s = cfg.status();
    return s.with_context(file.source() + ": U-Net config '" + prefix + ".config': ");
  }
  return create(ParamSource(&file, prefix), cfg.value());
}

Result<std::unique_ptr<UNet2DConditionModel>> UNet2DConditionModel::create(const ParamSource& p,
                                                                           const UNetConfig& c) {
  GRASPRT_RETURN_IF_ERROR(c.validate());
  auto m = std::make_unique<UNet2DConditionModel>();
  m->config_ = c;
  const int c0 = c.block_out_channels[0];
  GRASPRT_ASSIGN_OR_RETURN(m->conv_in_, load_conv(p, "conv_in", c.in_channels, c0, c.conv_in_kernel,
                                                  1, (c.conv_in_kernel - 1) / 2));
  GRASPRT_ASSIGN_OR_RETURN(m->time_1_,
                           load_linear(p, "time_embedding.linear_1", c0, c.time_embed_dim()));
  GRASPRT_ASSIGN_OR_RETURN(m->time_2_, load_linear(p, "time_embedding.linear_2", c.time_embed_dim(),
                                                   c.time_embed_dim()));
  int ch = c0;
  for (int i = 0; i < c.levels(); ++i) {
    GRASPRT_ASSIGN_OR_RETURN(UNetLevelBlock b, UNetLevelBlock::create_down(p, c, i, ch));
    m->down_.push_back(std::move(b));
    ch = c.block_out_channels[static_cast<size_t>(i)];
  }
  GRASPRT_ASSIGN_OR_RETURN(m->mid_, UNetLevelBlock::create_mid(p, c));
  for (int i = 0; i < c.levels(); ++i) {
    GRASPRT_ASSIGN_OR_RETURN(UNetLevelBlock b, UNetLevelBlock::create_up(p, c, i, ch));
    m->up_.push_back(std::move(b));
    ch = c.block_out_channels[static_cast<size_t>(c.levels() - 1 - i)];
  }
  GRASPRT_ASSIGN_OR_RETURN(m->norm_out_w_, p.get("conv_norm_out.weight", Shape{c0}));
  GRASPRT_ASSIGN_OR_RETURN(m->norm_out_b_, p.get("conv_norm_out.bias", Shape{c0}));
  GRASPRT_ASSIGN_OR_RETURN(m->conv_out_,
                           load_conv(p, "conv_out", c0, c.out_channels, c.conv_out_kernel, 1,
                                     (c.conv_out_kernel - 1) / 2));
  return m;
}

Status UNet2DConditionModel::check_inputs(const Shape& s, const Tensor& ctx) const {
  const int64_t down = int64_t{1} << (config_.levels() - 1);
  if (s.rank() != 4 || s[1] != config_.in_channels || s[2] < down || s[3] < down ||
      s[2] % down != 0 || s[3] % down != 0) {
    return make_error(ErrorCode::kShapeMismatch,
                      "U-Net sample must be (B, " + std::to_string(config_.in_channels) +
                          ", H, W) with H, W multiples of " + std::to_string(down) + "; got " +
                          s.to_string());
  }
  if (ctx.rank() != 3 || ctx.dim(0) != s[0] || ctx.dim(2) != config_.cross_attention_dim ||
      ctx.dim(1) < 1 || ctx.dtype() != DType::kF32 || !ctx.is_contiguous()) {
    return make_error(ErrorCode::kShapeMismatch,
                      "U-Net context must be contiguous f32 (" + std::to_string(s[0]) + ", L, " +
                          std::to_string(config_.cross_attention_dim) + "); got " + ctx.describe());
  }
  return Status::ok();
}

Result<Tensor> UNet2DConditionModel::forward(const Tensor& sample, double t, const Tensor& context,
                                             DumpSink* dump) const {
  Tape tape;
  tape.set_recording(false);
  tape.begin();
  GRASPRT_ASSIGN_OR_RETURN(
      Var y, forward(tape, Var::constant(sample), t, context, nullptr, nullptr, dump));
  return y.value;
}

size_t UNet2DConditionModel::plan_key(const Shape& sample, const Shape& context, int64_t tag,
                                      PlanKey& key) {
  size_t n = 0;
  for (int i = 0; i < sample.rank(); ++i) key[n++] = sample[i];
  for (int i = 0; i < context.rank(); ++i) key[n++] = context[i];
  key[n++] = tag;
  return n;
}

Status UNet2DConditionModel::forward(const Tensor& sample, double t, const Tensor& context,
                                     UNetMemory& memory, Tensor& out) const {
  PlanKey key{};
  const size_t nk = plan_key(sample.shape(), context.shape(), -1, key);
  GRASPRT_RETURN_IF_ERROR(memory.plan.begin({key.data(), nk}));
  memory.tape.set_recording(false);
  memory.tape.begin();
  Status st = [&]() -> Status {
    GRASPRT_ASSIGN_OR_RETURN(
        Var y, forward(memory.tape, Var::constant(sample), t, context, nullptr, &memory));
    if (out.shape() != y.value.shape() || out.dtype() != DType::kF32 || !out.is_contiguous()) {
      return make_error(
          ErrorCode::kShapeMismatch,
          "U-Net forward: output tensor is " + out.describe() + ", expected " + y.value.describe());
    }
    return out.copy_from(y.value);
  }();
  GRASPRT_RETURN_IF_ERROR(st);
  return memory.plan.end();
}

Result<Var> UNet2DConditionModel::forward(Tape& tape, const Var& sample, double t,
                                          const Tensor& context, AttentionCapture* capture,
                                          UNetMemory* memory, DumpSink* dump) const {
  namespace ad = kernels::ad;
  GRASPRT_RETURN_IF_ERROR(check_inputs(sample.value.shape(), context));
  const int64_t batch = sample.value.dim(0);
  UNetPass pass;
  pass.tape = &tape;
  ActivationPlan* plan = memory ? &memory->plan : nullptr;
  pass.plan = plan;
  pass.context = Var::constant(context);
  pass.capture = capture;
  pass.dump = dump;
  if (capture) {
    capture->maps.assign(capture->names.size(), Var{});
    capture->heads.assign(capture->names.size(), 0);
    capture->found = 0;
  }
  // Time embedding (a constant of the pass).
  {
    GRASPRT_ASSIGN_OR_RETURN(Tensor ts, layers::buffer(plan, Shape{batch}));
    for (int64_t b = 0; b < batch; ++b) ts.data<float>()[b] = static_cast<float>(t);
    kernels::TimestepEmbeddingParams tp;
    tp.dim = config_.block_out_channels[0];
    tp.flip_sin_to_cos = config_.flip_sin_to_cos;
    tp.downscale_freq_shift = config_.freq_shift;
    GRASPRT_ASSIGN_OR_RETURN(Tensor emb, layers::buffer(plan, Shape{batch, tp.dim}));
    GRASPRT_RETURN_IF_ERROR(kernels::timestep_embedding(ts, tp, emb));
    GRASPRT_ASSIGN_OR_RETURN(Var h, layers::linear(tape, plan, time_1_, Var::constant(emb)));
    GRASPRT_RETURN_IF_ERROR(kernels::activation(kernels::Activation::kSilu, h.value, h.value));
    GRASPRT_ASSIGN_OR_RETURN(Var temb, layers::linear(tape, plan, time_2_, h));
    if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("time_embedding", temb.value));
    GRASPRT_ASSIGN_OR_RETURN(Tensor ts2, layers::buffer(plan, temb.value.shape()));
    GRASPRT_RETURN_IF_ERROR(kernels::activation(kernels::Activation::kSilu, temb.value, ts2));
    pass.temb_silu = Var::constant(ts2);
  }
  Var x = sample;
  if (config_.center_input_sample) {
    GRASPRT_ASSIGN_OR_RETURN(Tensor cb, layers::buffer(plan, x.value.shape()));
    GRASPRT_ASSIGN_OR_RETURN(x, ad::scale(tape, x, 2.0, cb));
    GRASPRT_ASSIGN_OR_RETURN(Tensor cb2, layers::buffer(plan, x.value.shape()));
    GRASPRT_ASSIGN_OR_RETURN(Tensor ones, layers::buffer(plan, Shape{1}));
    ones.data<float>()[0] = -1.0f;
    GRASPRT_ASSIGN_OR_RETURN(
        x, ad::binary(tape, kernels::BinaryOp::kAdd, x, Var::constant(ones), cb2));
  }
  GRASPRT_ASSIGN_OR_RETURN(Var h, layers::conv(tape, plan, conv_in_, x));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("conv_in", h.value));
  std::vector<Var> local_skips;
  std::vector<Var>& skips = memory ? memory->skips : local_skips;
  skips.clear();
  skips.push_back(h);
  for (const auto& b : down_) {
    GRASPRT_ASSIGN_OR_RETURN(h, b.forward(pass, h, skips));
    if (pass.stopped) return h;
  }
  GRASPRT_ASSIGN_OR_RETURN(h, mid_.forward(pass, h, skips));
  if (pass.stopped) return h;
  for (const auto& b : up_) {
    GRASPRT_ASSIGN_OR_RETURN(h, b.forward(pass, h, skips));
    if (pass.stopped) return h;
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor nb, layers::buffer(plan, h.value.shape()));
  GRASPRT_ASSIGN_OR_RETURN(
      h, ad::group_norm(tape, h, norm_out_w_, norm_out_b_,
                        kernels::GroupNormParams{config_.norm_num_groups, config_.norm_eps, true},
                        nb));
  GRASPRT_ASSIGN_OR_RETURN(Var y, layers::conv(tape, plan, conv_out_, h));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("conv_out", y.value));
  return y;
}

}  // namespace grasprt::diffusion

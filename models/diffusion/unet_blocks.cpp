#include "models/diffusion/unet_blocks.hpp"

#include "models/diffusion/taped_layers.hpp"

namespace grasprt::diffusion {

Result<UNetLevelBlock> UNetLevelBlock::create_down(const ParamSource& root, const UNetConfig& c,
                                                   int level, int in_ch) {
  UNetLevelBlock b;
  b.kind_ = Kind::kDown;
  const std::string name = "down_blocks." + std::to_string(level);
  b.name_ = name;
  b.resample_name_ = name + ".downsamplers.0";
  const ParamSource p = root.sub(name);
  const int out = c.block_out_channels[static_cast<size_t>(level)];
  const bool attn = c.down_block_types[static_cast<size_t>(level)] == DownBlockType::kCrossAttnDown;
  for (int i = 0; i < c.layers_per_block[static_cast<size_t>(level)]; ++i) {
    const std::string r = "resnets." + std::to_string(i);
    GRASPRT_ASSIGN_OR_RETURN(
        ResnetBlock2D rb, ResnetBlock2D::create(p.sub(r), i == 0 ? in_ch : out, out,
                                                c.time_embed_dim(), c.norm_num_groups, c.norm_eps));
    b.resnets_.push_back(std::move(rb));
    if (attn) {
      const std::string a = "attentions." + std::to_string(i);
      GRASPRT_ASSIGN_OR_RETURN(
          Transformer2D t,
          Transformer2D::create(
              p.sub(a), name + "." + a, out, c.num_heads[static_cast<size_t>(level)],
              c.cross_attention_dim, c.norm_num_groups,
              c.transformer_layers_per_block[static_cast<size_t>(level)], c.use_linear_projection));
      b.attentions_.push_back(std::move(t));
    }
  }
  if (level + 1 < c.levels()) {
    GRASPRT_ASSIGN_OR_RETURN(kernels::Conv conv, load_conv(p, "downsamplers.0.conv", out, out, 3, 2,
                                                           c.downsample_padding));
    b.resample_conv_ = std::move(conv);
  }
  return b;
}

Result<UNetLevelBlock> UNetLevelBlock::create_mid(const ParamSource& root, const UNetConfig& c) {
  UNetLevelBlock b;
  b.kind_ = Kind::kMid;
  b.name_ = "mid_block";
  const ParamSource p = root.sub("mid_block");
  const int ch = c.block_out_channels.back();
  const size_t last = c.block_out_channels.size() - 1;
  for (int i = 0; i < 2; ++i) {
    GRASPRT_ASSIGN_OR_RETURN(
        ResnetBlock2D rb,
        ResnetBlock2D::create(p.sub("resnets." + std::to_string(i)), ch, ch, c.time_embed_dim(),
                              c.norm_num_groups, c.norm_eps, c.mid_block_scale_factor));
    b.resnets_.push_back(std::move(rb));
  }
  GRASPRT_ASSIGN_OR_RETURN(
      Transformer2D t,
      Transformer2D::create(p.sub("attentions.0"), "mid_block.attentions.0", ch, c.num_heads[last],
                            c.cross_attention_dim, c.norm_num_groups,
                            c.transformer_layers_per_block[last], c.use_linear_projection));
  b.attentions_.push_back(std::move(t));
  return b;
}

Result<UNetLevelBlock> UNetLevelBlock::create_up(const ParamSource& root, const UNetConfig& c,
                                                 int index, int prev_ch) {
  UNetLevelBlock b;
  b.kind_ = Kind::kUp;
  const int n = c.levels();
  const auto lvl = static_cast<size_t>(n - 1 - index);  // the down level this mirrors
  const std::string name = "up_blocks." + std::to_string(index);
  b.name_ = name;
  b.resample_name_ = name + ".upsamplers.0";
  const ParamSource p = root.sub(name);
  const int out = c.block_out_channels[lvl];
  const int skip_in = c.block_out_channels[static_cast<size_t>(std::max(0, n - 2 - index))];
  const bool attn = c.up_block_types[static_cast<size_t>(index)] == UpBlockType::kCrossAttnUp;
  const int layers = c.layers_per_block[lvl] + 1;
  for (int i = 0; i < layers; ++i) {
    const int res_skip = i == layers - 1 ? skip_in : out;
    const int res_in = i == 0 ? prev_ch : out;
    const std::string r = "resnets." + std::to_string(i);
    GRASPRT_ASSIGN_OR_RETURN(
        ResnetBlock2D rb, ResnetBlock2D::create(p.sub(r), res_in + res_skip, out,
                                                c.time_embed_dim(), c.norm_num_groups, c.norm_eps));
    b.resnets_.push_back(std::move(rb));
    if (attn) {
      const std::string a = "attentions." + std::to_string(i);
      GRASPRT_ASSIGN_OR_RETURN(
          Transformer2D t,
          Transformer2D::create(p.sub(a), name + "." + a, out, c.num_heads[lvl],
                                c.cross_attention_dim, c.norm_num_groups,
                                c.transformer_layers_per_block[lvl], c.use_linear_projection));
      b.attentions_.push_back(std::move(t));
    }
  }
  if (index + 1 < n) {
    GRASPRT_ASSIGN_OR_RETURN(kernels::Conv conv,
                             load_conv(p, "upsamplers.0.conv", out, out, 3, 1, 1));
    b.resample_conv_ = std::move(conv);
  }
  return b;
}

Result<Var> UNetLevelBlock::forward(UNetPass& pass, const Var& x, std::vector<Var>& skips) const {
  Tape& tape = *pass.tape;
  ActivationPlan* plan = pass.plan;
  Var h = x;
  if (kind_ == Kind::kMid) {
    GRASPRT_ASSIGN_OR_RETURN(h, resnets_[0].forward(pass, h));
    GRASPRT_ASSIGN_OR_RETURN(h, attentions_[0].forward(pass, h));
    if (pass.stopped) return h;
    GRASPRT_ASSIGN_OR_RETURN(h, resnets_[1].forward(pass, h));
    if (pass.dump) GRASPRT_RETURN_IF_ERROR(pass.dump->offer(name_, h.value));
    return h;
  }
  for (size_t i = 0; i < resnets_.size(); ++i) {
    if (kind_ == Kind::kUp) {
      if (skips.empty()) return make_error(ErrorCode::kInternal, "U-Net skip stack underflow");
      GRASPRT_ASSIGN_OR_RETURN(h, layers::concat2(tape, plan, h, skips.back()));
      skips.pop_back();
    }
    GRASPRT_ASSIGN_OR_RETURN(h, resnets_[i].forward(pass, h));
    if (!attentions_.empty()) {
      GRASPRT_ASSIGN_OR_RETURN(h, attentions_[i].forward(pass, h));
      if (pass.stopped) return h;
    }
    if (kind_ == Kind::kDown) skips.push_back(h);
  }
  if (resample_conv_) {
    if (kind_ == Kind::kUp) {
      GRASPRT_ASSIGN_OR_RETURN(h, layers::upsample2x(tape, plan, h));
    }
    GRASPRT_ASSIGN_OR_RETURN(h, layers::conv(tape, plan, *resample_conv_, h));
    if (pass.dump) GRASPRT_RETURN_IF_ERROR(pass.dump->offer(resample_name_, h.value));
    if (kind_ == Kind::kDown) skips.push_back(h);
  }
  if (pass.dump) GRASPRT_RETURN_IF_ERROR(pass.dump->offer(name_, h.value));
  return h;
}

}  // namespace grasprt::diffusion

// diffusers ResnetBlock2D (time_embedding_norm "default", SiLU):
//   h = conv1(silu(norm1(x))) + time_emb_proj(silu(temb))[:, :, None, None]
//   h = conv2(silu(norm2(h)));  y = (shortcut(x) + h) / output_scale_factor
// shortcut = conv_shortcut (1x1) when in != out channels. x: (B, Cin, H, W).
// temb_dim 0: no time embedding (the VAE's blocks).
#pragma once

#include "kernels/conv.hpp"
#include "kernels/linear.hpp"
#include "models/diffusion/model_params.hpp"
#include "models/diffusion/unet_forward_context.hpp"

namespace grasprt::diffusion {

class ResnetBlock2D {
 public:
  // `p` is the block's prefix (e.g. "down_blocks.0.resnets.1"); its
  // module_name() is the output's dump name.
  static Result<ResnetBlock2D> create(const ParamSource& p, int cin, int cout, int temb_dim,
                                      int groups, double eps, double output_scale_factor = 1.0);
  Result<Var> forward(UNetPass& pass, const Var& x) const;

 private:
  std::string name_;  // module path inside the model (the dump name)
  int64_t groups_ = 32;
  double eps_ = 1e-5, scale_ = 1.0;
  Tensor norm1_w_, norm1_b_, norm2_w_, norm2_b_;
  kernels::Conv conv1_, conv2_, shortcut_;
  kernels::Linear temb_proj_;
  bool has_shortcut_ = false;
  bool has_temb_ = false;
};

// Loads "<name>.weight" / "<name>.bias" of a Conv2d / Linear and packs them.
Result<kernels::Conv> load_conv(const ParamSource& p, const std::string& name, int cin, int cout,
                                int k, int stride, int padding);
Result<kernels::Linear> load_linear(const ParamSource& p, const std::string& name, int in, int out,
                                    bool bias = true);

}  // namespace grasprt::diffusion

// diffusers Transformer2DModel with BasicTransformerBlocks (the spatial
// transformer of CrossAttn*Block2D / UNetMidBlock2DCrossAttn):
//   h = proj_in(norm(x)) (GroupNorm eps 1e-6; proj 1x1 conv or linear) as
//   (B, H*W, C) tokens; per block: h += attn1(norm1 h); h += attn2(norm2 h,
//   context); h += ff(norm3 h) (GEGLU, inner 4C); y = proj_out(h) + x.
// Attention: to_q/to_k/to_v without bias, to_out.0 with bias, heads split
// the channels (head h owns [h*d, (h+1)*d)), scale 1/sqrt(d).
#pragma once

#include <string>
#include <vector>

#include "kernels/conv.hpp"
#include "kernels/linear.hpp"
#include "models/diffusion/model_params.hpp"
#include "models/diffusion/unet_forward_context.hpp"

namespace grasprt::diffusion {

class AttentionLayer {
 public:
  // `name` is the module's full name (for AttentionCapture).
  static Result<AttentionLayer> create(const ParamSource& p, std::string name, int dim,
                                       int context_dim, int heads);
  // context: undefined Var for self-attention.
  Result<Var> forward(UNetPass& pass, const Var& x, const Var* context) const;

 private:
  // "<name>.probs": the head-mean probabilities, computed for a dump only
  // when requested (aside from the pass's planned buffers).
  Status dump_probs(DumpSink& dump, const Tensor& captured, const Var& q, const Var& k,
                    const Var& v) const;
  std::string name_, probs_name_;
  int heads_ = 1;
  kernels::Linear q_, k_, v_, out_;
};

class Transformer2D {
 public:
  // `p`: the module prefix ("down_blocks.0.attentions.1"), `name` the same
  // without the weights-file prefix.
  static Result<Transformer2D> create(const ParamSource& p, const std::string& name, int channels,
                                      int heads, int context_dim, int groups, int layers,
                                      bool linear_projection);
  Result<Var> forward(UNetPass& pass, const Var& x) const;

 private:
  struct Block {
    std::string name;  // "<transformer>.transformer_blocks.i"
    Tensor ln1_w, ln1_b, ln2_w, ln2_b, ln3_w, ln3_b;
    AttentionLayer attn1, attn2;
    kernels::Linear ff_in, ff_out;
  };
  std::string name_;
  int64_t groups_ = 32;
  bool linear_proj_ = false;
  Tensor norm_w_, norm_b_;
  kernels::Conv proj_in_conv_, proj_out_conv_;
  kernels::Linear proj_in_lin_, proj_out_lin_;
  std::vector<Block> blocks_;
};

}  // namespace grasprt::diffusion

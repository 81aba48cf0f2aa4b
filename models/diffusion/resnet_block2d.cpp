#include "models/diffusion/resnet_block2d.hpp"

#include "kernels/autodiff.hpp"
#include "models/diffusion/taped_layers.hpp"

namespace grasprt::diffusion {

Result<kernels::Conv> load_conv(const ParamSource& p, const std::string& name, int cin, int cout,
                                int k, int stride, int padding) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor w, p.get(name + ".weight", Shape{cout, cin, k, k}));
  GRASPRT_ASSIGN_OR_RETURN(Tensor b, p.get(name + ".bias", Shape{cout}));
  auto conv = kernels::Conv::create(w, b, kernels::ConvParams{stride, padding},
                                    kernels::KernelPath::kBest, p.with_vjp());
  p.release(w);  // packed: the file's copy is not read again
  return conv;
}

Result<kernels::Linear> load_linear(const ParamSource& p, const std::string& name, int in, int out,
                                    bool bias) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor w, p.get(name + ".weight", Shape{out, in}));
  Tensor b;
  if (bias) {
    GRASPRT_ASSIGN_OR_RETURN(b, p.get(name + ".bias", Shape{out}));
  }
  auto lin = kernels::Linear::create(w, b, kernels::KernelPath::kBest, p.with_vjp());
  p.release(w);  // packed: the file's copy is not read again
  return lin;
}

Result<ResnetBlock2D> ResnetBlock2D::create(const ParamSource& p, int cin, int cout, int temb_dim,
                                            int groups, double eps, double output_scale_factor) {
  ResnetBlock2D r;
  r.name_ = p.module_name();
  r.groups_ = groups;
  r.eps_ = eps;
  r.scale_ = output_scale_factor;
  GRASPRT_ASSIGN_OR_RETURN(r.norm1_w_, p.get("norm1.weight", Shape{cin}));
  GRASPRT_ASSIGN_OR_RETURN(r.norm1_b_, p.get("norm1.bias", Shape{cin}));
  GRASPRT_ASSIGN_OR_RETURN(r.conv1_, load_conv(p, "conv1", cin, cout, 3, 1, 1));
  if (temb_dim > 0) {
    r.has_temb_ = true;
    GRASPRT_ASSIGN_OR_RETURN(r.temb_proj_, load_linear(p, "time_emb_proj", temb_dim, cout));
  }
  GRASPRT_ASSIGN_OR_RETURN(r.norm2_w_, p.get("norm2.weight", Shape{cout}));
  GRASPRT_ASSIGN_OR_RETURN(r.norm2_b_, p.get("norm2.bias", Shape{cout}));
  GRASPRT_ASSIGN_OR_RETURN(r.conv2_, load_conv(p, "conv2", cout, cout, 3, 1, 1));
  if (cin != cout) {
    r.has_shortcut_ = true;
    GRASPRT_ASSIGN_OR_RETURN(r.shortcut_, load_conv(p, "conv_shortcut", cin, cout, 1, 1, 0));
  }
  return r;
}

Result<Var> ResnetBlock2D::forward(UNetPass& pass, const Var& x) const {
  Tape& tape = *pass.tape;
  ActivationPlan* plan = pass.plan;
  namespace ad = kernels::ad;
  const kernels::GroupNormParams gn{groups_, eps_, true};
  GRASPRT_ASSIGN_OR_RETURN(Tensor b1, layers::buffer(plan, x.value.shape()));
  GRASPRT_ASSIGN_OR_RETURN(Var h, ad::group_norm(tape, x, norm1_w_, norm1_b_, gn, b1));
  GRASPRT_ASSIGN_OR_RETURN(h, layers::conv(tape, plan, conv1_, h));
  if (has_temb_) {
    GRASPRT_ASSIGN_OR_RETURN(Var t, layers::linear(tape, plan, temb_proj_, pass.temb_silu));
    GRASPRT_ASSIGN_OR_RETURN(Tensor t4,
                             t.value.reshape(Shape{t.value.dim(0), t.value.dim(1), 1, 1}));
    GRASPRT_ASSIGN_OR_RETURN(Tensor b2, layers::buffer(plan, h.value.shape()));
    GRASPRT_ASSIGN_OR_RETURN(h,
                             ad::binary(tape, kernels::BinaryOp::kAdd, h, Var::constant(t4), b2));
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor b3, layers::buffer(plan, h.value.shape()));
  GRASPRT_ASSIGN_OR_RETURN(h, ad::group_norm(tape, h, norm2_w_, norm2_b_, gn, b3));
  GRASPRT_ASSIGN_OR_RETURN(h, layers::conv(tape, plan, conv2_, h));
  Var s = x;
  if (has_shortcut_) {
    GRASPRT_ASSIGN_OR_RETURN(s, layers::conv(tape, plan, shortcut_, x));
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor b4, layers::buffer(plan, h.value.shape()));
  GRASPRT_ASSIGN_OR_RETURN(Var y, ad::binary(tape, kernels::BinaryOp::kAdd, s, h, b4));
  if (scale_ != 1.0) {
    GRASPRT_ASSIGN_OR_RETURN(Tensor b5, layers::buffer(plan, y.value.shape()));
    GRASPRT_ASSIGN_OR_RETURN(y, ad::scale(tape, y, 1.0 / scale_, b5));
  }
  if (pass.dump) GRASPRT_RETURN_IF_ERROR(pass.dump->offer(name_, y.value));
  return y;
}

}  // namespace grasprt::diffusion

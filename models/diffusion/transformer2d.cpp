#include "models/diffusion/transformer2d.hpp"

#include <algorithm>

#include "kernels/attention.hpp"
#include "kernels/autodiff.hpp"
#include "models/diffusion/resnet_block2d.hpp"
#include "models/diffusion/taped_layers.hpp"

namespace grasprt::diffusion {
namespace ad = kernels::ad;

Result<AttentionLayer> AttentionLayer::create(const ParamSource& p, std::string name, int dim,
                                              int context_dim, int heads) {
  if (heads < 1 || dim % heads != 0) {
    return make_error(ErrorCode::kInvalidArgument, name + ": " + std::to_string(dim) +
                                                       " channels do not split into " +
                                                       std::to_string(heads) + " heads");
  }
  AttentionLayer a;
  a.name_ = std::move(name);
  a.probs_name_ = a.name_ + ".probs";
  a.heads_ = heads;
  GRASPRT_ASSIGN_OR_RETURN(a.q_, load_linear(p, "to_q", dim, dim, false));
  GRASPRT_ASSIGN_OR_RETURN(a.k_, load_linear(p, "to_k", context_dim, dim, false));
  GRASPRT_ASSIGN_OR_RETURN(a.v_, load_linear(p, "to_v", context_dim, dim, false));
  GRASPRT_ASSIGN_OR_RETURN(a.out_, load_linear(p, "to_out.0", dim, dim));
  return a;
}

Result<Var> AttentionLayer::forward(UNetPass& pass, const Var& x, const Var* context) const {
  Tape& tape = *pass.tape;
  ActivationPlan* plan = pass.plan;
  const Var& src = context ? *context : x;
  GRASPRT_ASSIGN_OR_RETURN(Var q, layers::linear(tape, plan, q_, x));
  GRASPRT_ASSIGN_OR_RETURN(Var k, layers::linear(tape, plan, k_, src));
  GRASPRT_ASSIGN_OR_RETURN(Var v, layers::linear(tape, plan, v_, src));
  GRASPRT_ASSIGN_OR_RETURN(Tensor o, layers::buffer(plan, q.value.shape()));
  AttentionCapture* cap = pass.capture;
  int slot = -1;
  if (cap) {
    auto it = std::find(cap->names.begin(), cap->names.end(), name_);
    if (it != cap->names.end()) slot = static_cast<int>(it - cap->names.begin());
  }
  Tensor probs;
  if (slot >= 0) {
    GRASPRT_ASSIGN_OR_RETURN(
        probs, layers::buffer(plan, Shape{q.value.dim(0), q.value.dim(1), k.value.dim(1)}));
  }
  kernels::AttentionParams ap;
  ap.heads = heads_;
  GRASPRT_ASSIGN_OR_RETURN(ad::AttentionVars r,
                           ad::attention(tape, q, k, v, ap, o, probs, kernels::KernelPath::kBest,
                                         layers::scratch(plan)));
  if (slot >= 0) {
    cap->maps[static_cast<size_t>(slot)] = r.probs;
    cap->heads[static_cast<size_t>(slot)] = heads_;
    if (++cap->found == static_cast<int>(cap->names.size()) && cap->stop_after_last)
      pass.stopped = true;
  }
  if (pass.dump) {
    GRASPRT_RETURN_IF_ERROR(dump_probs(*pass.dump, slot >= 0 ? r.probs.value : Tensor(), q, k, v));
  }
  GRASPRT_ASSIGN_OR_RETURN(Var y, layers::linear(tape, plan, out_, r.out));
  if (pass.dump) GRASPRT_RETURN_IF_ERROR(pass.dump->offer(name_, y.value));
  return y;
}

Status AttentionLayer::dump_probs(DumpSink& dump, const Tensor& captured, const Var& q,
                                  const Var& k, const Var& v) const {
  if (dump.is_listing()) {
    dump.note(probs_name_);
    return Status::ok();
  }
  if (!dump.wants(probs_name_)) return Status::ok();
  if (captured.defined()) return dump.offer(probs_name_, captured);
  // A second attention into private buffers: the pass's own (planned)
  // requests and results stay exactly as without the dump.
  GRASPRT_ASSIGN_OR_RETURN(Tensor o, Tensor::empty(q.value.shape(), DType::kF32));
  GRASPRT_ASSIGN_OR_RETURN(
      Tensor p, Tensor::empty(Shape{q.value.dim(0), q.value.dim(1), k.value.dim(1)}, DType::kF32));
  kernels::AttentionParams ap;
  ap.heads = heads_;
  GRASPRT_RETURN_IF_ERROR(kernels::attention(q.value, k.value, v.value, ap, o, nullptr, &p));
  return dump.offer(probs_name_, p);
}

Result<Transformer2D> Transformer2D::create(const ParamSource& p, const std::string& name,
                                            int channels, int heads, int context_dim, int groups,
                                            int layers_n, bool linear_projection) {
  Transformer2D t;
  t.name_ = name;
  t.groups_ = groups;
  t.linear_proj_ = linear_projection;
  const int c = channels;
  GRASPRT_ASSIGN_OR_RETURN(t.norm_w_, p.get("norm.weight", Shape{c}));
  GRASPRT_ASSIGN_OR_RETURN(t.norm_b_, p.get("norm.bias", Shape{c}));
  if (linear_projection) {
    GRASPRT_ASSIGN_OR_RETURN(t.proj_in_lin_, load_linear(p, "proj_in", c, c));
    GRASPRT_ASSIGN_OR_RETURN(t.proj_out_lin_, load_linear(p, "proj_out", c, c));
  } else {
    GRASPRT_ASSIGN_OR_RETURN(t.proj_in_conv_, load_conv(p, "proj_in", c, c, 1, 1, 0));
    GRASPRT_ASSIGN_OR_RETURN(t.proj_out_conv_, load_conv(p, "proj_out", c, c, 1, 1, 0));
  }
  for (int i = 0; i < layers_n; ++i) {
    const std::string bn = "transformer_blocks." + std::to_string(i);
    const ParamSource bp = p.sub(bn);
    Block b;
    b.name = name + "." + bn;
    GRASPRT_ASSIGN_OR_RETURN(b.ln1_w, bp.get("norm1.weight", Shape{c}));
    GRASPRT_ASSIGN_OR_RETURN(b.ln1_b, bp.get("norm1.bias", Shape{c}));
    GRASPRT_ASSIGN_OR_RETURN(b.ln2_w, bp.get("norm2.weight", Shape{c}));
    GRASPRT_ASSIGN_OR_RETURN(b.ln2_b, bp.get("norm2.bias", Shape{c}));
    GRASPRT_ASSIGN_OR_RETURN(b.ln3_w, bp.get("norm3.weight", Shape{c}));
    GRASPRT_ASSIGN_OR_RETURN(b.ln3_b, bp.get("norm3.bias", Shape{c}));
    GRASPRT_ASSIGN_OR_RETURN(
        b.attn1, AttentionLayer::create(bp.sub("attn1"), name + "." + bn + ".attn1", c, c, heads));
    GRASPRT_ASSIGN_OR_RETURN(
        b.attn2,
        AttentionLayer::create(bp.sub("attn2"), name + "." + bn + ".attn2", c, context_dim, heads));
    GRASPRT_ASSIGN_OR_RETURN(b.ff_in, load_linear(bp, "ff.net.0.proj", c, 8 * c));
    GRASPRT_ASSIGN_OR_RETURN(b.ff_out, load_linear(bp, "ff.net.2", 4 * c, c));
    t.blocks_.push_back(std::move(b));
  }
  return t;
}

namespace {
Result<Var> residual(Tape& tape, ActivationPlan* plan, const Var& a, const Var& b) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor o, layers::buffer(plan, a.value.shape()));
  return ad::binary(tape, kernels::BinaryOp::kAdd, a, b, o);
}
Result<Var> ln(Tape& tape, ActivationPlan* plan, const Var& x, const Tensor& w, const Tensor& b) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor o, layers::buffer(plan, x.value.shape()));
  return ad::layer_norm(tape, x, w, b, 1e-5, o);
}
}  // namespace

Result<Var> Transformer2D::forward(UNetPass& pass, const Var& x) const {
  Tape& tape = *pass.tape;
  ActivationPlan* plan = pass.plan;
  const int64_t h = x.value.dim(2), w = x.value.dim(3);
  GRASPRT_ASSIGN_OR_RETURN(Tensor nb, layers::buffer(plan, x.value.shape()));
  GRASPRT_ASSIGN_OR_RETURN(Var t,
                           ad::group_norm(tape, x, norm_w_, norm_b_,
                                          kernels::GroupNormParams{groups_, 1e-6, false}, nb));
  if (linear_proj_) {
    GRASPRT_ASSIGN_OR_RETURN(t, layers::nchw_to_tokens(tape, plan, t));
    GRASPRT_ASSIGN_OR_RETURN(t, layers::linear(tape, plan, proj_in_lin_, t));
  } else {
    GRASPRT_ASSIGN_OR_RETURN(t, layers::conv(tape, plan, proj_in_conv_, t));
    GRASPRT_ASSIGN_OR_RETURN(t, layers::nchw_to_tokens(tape, plan, t));
  }
  for (const Block& b : blocks_) {
    GRASPRT_ASSIGN_OR_RETURN(Var n1, ln(tape, plan, t, b.ln1_w, b.ln1_b));
    GRASPRT_ASSIGN_OR_RETURN(Var a1, b.attn1.forward(pass, n1, nullptr));
    if (pass.stopped) return a1;
    GRASPRT_ASSIGN_OR_RETURN(t, residual(tape, plan, a1, t));
    GRASPRT_ASSIGN_OR_RETURN(Var n2, ln(tape, plan, t, b.ln2_w, b.ln2_b));
    GRASPRT_ASSIGN_OR_RETURN(Var a2, b.attn2.forward(pass, n2, &pass.context));
    if (pass.stopped) return a2;
    GRASPRT_ASSIGN_OR_RETURN(t, residual(tape, plan, a2, t));
    GRASPRT_ASSIGN_OR_RETURN(Var n3, ln(tape, plan, t, b.ln3_w, b.ln3_b));
    GRASPRT_ASSIGN_OR_RETURN(Var f, layers::linear(tape, plan, b.ff_in, n3));
    Shape gs = f.value.shape();
    gs[gs.rank() - 1] /= 2;
    GRASPRT_ASSIGN_OR_RETURN(Tensor gb, layers::buffer(plan, gs));
    GRASPRT_ASSIGN_OR_RETURN(f, ad::geglu(tape, f, gb));
    GRASPRT_ASSIGN_OR_RETURN(f, layers::linear(tape, plan, b.ff_out, f));
    GRASPRT_ASSIGN_OR_RETURN(t, residual(tape, plan, f, t));
    if (pass.dump) GRASPRT_RETURN_IF_ERROR(pass.dump->offer(b.name, t.value));
  }
  if (linear_proj_) {
    GRASPRT_ASSIGN_OR_RETURN(t, layers::linear(tape, plan, proj_out_lin_, t));
    GRASPRT_ASSIGN_OR_RETURN(t, layers::tokens_to_nchw(tape, plan, t, h, w));
  } else {
    GRASPRT_ASSIGN_OR_RETURN(t, layers::tokens_to_nchw(tape, plan, t, h, w));
    GRASPRT_ASSIGN_OR_RETURN(t, layers::conv(tape, plan, proj_out_conv_, t));
  }
  GRASPRT_ASSIGN_OR_RETURN(Var y, residual(tape, plan, t, x));
  if (pass.dump) GRASPRT_RETURN_IF_ERROR(pass.dump->offer(name_, y.value));
  return y;
}

}  // namespace grasprt::diffusion

#include "kernels/autodiff.hpp"

#include <bit>
#include <cstdint>
#include <cstring>

namespace grasprt::kernels::ad {
namespace {

KernelPath path_of(const BackwardContext& c, int i) {
  return static_cast<KernelPath>(static_cast<int>(c.param(i)));
}
double path_param(KernelPath p) {
  return static_cast<double>(static_cast<int>(p));
}

// ---- backward functions: params[0] is always the KernelPath ----
Status activation_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  return kernels::activation_vjp(static_cast<Activation>(static_cast<int>(c.param(1))), c.saved(0),
                                 c.grad_output(0), dx, path_of(c, 0));
}
Status geglu_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  return kernels::geglu_vjp(c.saved(0), c.grad_output(0), dx, path_of(c, 0));
}
Status group_norm_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  const GroupNormParams p{static_cast<int64_t>(c.param(1)), c.param(2), c.param(3) != 0};
  // saved: 0 = x, 1 = gamma, 2 = beta, 3 = the forward's per-group [mean, rstd]
  return kernels::group_norm_vjp(c.saved(0), c.saved(1), c.saved(2), p, c.grad_output(0), dx,
                                 path_of(c, 0), &c.saved(3));
}
Status layer_norm_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  return kernels::layer_norm_vjp(c.saved(0), c.saved(1), c.saved(2), c.param(1), c.grad_output(0),
                                 dx, path_of(c, 0));
}
// saved: 0 = a (or a shape-only view), 1 = b
Status binary_bwd(BackwardContext& c) {
  const BinaryOp op = static_cast<BinaryOp>(static_cast<int>(c.param(1)));
  Tensor da, db;
  if (c.wants(0)) {
    GRASPRT_ASSIGN_OR_RETURN(da, c.grad_input(0));
  }
  if (c.wants(1)) {
    GRASPRT_ASSIGN_OR_RETURN(db, c.grad_input(1));
  }
  return kernels::binary_vjp(op, c.saved(0), c.saved(1), c.grad_output(0),
                             c.wants(0) ? &da : nullptr, c.wants(1) ? &db : nullptr, path_of(c, 0));
}
Status scale_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  return kernels::scale(c.grad_output(0), c.param(1), dx, path_of(c, 0));
}
Status softmax_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  return kernels::softmax_vjp(c.saved(0), c.param(1), c.grad_output(0), dx, path_of(c, 0));
}
Status reduce_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  const ReduceOp op = static_cast<ReduceOp>(static_cast<int>(c.param(1)));
  return kernels::reduce_vjp(op, c.saved(0), static_cast<int>(c.param(2)), c.saved(1),
                             c.grad_output(0), dx, path_of(c, 0));
}
Status smooth_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  const GaussianSmoothParams p{static_cast<int>(c.param(1)), c.param(2), c.param(3) != 0};
  return kernels::gaussian_smooth_vjp(p, c.grad_output(0), dx, path_of(c, 0));
}
Status reshape_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  std::memcpy(dx.raw(), c.grad_output(0).raw(), dx.nbytes());
  return Status::ok();
}
// saved: q, k, v, out, lse [, per-head probabilities (short key sequences)]
Status attention_bwd(BackwardContext& c) {
  const AttentionParams p{static_cast<int64_t>(c.param(1)), c.param(2), c.param(3) != 0};
  Tensor dq, dk, dv;
  if (c.wants(0)) {
    GRASPRT_ASSIGN_OR_RETURN(dq, c.grad_input(0));
  }
  if (c.wants(1)) {
    GRASPRT_ASSIGN_OR_RETURN(dk, c.grad_input(1));
  }
  if (c.wants(2)) {
    GRASPRT_ASSIGN_OR_RETURN(dv, c.grad_input(2));
  }
  const AttentionGrads g{c.wants(0) ? &dq : nullptr, c.wants(1) ? &dk : nullptr,
                         c.wants(2) ? &dv : nullptr};
  // params[4]: the forward's scratch arena (bits of the pointer; null: none), reused here.
  auto* scratch = std::bit_cast<ScratchArena*>(std::bit_cast<uintptr_t>(c.param(4)));
  if (scratch) scratch->reset();
  return kernels::attention_vjp(c.saved(0), c.saved(1), c.saved(2), c.saved(3), c.saved(4), p,
                                c.grad_output(0), Tensor(),
                                c.node().n_out > 1 ? c.grad_output(1) : Tensor(), g, path_of(c, 0),
                                scratch, c.node().n_saved > 5 ? c.saved(5) : Tensor());
}

// Short key sequences save the per-head probabilities so that the VJP reads P
// instead of recomputing S = q k^T (4 passes instead of 5). Longer ones keep
// the O(L) policy. Session 8: up to 32 MiB, i.e. also 1024 x 1024 with 8
// heads (SD's 32x32 self-attention): there the saved-P VJP is 1.15-1.2x
// faster than the recomputing one and forward + VJP is no slower in total
// (docs/kernels-ops.md, "Attention, session 8"); SD-1.5's guided-step peak
// stays below PyTorch's (re-measured there).
constexpr int64_t kSavedProbsMaxFloats = int64_t{8} << 20;  // 32 MiB
bool saves_head_probs(const Shape& ps, int64_t lk) {
  return lk <= kAttentionSavedProbsMaxKeys && ps.numel() <= kSavedProbsMaxFloats;
}

}  // namespace

Result<Var> activation(Tape& tape, Activation act, const Var& x, Tensor out, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(kernels::activation(act, x.value, out, path));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record(activation_name(act), activation_bwd, {&x}, {&y})) {
    n->params[0] = path_param(path);
    n->params[1] = static_cast<int>(act);
    GRASPRT_RETURN_IF_ERROR(tape.save(n, x.value));
  }
  return y;
}

Result<Var> geglu(Tape& tape, const Var& x, Tensor out, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(kernels::geglu(x.value, out, path));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record("geglu", geglu_bwd, {&x}, {&y})) {
    n->params[0] = path_param(path);
    GRASPRT_RETURN_IF_ERROR(tape.save(n, x.value));
  }
  return y;
}

Result<Var> group_norm(Tape& tape, const Var& x, const Tensor& gamma, const Tensor& beta,
                       const GroupNormParams& p, Tensor out, KernelPath path) {
  Var y = Var::constant(out);
  TapeNode* n = tape.record(p.silu ? "group_norm_silu" : "group_norm", group_norm_bwd, {&x}, {&y});
  if (n == nullptr) {
    GRASPRT_RETURN_IF_ERROR(kernels::group_norm(x.value, gamma, beta, p, out, path));
    return y;
  }
  // the forward writes its statistics straight into the arena, so the VJP
  // skips its statistics pass (8 bytes per group)
  n->params = {path_param(path), static_cast<double>(p.groups), p.eps, p.silu ? 1.0 : 0.0};
  GRASPRT_RETURN_IF_ERROR(tape.save(n, x.value));
  GRASPRT_RETURN_IF_ERROR(tape.save_borrowed(n, gamma));
  GRASPRT_RETURN_IF_ERROR(tape.save_borrowed(n, beta));
  // a bad x / groups gets group_norm's own error below; the slot just must not be negative
  const int64_t rows = x.value.rank() >= 2 && p.groups > 0 ? x.value.dim(0) * p.groups : 0;
  GRASPRT_ASSIGN_OR_RETURN(Tensor stats, tape.alloc_saved(n, Shape{rows, 2}, x.value.dtype()));
  GRASPRT_RETURN_IF_ERROR(kernels::group_norm(x.value, gamma, beta, p, out, path, &stats));
  return y;
}

Result<Var> layer_norm(Tape& tape, const Var& x, const Tensor& gamma, const Tensor& beta,
                       double eps, Tensor out, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(kernels::layer_norm(x.value, gamma, beta, eps, out, path));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record("layer_norm", layer_norm_bwd, {&x}, {&y})) {
    n->params = {path_param(path), eps};
    GRASPRT_RETURN_IF_ERROR(tape.save(n, x.value));
    GRASPRT_RETURN_IF_ERROR(tape.save_borrowed(n, gamma));
    GRASPRT_RETURN_IF_ERROR(tape.save_borrowed(n, beta));
  }
  return y;
}

Result<Var> binary(Tape& tape, BinaryOp op, const Var& a, const Var& b, Tensor out,
                   KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(kernels::binary(op, a.value, b.value, out, path));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record(op == BinaryOp::kAdd ? "add" : "mul", binary_bwd, {&a, &b}, {&y})) {
    n->params = {path_param(path), static_cast<double>(static_cast<int>(op))};
    // add's gradient for an operand of the output's shape is dout itself:
    // the tape may hand out dout's buffer for it (binary_vjp copies nothing)
    if (op == BinaryOp::kAdd)
      n->identity_grad_inputs = static_cast<uint8_t>((a.value.shape() == out.shape() ? 1 : 0) |
                                                     (b.value.shape() == out.shape() ? 2 : 0));
    // add reads only the shapes; mul reads b for da and a for db
    const bool need_a = op == BinaryOp::kMul && b.tracked();
    const bool need_b = op == BinaryOp::kMul && a.tracked();
    GRASPRT_RETURN_IF_ERROR(need_a ? tape.save(n, a.value) : tape.save_borrowed(n, a.value));
    GRASPRT_RETURN_IF_ERROR(need_b ? tape.save(n, b.value) : tape.save_borrowed(n, b.value));
  }
  return y;
}

Result<Var> scale(Tape& tape, const Var& x, double s, Tensor out, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(kernels::scale(x.value, s, out, path));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record("scale", scale_bwd, {&x}, {&y})) n->params = {path_param(path), s};
  return y;
}

Result<Var> softmax(Tape& tape, const Var& x, double scale, Tensor out, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(kernels::softmax(x.value, scale, out, path));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record("softmax", softmax_bwd, {&x}, {&y})) {
    n->params = {path_param(path), scale};
    GRASPRT_RETURN_IF_ERROR(tape.save(n, out));
  }
  return y;
}

Result<Var> reduce(Tape& tape, ReduceOp op, const Var& x, int axis, Tensor out, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(kernels::reduce(op, x.value, axis, out, path));
  Var y = Var::constant(out);
  if (TapeNode* n =
          tape.record(op == ReduceOp::kSum ? "reduce_sum" : "reduce_max", reduce_bwd, {&x}, {&y})) {
    n->params = {path_param(path), static_cast<double>(static_cast<int>(op)),
                 static_cast<double>(axis)};
    // sum reads only shapes (borrowed views are never dereferenced)
    GRASPRT_RETURN_IF_ERROR(op == ReduceOp::kMax ? tape.save(n, x.value)
                                                 : tape.save_borrowed(n, x.value));
    GRASPRT_RETURN_IF_ERROR(op == ReduceOp::kMax ? tape.save(n, out) : tape.save_borrowed(n, out));
  }
  return y;
}

Result<Var> gaussian_smooth(Tape& tape, const Var& x, const GaussianSmoothParams& p, Tensor out,
                            KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(kernels::gaussian_smooth(x.value, p, out, path));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record("gaussian_smooth", smooth_bwd, {&x}, {&y}))
    n->params = {path_param(path), static_cast<double>(p.kernel_size), p.sigma,
                 p.ae_formula ? 1.0 : 0.0};
  return y;
}

Result<Var> reshape(Tape& tape, const Var& x, const Shape& shape) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor view, x.value.reshape(shape));
  Var y = Var::constant(view);
  tape.record("reshape", reshape_bwd, {&x}, {&y});
  return y;
}

Result<AttentionVars> attention(Tape& tape, const Var& q, const Var& k, const Var& v,
                                const AttentionParams& p, Tensor out, Tensor probs, KernelPath path,
                                ScratchArena* scratch) {
  const bool want_probs = probs.defined() && probs.raw() != nullptr;
  AttentionVars r{Var::constant(out), Var::constant(probs)};
  TapeNode* n = want_probs
                    ? tape.record("attention", attention_bwd, {&q, &k, &v}, {&r.out, &r.probs})
                    : tape.record("attention", attention_bwd, {&q, &k, &v}, {&r.out});
  if (n == nullptr) {
    GRASPRT_RETURN_IF_ERROR(kernels::attention(q.value, k.value, v.value, p, out, nullptr,
                                               want_probs ? &probs : nullptr, path, scratch));
    return r;
  }
  n->params = {path_param(path), static_cast<double>(p.heads), p.scale, p.causal ? 1.0 : 0.0,
               std::bit_cast<double>(reinterpret_cast<uintptr_t>(scratch))};
  GRASPRT_RETURN_IF_ERROR(tape.save(n, q.value));
  GRASPRT_RETURN_IF_ERROR(tape.save(n, k.value));
  GRASPRT_RETURN_IF_ERROR(tape.save(n, v.value));
  // out is saved after the forward writes it; reserve its slot order: 3 = out, 4 = lse
  const int64_t b = q.value.dim(0), lq = q.value.dim(1);
  GRASPRT_ASSIGN_OR_RETURN(Tensor out_saved, tape.alloc_saved(n, out.shape(), out.dtype()));
  GRASPRT_ASSIGN_OR_RETURN(Tensor lse, tape.alloc_saved(n, Shape{b, p.heads, lq}, q.value.dtype()));
  const Shape ps = attention_saved_probs_shape(q.value.shape(), k.value.shape(), p);
  Tensor head_probs;
  if (saves_head_probs(ps, k.value.dim(1))) {
    GRASPRT_ASSIGN_OR_RETURN(head_probs, tape.alloc_saved(n, ps, q.value.dtype()));
  }
  GRASPRT_RETURN_IF_ERROR(kernels::attention(q.value, k.value, v.value, p, out, &lse,
                                             want_probs ? &probs : nullptr, path, scratch,
                                             head_probs.defined() ? &head_probs : nullptr));
  GRASPRT_RETURN_IF_ERROR(out_saved.copy_from(out));
  return r;
}

}  // namespace grasprt::kernels::ad

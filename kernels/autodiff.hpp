// Taped versions of the ops: each computes the forward into the caller's
// `out` tensor (the model's own workspace) and, when the tape is recording
// and an input is tracked, records a node whose VJP calls the op's
// *_vjp kernel. What each node keeps (copied into the tape's arena unless
// noted) is exactly what its VJP reads:
//   activation, geglu, group_norm, layer_norm: x (gamma/beta borrowed: weights)
//   add: nothing (shapes only)   mul: the other operand of each tracked one
//   scale, gaussian_smooth, reshape: nothing   softmax: y
//   reduce sum: nothing   reduce max: x and y
//   attention: q, k, v, out and the per-row log-sum-exp (B*H*Lq floats);
//              never the L x L probabilities
// Constants (Var::constant, id -1) flow through as inputs; an op with only
// constant inputs records nothing and returns a constant.
// Errors: whatever the forward kernel returns (shape/dtype); then the tape
// pass must be restarted with begin().
#pragma once

#include "engine/tape.hpp"
#include "kernels/activations.hpp"
#include "kernels/attention.hpp"
#include "kernels/elementwise.hpp"
#include "kernels/gaussian_smooth.hpp"
#include "kernels/norm.hpp"
#include "kernels/reduce.hpp"
#include "kernels/softmax.hpp"

namespace grasprt::kernels::ad {

Result<Var> activation(Tape& tape, Activation act, const Var& x, Tensor out,
                       KernelPath path = KernelPath::kBest);
Result<Var> geglu(Tape& tape, const Var& x, Tensor out, KernelPath path = KernelPath::kBest);
// gamma/beta must stay alive and unchanged until backward() (weights).
Result<Var> group_norm(Tape& tape, const Var& x, const Tensor& gamma, const Tensor& beta,
                       const GroupNormParams& p, Tensor out, KernelPath path = KernelPath::kBest);
Result<Var> layer_norm(Tape& tape, const Var& x, const Tensor& gamma, const Tensor& beta,
                       double eps, Tensor out, KernelPath path = KernelPath::kBest);
Result<Var> binary(Tape& tape, BinaryOp op, const Var& a, const Var& b, Tensor out,
                   KernelPath path = KernelPath::kBest);
Result<Var> scale(Tape& tape, const Var& x, double s, Tensor out,
                  KernelPath path = KernelPath::kBest);
Result<Var> softmax(Tape& tape, const Var& x, double scale, Tensor out,
                    KernelPath path = KernelPath::kBest);
Result<Var> reduce(Tape& tape, ReduceOp op, const Var& x, int axis, Tensor out,
                   KernelPath path = KernelPath::kBest);
Result<Var> gaussian_smooth(Tape& tape, const Var& x, const GaussianSmoothParams& p, Tensor out,
                            KernelPath path = KernelPath::kBest);
// A view of x with a new shape (same numel, x contiguous); no copy.
Result<Var> reshape(Tape& tape, const Var& x, const Shape& shape);

struct AttentionVars {
  Var out;
  Var probs;  // undefined value when not exported
};
// `probs`: (B, Lq, Lk) buffer for the head-averaged probabilities, or an
// undefined Tensor() for none. Gradients flow from out and probs.
// `scratch` (optional) serves the forward and, when recorded, the VJP too
// (reset there): it must outlive backward().
Result<AttentionVars> attention(Tape& tape, const Var& q, const Var& k, const Var& v,
                                const AttentionParams& p, Tensor out, Tensor probs,
                                KernelPath path = KernelPath::kBest,
                                ScratchArena* scratch = nullptr);

}  // namespace grasprt::kernels::ad

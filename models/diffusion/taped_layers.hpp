// Taped wrappers (see kernels/autodiff.hpp for the pattern) for the layers
// the diffusion models add on top of the ops there: packed conv / linear
// layers, channel concatenation, nearest 2x upsampling and the NCHW <->
// token-major layout changes of Transformer2DModel. Each computes the
// forward into `out` and, when an input is tracked, records a node whose VJP
// calls the kernel's *_vjp. The Conv / Linear objects are weights: they must
// outlive backward() (their address rides in the node's params).
//
// `plan`: where outputs and kernel scratch live (activation_plan.hpp); null
// for fresh allocations per op (the unplanned path). A non-null plan must be
// inside a pass and outlive backward() too (the VJPs take their scratch
// from it).
#pragma once

#include "engine/tape.hpp"
#include "kernels/conv.hpp"
#include "kernels/linear.hpp"
#include "models/diffusion/activation_plan.hpp"

namespace grasprt::diffusion::layers {

// A contiguous f32 tensor: from the plan, or freshly allocated.
Result<Tensor> buffer(ActivationPlan* plan, const Shape& shape);
// The plan's kernel scratch for one call (null without a plan).
inline ScratchArena* scratch(ActivationPlan* plan) {
  return plan ? plan->scratch() : nullptr;
}

Result<Var> conv(Tape& tape, ActivationPlan* plan, const kernels::Conv& layer, const Var& x);
Result<Var> linear(Tape& tape, ActivationPlan* plan, const kernels::Linear& layer, const Var& x);
// Concatenation on axis 1 of two (N, C_i, H, W) tensors.
Result<Var> concat2(Tape& tape, ActivationPlan* plan, const Var& a, const Var& b);
Result<Var> upsample2x(Tape& tape, ActivationPlan* plan, const Var& x);
// (N, C, H, W) -> (N, H*W, C) and back.
Result<Var> nchw_to_tokens(Tape& tape, ActivationPlan* plan, const Var& x);
Result<Var> tokens_to_nchw(Tape& tape, ActivationPlan* plan, const Var& x, int64_t h, int64_t w);

// The copy behind nchw_to_tokens / tokens_to_nchw: y[b, j, i] = x[b, i, j]
// for x (n, rows, cols). Runs on one thread below kTransposeGrain elements
// per thread; the result does not depend on the split (exposed for tests).
inline constexpr int64_t kTransposeGrain = int64_t{1} << 15;
void transpose_planes(const float* x, float* y, int64_t n, int64_t rows, int64_t cols);

}  // namespace grasprt::diffusion::layers

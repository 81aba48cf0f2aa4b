// Concatenation along the channel axis (U-Net skip connections) and its VJP
// (the split of dy back into the inputs' shapes).
//
// Inputs: contiguous tensors of equal rank >= 2 that agree on every dim but
// axis 1, e.g. NCHW [N, C_i, H, W] -> y [N, sum C_i, H, W]; tokens (N, L, C)
// concatenate along the last axis with the same call on their [N*L, C] view.
// Fast path: f32 block copies, threads over N; kReference also takes f64.
// Errors: kInvalidArgument (no inputs), kShapeMismatch naming the input
// whose shape disagrees, kUnsupported (dtype).
#pragma once

#include <span>

#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

Status concat_channels(std::span<const Tensor> xs, Tensor& y, KernelPath path = KernelPath::kBest);
// dxs[i] (shape of input i) = the slice of dy that input i went to.
Status concat_channels_vjp(const Tensor& dy, std::span<Tensor> dxs,
                           KernelPath path = KernelPath::kBest);

}  // namespace grasprt::kernels

// Element-wise activations and GEGLU, forward and VJP (input gradient).
//
//   silu(x)       = x * sigmoid(x)
//   gelu(x)       = x/2 * (1 + erf(x / sqrt 2))                     (exact form)
//   gelu_tanh(x)  = x/2 * (1 + tanh(sqrt(2/pi) (x + 0.044715 x^3))) (tanh form)
//   quick_gelu(x) = x * sigmoid(1.702 x)                            (CLIP)
//   geglu(x)      = x[..., :H] * gelu(x[..., H:]) for x of shape (..., 2H)
//                   (diffusers GEGLU after its projection)
//
// Tensors: contiguous, f32 (every path) or f64 (reference path only); the
// output has the input's shape (GEGLU: last dim halved). Shapes or dtypes
// that disagree fail with kShapeMismatch / kInvalidArgument and write nothing.
// The fast paths run on all threads (static chunks) and never allocate;
// outputs of >= 16 MiB are written with non-temporal stores (same bits).
#pragma once

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

enum class Activation { kSilu, kGelu, kGeluTanh, kQuickGelu };
const char* activation_name(Activation a);

// y = act(x); y may alias x (in place).
Status activation(Activation act, const Tensor& x, Tensor& y, KernelPath path = KernelPath::kBest);
// dx = dy * act'(x); dx may alias dy.
Status activation_vjp(Activation act, const Tensor& x, const Tensor& dy, Tensor& dx,
                      KernelPath path = KernelPath::kBest);

// x: (..., 2H) -> y: (..., H).
Status geglu(const Tensor& x, Tensor& y, KernelPath path = KernelPath::kBest);
// dy: (..., H) -> dx: (..., 2H).
Status geglu_vjp(const Tensor& x, const Tensor& dy, Tensor& dx,
                 KernelPath path = KernelPath::kBest);

}  // namespace grasprt::kernels

// Softmax along the last axis: y = softmax(scale * x) (scale = 1 for the
// plain op; Attend-and-Excite's token softmax uses 100). x, y: (..., n),
// contiguous f32 (f64 on the reference path). A row containing NaN gives
// NaN; +Inf entries give NaN like PyTorch (Inf - Inf).
// VJP from the output: dx = scale * y * (dy - <dy, y>_row).
#pragma once

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

Status softmax(const Tensor& x, double scale, Tensor& y, KernelPath path = KernelPath::kBest);
Status softmax_vjp(const Tensor& y, double scale, const Tensor& dy, Tensor& dx,
                   KernelPath path = KernelPath::kBest);

}  // namespace grasprt::kernels

// Spatial resampling of NCHW / NCDHW activations (U-Net down/up blocks) and
// their input VJPs.
//
// avg_pool_down: kernel = stride = `factor` on every spatial axis, no
//   padding, floor (PyTorch avg_pool2d/3d(x, factor)): x [N, C, (D,) H, W]
//   -> y [N, C, (D/f,) H/f, W/f]; trailing rows/columns that do not fill a
//   window are dropped (their gradient is 0).
// upsample_nearest2x: x [N, C, (D,) H, W] -> y [N, C, (2D,) 2H, 2W]
//   (PyTorch interpolate(scale_factor=2, mode="nearest")); the VJP sums each
//   2x2(x2) block of dy.
// Rank 4 tensors are 2-D, rank 5 are 3-D. Fast paths: f32, threads over
// (N, C) planes; kReference (per-element index arithmetic) also takes f64.
// Errors: kShapeMismatch naming the expected shape, kInvalidArgument for
// factor < 1 or a window larger than the input, kUnsupported (dtype).
#pragma once

#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

Status avg_pool_down(const Tensor& x, Tensor& y, int factor = 2,
                     KernelPath path = KernelPath::kBest);
// dx (shape of x) from dy (shape of y).
Status avg_pool_down_vjp(const Tensor& dy, Tensor& dx, int factor = 2,
                         KernelPath path = KernelPath::kBest);

Status upsample_nearest2x(const Tensor& x, Tensor& y, KernelPath path = KernelPath::kBest);
Status upsample_nearest2x_vjp(const Tensor& dy, Tensor& dx, KernelPath path = KernelPath::kBest);

}  // namespace grasprt::kernels

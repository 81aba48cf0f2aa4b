// Binary element-wise ops with NumPy/PyTorch broadcasting, and scaling.
//
// binary(op, a, b, out): out = a + b or a * b; shapes broadcast from the
//   right (a dimension of 1, or a missing leading one, repeats); `out` has
//   the broadcast shape. Common U-Net cases are fast: equal shapes
//   (residual adds), (N, C, H, W) + (N, C, 1, 1) (time embedding), and
//   (..., C) * (C) (per-channel scale).
// binary_vjp: da = sum of dout (times b for mul) over the dimensions where
//   a was broadcast, reshaped to a's shape; the same for db. Pass nullptr
//   for a gradient that is not needed. For add, a gradient whose operand
//   has the output's shape is dout itself: `da` (or `db`) may then be a
//   tensor sharing dout's storage (e.g. dout passed again) and nothing is
//   copied, as torch's autograd returns dout for it; any other gradient
//   aliasing dout (a broadcast operand, or mul) fails with kInvalidArgument.
//   Large outputs (>= 16 MiB) are written with non-temporal stores.
// scale(x, s, y): y = s * x (its VJP is scale(dy, s, dx)).
// Errors: kShapeMismatch for shapes that do not broadcast or a wrong `out`.
#pragma once

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

enum class BinaryOp { kAdd, kMul };

// The broadcast shape of a and b, or kShapeMismatch.
Result<Shape> broadcast_shape(const Shape& a, const Shape& b);

Status binary(BinaryOp op, const Tensor& a, const Tensor& b, Tensor& out,
              KernelPath path = KernelPath::kBest);
Status binary_vjp(BinaryOp op, const Tensor& a, const Tensor& b, const Tensor& dout, Tensor* da,
                  Tensor* db, KernelPath path = KernelPath::kBest);
Status scale(const Tensor& x, double s, Tensor& y, KernelPath path = KernelPath::kBest);

}  // namespace grasprt::kernels

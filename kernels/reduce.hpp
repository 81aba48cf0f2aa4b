// Sum / max reductions over one axis, and their VJPs.
//
// x: contiguous (..., n, ...) with the reduced `axis` (negative counts from
// the end); y: x's shape without that axis (rank 0 -> shape [1] is also
// accepted for a full 1-D reduction). Max: NaN wins (as torch.amax); its VJP
// sends dy to the first position holding the maximum (torch.max(dim)'s
// index semantics; ties do not split the gradient).
// The fast path splits (outer, inner) over threads and keeps inner
// contiguous loops; accumulation is in f32 with the same order on every run.
#pragma once

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

enum class ReduceOp { kSum, kMax };

// Shape of reduce(x, axis).
Result<Shape> reduced_shape(const Shape& x, int axis);
Status reduce(ReduceOp op, const Tensor& x, int axis, Tensor& y,
              KernelPath path = KernelPath::kBest);
// y is the forward output (used by max to find the winning position).
Status reduce_vjp(ReduceOp op, const Tensor& x, int axis, const Tensor& y, const Tensor& dy,
                  Tensor& dx, KernelPath path = KernelPath::kBest);

}  // namespace grasprt::kernels

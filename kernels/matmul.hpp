// Batched matrix product c[i] = op(a[i]) op(b[i]) and its VJP, on the packed
// GEMM (attention scores / values, any per-batch product of activations).
//
// Shapes (contiguous, equal leading batch dims, rank >= 2):
//   a [..., M, K]   ([..., K, M] when trans_a: op(a) = a^T)
//   b [..., K, N]   ([..., N, K] when trans_b)
//   c [..., M, N]
// VJP of <dc, c>: da = dc op(b)^T (transposed back when trans_a), db =
// op(a)^T dc (transposed back when trans_b); pass nullptr to skip one.
// Fast paths: f32; kReference (Eigen) also takes f64.
// Errors: kShapeMismatch naming the tensors that disagree, kUnsupported for
// other dtypes, kInvalidArgument for a scratch arena that is too small
// (size it with batched_matmul_scratch_bytes).
#pragma once

#include "engine/tensor.hpp"
#include "engine/workspace.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

Status batched_matmul(const Tensor& a, const Tensor& b, Tensor& c, bool trans_a = false,
                      bool trans_b = false, KernelPath path = KernelPath::kBest,
                      ScratchArena* scratch = nullptr);

Status batched_matmul_vjp(const Tensor& a, const Tensor& b, const Tensor& dc, bool trans_a,
                          bool trans_b, Tensor* da, Tensor* db, KernelPath path = KernelPath::kBest,
                          ScratchArena* scratch = nullptr);

// Upper bound of the scratch both calls take for these problem sizes.
size_t batched_matmul_scratch_bytes(int64_t m, int64_t n, int64_t k,
                                    KernelPath path = KernelPath::kBest);

}  // namespace grasprt::kernels

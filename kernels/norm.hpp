// Group norm (optionally fused with SiLU) and layer norm, forward and VJP
// w.r.t. the input (gamma/beta are weights: no gradient).
//
// group_norm: x (N, C, *spatial) contiguous NCHW/NCDHW; C % groups == 0;
//   statistics over each (n, group) of C/groups channels x spatial elements
//   (biased variance, as torch.nn.GroupNorm); y = gamma[c] * xhat + beta[c],
//   then SiLU when `silu` (the ResNet blocks' GN -> SiLU pair in one pass).
// layer_norm: x (..., C); statistics over the last axis; gamma/beta (C).
// gamma/beta: (C) f32 (f64 with f64 x) or undefined Tensor() for 1 / 0.
// Saved statistics: group_norm can also write each (n, group)'s mean and
// rstd = 1/sqrt(var + eps) into `stats` ((N * groups, 2) of x's dtype,
// contiguous: [mean, rstd] per row); group_norm_vjp given them skips its
// statistics pass (the tape saves them: 8 bytes per group). The fast VJP
// with the fast forward's stats gives the same bits as recomputing them
// (GN+SiLU) or agrees to f32 rounding (plain GN, which otherwise fuses f64
// statistics into its sums pass); the reference VJP always recomputes.
// Groups of >= 512 KiB (VAE) are done by the whole team one group at a time
// (each thread on a contiguous part, so its second pass hits its L2); the
// results are the same bits as with one thread for the forward, its stats
// and the plain VJP with saved stats.
// Errors: kShapeMismatch (naming the tensor, 'stats' included),
// kInvalidArgument (dtype, groups, eps < 0). Fast paths: AVX-512/AVX2, rows
// split over threads.
#pragma once

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

struct GroupNormParams {
  int64_t groups = 32;
  double eps = 1e-5;
  bool silu = false;
};

Status group_norm(const Tensor& x, const Tensor& gamma, const Tensor& beta,
                  const GroupNormParams& p, Tensor& y, KernelPath path = KernelPath::kBest,
                  Tensor* stats = nullptr);
// dx = d<dy, group_norm(x)>/dx; dx must not alias dy. stats: null, or what
// group_norm wrote for this x and p.
Status group_norm_vjp(const Tensor& x, const Tensor& gamma, const Tensor& beta,
                      const GroupNormParams& p, const Tensor& dy, Tensor& dx,
                      KernelPath path = KernelPath::kBest, const Tensor* stats = nullptr);

Status layer_norm(const Tensor& x, const Tensor& gamma, const Tensor& beta, double eps, Tensor& y,
                  KernelPath path = KernelPath::kBest);
Status layer_norm_vjp(const Tensor& x, const Tensor& gamma, const Tensor& beta, double eps,
                      const Tensor& dy, Tensor& dx, KernelPath path = KernelPath::kBest);

}  // namespace grasprt::kernels

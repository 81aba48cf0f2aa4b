// Linear layer y = x W^T + b (PyTorch nn.Linear) and its input VJP
// dx = dy W, on the packed GEMM.
//
// Shapes: weight [out, in] (PyTorch layout), bias [out] or an undefined
// Tensor; x [..., in] -> y [..., out] (any leading dims, flattened to rows),
// all contiguous. Fast paths: f32. kReference also takes f64 (all tensors
// the same dtype) and multiplies with Eigen.
//
// create() packs W^T once (the forward's right operand); the input VJP reads
// that same pack, transposing its tiles into the GEMM's B panels per call
// (scratch, no second resident copy of W: docs/kernels.md "VJP weights").
// The weight and bias views are kept for the reference path, so borrowed
// weights must outlive the Linear. forward()/vjp_input() do not allocate
// when given a ScratchArena of scratch_bytes(rows).
// WeightPrecision::kBf16 rounds W to bf16 at create(); the forward then
// runs vdpbf16ps (x rounded to bf16 too) where the CPU has avx512_bf16, and
// the VJP runs f32 with the rounded W.
// Errors: kShapeMismatch (x's last dim != in, y's shape), kUnsupported
// (dtype), kInvalidArgument (vjp_input without with_vjp, scratch too small).
#pragma once

#include "engine/tensor.hpp"
#include "engine/workspace.hpp"
#include "kernels/gemm.hpp"
#include "kernels/gemm_bf16.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

class Linear {
 public:
  Linear() = default;
  static Result<Linear> create(const Tensor& weight, const Tensor& bias,
                               KernelPath path = KernelPath::kBest, bool with_vjp = true,
                               WeightPrecision precision = WeightPrecision::kF32,
                               VjpWeights vjp_weights = VjpWeights::kAuto);
  // True when forward() runs the vdpbf16ps path.
  bool uses_bf16() const { return use_bf16_; }

  int64_t in_features() const { return in_; }
  int64_t out_features() const { return out_; }
  KernelPath path() const { return path_; }
  size_t scratch_bytes(int64_t rows) const;
  // Bytes of packed weights this op keeps resident.
  size_t packed_bytes() const { return wt_.bytes() + w_.bytes() + wt16_.bytes(); }

  Status forward(const Tensor& x, Tensor& y, ScratchArena* scratch = nullptr) const;
  // dx [..., in] = dy [..., out] W.
  Status vjp_input(const Tensor& dy, Tensor& dx, ScratchArena* scratch = nullptr) const;

 private:
  KernelPath path_ = KernelPath::kReference;
  int64_t in_ = 0, out_ = 0;
  Tensor weight_, bias_;
  PackedOperand wt_;        // W^T as the right operand: K = in, N = out (also read by the VJP)
  PackedOperand w_;         // W as the right operand (K = out, N = in), resident VJP only
  PackedBf16Operand wt16_;  // W^T in bf16, when use_bf16_
  bool use_bf16_ = false;
  bool with_vjp_ = false;
};

}  // namespace grasprt::kernels

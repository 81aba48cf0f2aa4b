// Dense 2-D and 3-D convolution (PyTorch Conv2d/Conv3d, groups = 1) and its
// input VJP, as implicit-im2col GEMMs on the packed microkernels.
//
// Layouts (contiguous f32; kReference also takes f64):
//   conv2d: x [N, Cin, H, W],    weight [Cout, Cin, kH, kW],     y [N, Cout, OH, OW]
//   conv3d: x [N, Cin, D, H, W], weight [Cout, Cin, kD, kH, kW], y [N, Cout, OD, OH, OW]
//   bias [Cout] or an undefined Tensor.
// O = floor((I + 2 * padding - k) / stride) + 1 per spatial axis; the same
// stride and padding apply on every axis (what the U-Nets use: k 1 or 3,
// stride 1 or 2, padding 0 or 1); any k >= 1, stride >= 1, padding >= 0.
//
// Forward per image: Y[Cout, P] = W[Cout, K] * col(x)[K, P] + bias, with
// K = Cin*kD*kH*kW and P = OD*OH*OW. W is packed once at create(); the im2col
// matrix is never stored: its panels are gathered from x block by block
// (1x1/stride-1/pad-0 convs read x directly). The output is written straight
// into NCHW. VJP: for stride 1 a forward conv of dY with the flipped,
// transposed kernel and padding k-1-p; otherwise dcol = W^T dY in column
// blocks scattered back (col2im) with threads owning input channels.
//
// Non-pointwise convs run a direct kernel on AVX-512
// (kernels/conv3d_direct.hpp; 2-D ones as depth 1 when Cin >= 16, see
// docs/kernels-conv2d.md), the stride-1 VJP too.
//
// VJP weights (docs/kernels.md, "VJP weights"): the stride-1 VJP of a
// direct-kernel conv (every 3x3 U-Net conv on AVX-512) reads the forward's
// pack, re-packing the flipped kernel per call into scratch one 8-channel
// block group at a time, so with_vjp costs no memory there. The other VJPs
// (pointwise, 2-D stride 2, Cin < 16, 3-D stride 2, AVX2/scalar) keep a
// resident VJP operand packed at create when with_vjp.
//
// Weights may be kept in bf16 (WeightPrecision, see gemm.hpp): forward
// then uses vdpbf16ps where the CPU has it; the VJP stays f32 with the
// bf16-rounded weights.
// Errors: kShapeMismatch (channels, rank, output shape), kInvalidArgument
// (stride/padding, output smaller than 1, scratch too small, VJP without
// with_vjp), kUnsupported (dtype).
#pragma once

#include "engine/tensor.hpp"
#include "engine/workspace.hpp"
#include "kernels/conv3d_direct.hpp"
#include "kernels/conv3d_direct_vjp.hpp"
#include "kernels/gemm.hpp"
#include "kernels/gemm_bf16.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

struct ConvParams {
  int stride = 1;
  int padding = 0;
};

class Conv {
 public:
  Conv() = default;
  static Result<Conv> create(const Tensor& weight, const Tensor& bias, ConvParams params,
                             KernelPath path = KernelPath::kBest, bool with_vjp = true,
                             WeightPrecision precision = WeightPrecision::kF32,
                             VjpWeights vjp_weights = VjpWeights::kAuto);
  // True when forward() runs the vdpbf16ps path.
  bool uses_bf16() const { return use_bf16_; }
  // True when the direct kernel (conv3d_direct.hpp) is prepared for
  // forward() / vjp_input(): non-pointwise convs on AVX-512 (2-D: Cin >=
  // 16), in f32 or bf16 pairs (2-D outputs at most 8 wide: lane rows).
  bool uses_direct() const { return use_direct_; }
  bool vjp_uses_direct() const { return vjp_direct_ || vjp_resident_direct_ || vjp_strided_; }
  // True when forward() on `input` runs the direct kernel.
  bool runs_direct(const Shape& input) const;

  // Bytes of packed weights this op keeps resident (forward and VJP operands).
  size_t packed_bytes() const {
    return w_.bytes() + w16_.bytes() + wt_.bytes() + direct_.weight_bytes() +
           direct_vjp_.weight_bytes() + vjp_s2_.weight_bytes();
  }

  int spatial_rank() const { return spatial_; }  // 2 or 3
  KernelPath path() const { return path_; }
  Result<Shape> output_shape(const Shape& input) const;
  // Scratch for one forward or VJP call on `input` (0 on kReference).
  size_t scratch_bytes(const Shape& input) const;

  Status forward(const Tensor& x, Tensor& y, ScratchArena* scratch = nullptr) const;
  // dx (shape of x) = d<dy, conv(x)>/dx.
  Status vjp_input(const Tensor& dy, Tensor& dx, ScratchArena* scratch = nullptr) const;

 private:
  KernelPath path_ = KernelPath::kReference;
  int spatial_ = 2;
  ConvParams params_;
  int64_t cout_ = 0, cin_ = 0, kd_ = 1, kh_ = 1, kw_ = 1;
  Tensor weight_, bias_;
  const GemmUkernel* uk_ = nullptr;  // the path's GEMM microkernel
  // W [Cout, K] as the left operand, only when the forward runs the f32
  // GEMM (not the direct kernel, not bf16).
  PackedOperand w_;
  PackedBf16Operand w16_;  // the same in bf16, when use_bf16_ and the GEMM may run
  bool use_bf16_ = false;
  // Resident VJP operand (not for the direct kernel's stride-1 VJP). Stride
  // 1 with padding <= k - 1 (1x1 convs; 3x3 ones off AVX-512): the flipped,
  // channel-transposed kernel W'[ci, co, k-1-a, ...] as the left operand
  // [Cin, Cout*taps], so dx = conv(dy, W', pad k-1-p) runs the forward
  // implicit GEMM. Otherwise W^T [K, Cout] for dcol = W^T dy + col2im.
  PackedOperand wt_;
  bool vjp_by_conv_ = false;
  bool vjp_from_w_ = false;  // pointwise f32 VJP reading w_ (W^T gathered per call)
  bool with_vjp_ = false;
  // Convs on AVX-512 that are not pointwise (see conv3d_direct.hpp and
  // docs/kernels-conv3d.md for the rule): the direct kernel; its stride-1
  // VJP runs the same kernel on the flipped weights re-packed per call from
  // direct_ (Conv3dDirect::run_flipped); 3-D stride 2 runs 8 parity phases
  // (conv3d_direct_vjp.hpp).
  // direct_vjp_: the resident flipped pack instead (VjpWeights::kResident).
  Conv3dDirect direct_, direct_vjp_;
  Conv3dStridedVjp vjp_s2_;
  bool use_direct_ = false, vjp_direct_ = false, vjp_resident_direct_ = false, vjp_strided_ = false;
};

}  // namespace grasprt::kernels

// Input VJP of a stride-2 3-D conv with the direct kernel (internal to
// kernels/conv.cpp). dx[x] gathers dy[(x + p - c) / 2] for the taps c with
// x + p - c even, so for each of the 8 parity phases (x mod 2 on every axis)
// dx is a stride-1 correlation of dy with a sub-kernel of 1 or 2 taps per
// axis (for k = 3): 8 direct convs over dy (Cout -> Cin channels) with
// per-axis padding, into a phase-major scratch image, then one pass
// interleaves the phases into dx. No multiply-by-zero, unlike a zero-dilated
// dy; the interleave is memory-bound (dx read and written once).
#pragma once

#include <array>

#include "kernels/conv3d_direct.hpp"

namespace grasprt::kernels {

// Interleaves even[j] -> out[2j], odd[j] -> out[2j + 1] for 2j(+1) < n;
// odd may be null (zeros). AVX-512.
void f32_interleave_pairs_avx512(const float* even, const float* odd, int64_t n, float* out);

class Conv3dStridedVjp {
 public:
  // w [Cout, Cin, kD, kH, kW] f32; stride 2, padding >= 0.
  static Result<Conv3dStridedVjp> create(const float* w, int64_t cout, int64_t cin, int64_t kd,
                                         int64_t kh, int64_t kw, int padding);
  size_t weight_bytes() const {  // the phases' resident packs
    size_t b = 0;
    for (const Conv3dDirect& p : phase_) b += p.weight_bytes();
    return b;
  }
  // g: the forward geometry. Scratch for one call: one dx image.
  size_t scratch_bytes(const ConvGeometry& g) const;
  // dx [n, Cin, D, H, W] from dy [n, Cout, OD, OH, OW].
  void run(const float* dy, float* dx, int64_t n, const ConvGeometry& g, std::byte* scratch) const;

 private:
  // Per axis and parity r: the original taps of the sub-kernel (in sub-tap
  // order) and its padding.
  struct AxisPhase {
    int64_t taps[8];
    int64_t len = 0;
    int64_t pad = 0;
  };
  std::array<std::array<AxisPhase, 2>, 3> axis_{};
  std::array<Conv3dDirect, 8> phase_;
  int64_t cin_ = 0, cout_ = 0;
  bool phase_empty(int q) const;  // a sub-kernel without taps: dx phase q is 0
  int first_phase() const;        // first phase with a non-empty sub-kernel, or -1
  // The repacked dy's row layout: wide enough for every phase.
  Conv3dRows rows(const ConvGeometry& g) const;
  static AxisPhase axis_phase(int64_t k, int padding, int r);
  ConvGeometry phase_geometry(const ConvGeometry& g, int q) const;
};

}  // namespace grasprt::kernels

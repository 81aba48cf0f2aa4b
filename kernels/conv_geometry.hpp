// Convolution geometry shared by the conv paths (internal). 2-D convs are
// 3-D ones with D = OD = kD = 1 and no depth stride/padding.
#pragma once

#include <cstdint>

namespace grasprt::kernels {

struct ConvGeometry {
  int64_t cin, cout;
  int64_t id, ih, iw;  // input spatial size
  int64_t od, oh, ow;  // output spatial size
  int64_t kd, kh, kw;
  int64_t sd, sh, sw;
  int64_t pd, ph, pw;

  int64_t k() const { return cin * kd * kh * kw; }
  int64_t p() const { return od * oh * ow; }
  int64_t in_plane() const { return id * ih * iw; }
  bool pointwise() const {
    return kd == 1 && kh == 1 && kw == 1 && sd == 1 && sh == 1 && sw == 1 && pd == 0 && ph == 0 &&
           pw == 0;
  }
};

// The im2col matrix of one image as a GEMM B operand: X(p, k) = col(k, p).
struct Im2colSource {
  const float* x;  // [Cin, D, H, W] of one image
  const ConvGeometry* g;
};
// PackFn (see gemm_driver.hpp) over Im2colSource.
void pack_im2col(const void* ctx, int64_t x0, int64_t xc, int64_t k0, int64_t kc, int w,
                 float* dst);

// dx[ci, ...] += col2im of dcol[K, pc] (columns p0..p0+pc of the image's P)
// for input channels [c0, c1).
void col2im_add(const float* dcol, int64_t p0, int64_t pc, const ConvGeometry& g, int64_t c0,
                int64_t c1, float* dx);

// Plain direct convolution (double accumulation) and its input VJP, for the
// reference path. x [N, Cin, D, H, W], w [Cout, Cin, kD, kH, kW].
template <typename T>
void conv_ref(const T* x, const T* w, const T* bias, T* y, int64_t n, const ConvGeometry& g);
template <typename T>
void conv_vjp_ref(const T* dy, const T* w, T* dx, int64_t n, const ConvGeometry& g);

}  // namespace grasprt::kernels

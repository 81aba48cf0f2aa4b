// AVX-512 16 x 16 f32 transpose block (kernels/gemm_transpose.hpp): 16
// masked row loads, four rounds of 16 in-register shuffles (unpack,
// shufps, two shuf_f32x4), 16 masked row stores, instead of 256 scalar
// moves. Used four times per 32 x 32 tile of the AVX-512 pack.
// GCC 12's false maybe-uninitialized on the _mm512_undefined_ps idiom inside
// its intrinsics headers (see kernels/x86/vec_math_avx512.hpp).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>

#include "kernels/gemm_transpose.hpp"

namespace grasprt::kernels {

#define GRASPRT_TR_AVX512 __attribute__((target("avx512f,avx512bw,avx512vl,fma")))

GRASPRT_TR_AVX512 void f32_transpose_16x16_avx512(const float* src, int64_t ss, int rows, int cols,
                                                  float* dst, int64_t ds, int dst_cols) {
  const __mmask16 lm = static_cast<__mmask16>((1u << cols) - 1);
  const __mmask16 sm = static_cast<__mmask16>((1u << dst_cols) - 1);
  __m512 r[16];
#pragma GCC unroll 16
  for (int i = 0; i < 16; ++i)
    r[i] = i < rows ? _mm512_maskz_loadu_ps(lm, src + i * ss) : _mm512_setzero_ps();
  // t[2q], t[2q+1]: rows 2q, 2q+1 interleaved (columns 4L+{0,1} / 4L+{2,3} per 128-bit lane L).
  __m512 t[16];
#pragma GCC unroll 8
  for (int q = 0; q < 8; ++q) {
    t[2 * q] = _mm512_unpacklo_ps(r[2 * q], r[2 * q + 1]);
    t[2 * q + 1] = _mm512_unpackhi_ps(r[2 * q], r[2 * q + 1]);
  }
  // u[4g + c], lane L: rows 4g..4g+3 of column 4L + c.
  __m512 u[16];
#pragma GCC unroll 4
  for (int g = 0; g < 4; ++g) {
    const __m512 a0 = t[4 * g], a1 = t[4 * g + 1], b0 = t[4 * g + 2], b1 = t[4 * g + 3];
    u[4 * g + 0] = _mm512_shuffle_ps(a0, b0, _MM_SHUFFLE(1, 0, 1, 0));
    u[4 * g + 1] = _mm512_shuffle_ps(a0, b0, _MM_SHUFFLE(3, 2, 3, 2));
    u[4 * g + 2] = _mm512_shuffle_ps(a1, b1, _MM_SHUFFLE(1, 0, 1, 0));
    u[4 * g + 3] = _mm512_shuffle_ps(a1, b1, _MM_SHUFFLE(3, 2, 3, 2));
  }
  // Output row 4L + c = lanes L of u[c], u[4 + c], u[8 + c], u[12 + c].
#pragma GCC unroll 4
  for (int c = 0; c < 4; ++c) {
    const __m512 v0 = _mm512_shuffle_f32x4(u[c], u[4 + c], _MM_SHUFFLE(2, 0, 2, 0));
    const __m512 w0 = _mm512_shuffle_f32x4(u[c], u[4 + c], _MM_SHUFFLE(3, 1, 3, 1));
    const __m512 v1 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], _MM_SHUFFLE(2, 0, 2, 0));
    const __m512 w1 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], _MM_SHUFFLE(3, 1, 3, 1));
    const __m512 o[4] = {_mm512_shuffle_f32x4(v0, v1, _MM_SHUFFLE(2, 0, 2, 0)),
                         _mm512_shuffle_f32x4(w0, w1, _MM_SHUFFLE(2, 0, 2, 0)),
                         _mm512_shuffle_f32x4(v0, v1, _MM_SHUFFLE(3, 1, 3, 1)),
                         _mm512_shuffle_f32x4(w0, w1, _MM_SHUFFLE(3, 1, 3, 1))};
#pragma GCC unroll 4
    for (int l = 0; l < 4; ++l) {
      const int j = 4 * l + c;
      if (j < cols) _mm512_mask_storeu_ps(dst + j * ds, sm, o[l]);
    }
  }
}

}  // namespace grasprt::kernels

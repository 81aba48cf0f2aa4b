// Shared C-tile code of the 12x32 AVX-512 microkernels (f32 FMA and bf16
// vdpbf16ps): both keep a 12 x 2 zmm accumulator block and write it the same
// way, so the edge masks, bias folding and accumulate logic live here once.
// Include only from files compiled with AVX-512 target attributes; the
// functions are always inlined into their (AVX-512) caller.
#pragma once

#include <immintrin.h>

#include "kernels/gemm_ukernel.hpp"

namespace grasprt::kernels::x86 {

#define GRASPRT_TILE_AVX512 \
  __attribute__((target("avx512f,avx512bw,avx512vl,fma"), always_inline)) inline

constexpr int kTileMr = 12;

// Writes acc (rows i < mr, columns j < nr) to c with row stride ldc:
// C = acc (+ row/col bias) or C += acc, as `init` says.
GRASPRT_TILE_AVX512 void store_c_tile(__m512 (&acc)[kTileMr][2], float* c, int64_t ldc, int mr,
                                      int nr, const TileInit& init) {
  const __mmask16 m0 =
      nr >= 16 ? static_cast<__mmask16>(0xFFFF) : static_cast<__mmask16>((1u << nr) - 1);
  const __mmask16 m1 = nr >= 32  ? static_cast<__mmask16>(0xFFFF)
                       : nr > 16 ? static_cast<__mmask16>((1u << (nr - 16)) - 1)
                                 : static_cast<__mmask16>(0);
  __m512 cb0 = _mm512_setzero_ps(), cb1 = _mm512_setzero_ps();
  if (!init.accumulate && init.col_bias) {
    cb0 = _mm512_maskz_loadu_ps(m0, init.col_bias);
    cb1 = _mm512_maskz_loadu_ps(m1, init.col_bias + 16);
  }
#pragma GCC unroll 12
  for (int i = 0; i < kTileMr; ++i) {
    if (i >= mr) break;
    float* ci = c + i * ldc;
    __m512 v0 = acc[i][0], v1 = acc[i][1];
    if (init.accumulate) {
      v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(m0, ci));
      v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(m1, ci + 16));
    } else {
      if (init.row_bias) {
        const __m512 rb = _mm512_set1_ps(init.row_bias[i]);
        v0 = _mm512_add_ps(v0, rb);
        v1 = _mm512_add_ps(v1, rb);
      }
      if (init.col_bias) {
        v0 = _mm512_add_ps(v0, cb0);
        v1 = _mm512_add_ps(v1, cb1);
      }
    }
    _mm512_mask_storeu_ps(ci, m0, v0);
    _mm512_mask_storeu_ps(ci + 16, m1, v1);
  }
}

#undef GRASPRT_TILE_AVX512

}  // namespace grasprt::kernels::x86

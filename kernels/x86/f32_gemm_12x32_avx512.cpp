// AVX-512 12x32 f32 microkernel: 24 zmm accumulators (12 rows x 2 vectors),
// 2 B loads and 12 broadcasts per k step, so the FMA pipes never wait on a
// single accumulator's latency. Compiled with a target attribute so the
// portable (x86-64-v2) build still contains it.
#include <immintrin.h>

#include "kernels/gemm_ukernel.hpp"

namespace grasprt::kernels {

#define GRASPRT_AVX512 __attribute__((target("avx512f,avx512bw,avx512vl,fma")))

GRASPRT_AVX512 void f32_gemm_12x32_avx512(int64_t kc, const float* a, const float* b, float* c,
                                          int64_t ldc, int mr, int nr, const TileInit& init) {
  constexpr int MR = 12;
  __m512 acc[MR][2];
#pragma GCC unroll 12
  for (int i = 0; i < MR; ++i) {
    acc[i][0] = _mm512_setzero_ps();
    acc[i][1] = _mm512_setzero_ps();
  }
  for (int64_t k = 0; k < kc; ++k) {
    const __m512 b0 = _mm512_load_ps(b);
    const __m512 b1 = _mm512_load_ps(b + 16);
#pragma GCC unroll 12
    for (int i = 0; i < MR; ++i) {
      const __m512 ai = _mm512_set1_ps(a[i]);
      acc[i][0] = _mm512_fmadd_ps(ai, b0, acc[i][0]);
      acc[i][1] = _mm512_fmadd_ps(ai, b1, acc[i][1]);
    }
    a += MR;
    b += 32;
  }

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
  for (int i = 0; i < MR; ++i) {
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

}  // namespace grasprt::kernels

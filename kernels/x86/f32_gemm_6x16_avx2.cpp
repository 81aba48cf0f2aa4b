// AVX2+FMA 6x16 f32 microkernel: 12 ymm accumulators, 2 B loads and 6
// broadcasts per k step. Partial tiles go through a small stack tile.
#include <immintrin.h>

#include "kernels/gemm_ukernel.hpp"

namespace grasprt::kernels {

#define GRASPRT_AVX2 __attribute__((target("avx2,fma")))

GRASPRT_AVX2 void f32_gemm_6x16_avx2(int64_t kc, const float* a, const float* b, float* c,
                                     int64_t ldc, int mr, int nr, const TileInit& init) {
  constexpr int MR = 6, NR = 16;
  __m256 acc[MR][2];
#pragma GCC unroll 6
  for (int i = 0; i < MR; ++i) {
    acc[i][0] = _mm256_setzero_ps();
    acc[i][1] = _mm256_setzero_ps();
  }
  for (int64_t k = 0; k < kc; ++k) {
    const __m256 b0 = _mm256_load_ps(b);
    const __m256 b1 = _mm256_load_ps(b + 8);
#pragma GCC unroll 6
    for (int i = 0; i < MR; ++i) {
      const __m256 ai = _mm256_broadcast_ss(a + i);
      acc[i][0] = _mm256_fmadd_ps(ai, b0, acc[i][0]);
      acc[i][1] = _mm256_fmadd_ps(ai, b1, acc[i][1]);
    }
    a += MR;
    b += NR;
  }
  alignas(32) float tile[MR][NR];
#pragma GCC unroll 6
  for (int i = 0; i < MR; ++i) {
    _mm256_store_ps(tile[i], acc[i][0]);
    _mm256_store_ps(tile[i] + 8, acc[i][1]);
  }
  for (int i = 0; i < mr; ++i) {
    float* ci = c + i * ldc;
    for (int j = 0; j < nr; ++j) {
      float v = tile[i][j];
      if (init.accumulate) {
        v += ci[j];
      } else {
        if (init.row_bias) v += init.row_bias[i];
        if (init.col_bias) v += init.col_bias[j];
      }
      ci[j] = v;
    }
  }
}

}  // namespace grasprt::kernels

// AVX2 8 x 8 f32 transpose block (kernels/gemm_transpose.hpp): 8 masked
// row loads, unpack / shufps / vperm2f128 (24 shuffles), 8 masked row
// stores. Used four times per 16 x 16 tile of the AVX2 pack.
#include <immintrin.h>

#include "kernels/gemm_transpose.hpp"

namespace grasprt::kernels {

#define GRASPRT_TR_AVX2 __attribute__((target("avx2,fma")))

namespace {
GRASPRT_TR_AVX2 inline __m256i lane_mask(int n) {
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(n), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
}
}  // namespace

GRASPRT_TR_AVX2 void f32_transpose_8x8_avx2(const float* src, int64_t ss, int rows, int cols,
                                            float* dst, int64_t ds, int dst_cols) {
  const __m256i lm = lane_mask(cols), sm = lane_mask(dst_cols);
  const bool full = cols == 8;
  __m256 r[8];
#pragma GCC unroll 8
  for (int i = 0; i < 8; ++i)
    r[i] = i >= rows ? _mm256_setzero_ps()
           : full    ? _mm256_loadu_ps(src + i * ss)
                     : _mm256_maskload_ps(src + i * ss, lm);
  __m256 t[8];
#pragma GCC unroll 4
  for (int q = 0; q < 4; ++q) {
    t[2 * q] = _mm256_unpacklo_ps(r[2 * q], r[2 * q + 1]);
    t[2 * q + 1] = _mm256_unpackhi_ps(r[2 * q], r[2 * q + 1]);
  }
  // u[4g + c], lane L: rows 4g..4g+3 of column 4L + c.
  __m256 u[8];
#pragma GCC unroll 2
  for (int g = 0; g < 2; ++g) {
    const __m256 a0 = t[4 * g], a1 = t[4 * g + 1], b0 = t[4 * g + 2], b1 = t[4 * g + 3];
    u[4 * g + 0] = _mm256_shuffle_ps(a0, b0, _MM_SHUFFLE(1, 0, 1, 0));
    u[4 * g + 1] = _mm256_shuffle_ps(a0, b0, _MM_SHUFFLE(3, 2, 3, 2));
    u[4 * g + 2] = _mm256_shuffle_ps(a1, b1, _MM_SHUFFLE(1, 0, 1, 0));
    u[4 * g + 3] = _mm256_shuffle_ps(a1, b1, _MM_SHUFFLE(3, 2, 3, 2));
  }
  const bool full_store = dst_cols == 8;
#pragma GCC unroll 4
  for (int c = 0; c < 4; ++c) {
    const __m256 o[2] = {_mm256_permute2f128_ps(u[c], u[4 + c], 0x20),
                         _mm256_permute2f128_ps(u[c], u[4 + c], 0x31)};
#pragma GCC unroll 2
    for (int l = 0; l < 2; ++l) {
      const int j = 4 * l + c;
      if (j >= cols) continue;
      if (full_store) {
        _mm256_storeu_ps(dst + j * ds, o[l]);
      } else {
        _mm256_maskstore_ps(dst + j * ds, sm, o[l]);
      }
    }
  }
}

}  // namespace grasprt::kernels

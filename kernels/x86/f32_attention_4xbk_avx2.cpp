// Tiled online-softmax attention, avx2: attention_body.inc for this ISA
// (4 query rows x 4 vectors of keys per tile).
#include "kernels/x86/simd_avx2.hpp"  // first: see vec_math_avx512.hpp

#include <algorithm>
#include <cmath>
#include <utility>

#include "kernels/x86/attention_x86.hpp"

#pragma GCC push_options
#pragma GCC target("avx2,fma")
namespace grasprt::kernels::x86::avx2 {
namespace {
// In-register 8 x 8 transpose (lane c of r[i] -> lane i of r[c]) for the
// K / V packing.
inline void transpose_tile(__m256* r) {
  __m256 t[8], s[8];
  for (int i = 0; i < 4; ++i) {
    t[2 * i] = _mm256_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm256_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int g = 0; g < 2; ++g) {
    s[4 * g] = _mm256_shuffle_ps(t[4 * g], t[4 * g + 2], 0x44);
    s[4 * g + 1] = _mm256_shuffle_ps(t[4 * g], t[4 * g + 2], 0xEE);
    s[4 * g + 2] = _mm256_shuffle_ps(t[4 * g + 1], t[4 * g + 3], 0x44);
    s[4 * g + 3] = _mm256_shuffle_ps(t[4 * g + 1], t[4 * g + 3], 0xEE);
  }
  for (int k = 0; k < 4; ++k) {
    r[k] = _mm256_permute2f128_ps(s[k], s[4 + k], 0x20);
    r[4 + k] = _mm256_permute2f128_ps(s[k], s[4 + k], 0x31);
  }
}
// Lanes [0, 4): the sum of a's halves; lanes [4, 8): of b's (see the
// avx512 file).
inline __m256 fold_halves2(__m256 a, __m256 b) {
  return _mm256_add_ps(_mm256_permute2f128_ps(a, b, 0x20), _mm256_permute2f128_ps(a, b, 0x31));
}
}  // namespace
#include "kernels/x86/attention_body.inc"
}  // namespace grasprt::kernels::x86::avx2
#pragma GCC pop_options

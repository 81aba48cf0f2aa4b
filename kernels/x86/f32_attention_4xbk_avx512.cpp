// Tiled online-softmax attention, avx512: attention_body.inc for this ISA
// (4 query rows x 4 vectors of keys per tile).
#include "kernels/x86/simd_avx512.hpp"  // first: see vec_math_avx512.hpp

#include <algorithm>
#include <cmath>
#include <utility>

#include "kernels/x86/attention_x86.hpp"

#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512vl,avx512dq,fma")
namespace grasprt::kernels::x86::avx512 {
namespace {
// In-register 16 x 16 transpose (lane c of r[i] -> lane i of r[c]) for the
// K / V packing: 64 shuffles per 256 elements instead of a scalar load and
// store each.
inline void transpose_tile(__m512* r) {
  __m512 t[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  // r[4g + k]: rows 4g..4g+3 of channel 4L + k in 128-bit lane L
  for (int g = 0; g < 4; ++g) {
    r[4 * g] = _mm512_shuffle_ps(t[4 * g], t[4 * g + 2], 0x44);
    r[4 * g + 1] = _mm512_shuffle_ps(t[4 * g], t[4 * g + 2], 0xEE);
    r[4 * g + 2] = _mm512_shuffle_ps(t[4 * g + 1], t[4 * g + 3], 0x44);
    r[4 * g + 3] = _mm512_shuffle_ps(t[4 * g + 1], t[4 * g + 3], 0xEE);
  }
  for (int k = 0; k < 4; ++k) {
    const __m512 u0 = _mm512_shuffle_f32x4(r[k], r[4 + k], 0x88);
    const __m512 u1 = _mm512_shuffle_f32x4(r[k], r[4 + k], 0xDD);
    const __m512 u2 = _mm512_shuffle_f32x4(r[8 + k], r[12 + k], 0x88);
    const __m512 u3 = _mm512_shuffle_f32x4(r[8 + k], r[12 + k], 0xDD);
    t[k] = _mm512_shuffle_f32x4(u0, u2, 0x88);
    t[8 + k] = _mm512_shuffle_f32x4(u0, u2, 0xDD);
    t[4 + k] = _mm512_shuffle_f32x4(u1, u3, 0x88);
    t[12 + k] = _mm512_shuffle_f32x4(u1, u3, 0xDD);
  }
  for (int i = 0; i < 16; ++i) r[i] = t[i];
}
// Lanes [0, 8): the sum of a's halves; lanes [8, 16): of b's (as
// Simd::fold_halves of each, bit for bit): two rows of 8 channels in one
// vector, so they are added and stored unmasked.
inline __m512 fold_halves2(__m512 a, __m512 b) {
  return _mm512_add_ps(_mm512_shuffle_f32x4(a, b, 0x44), _mm512_shuffle_f32x4(a, b, 0xEE));
}
}  // namespace
#include "kernels/x86/attention_body.inc"
}  // namespace grasprt::kernels::x86::avx512
#pragma GCC pop_options

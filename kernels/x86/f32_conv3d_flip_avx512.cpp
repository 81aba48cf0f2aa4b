// AVX-512 8 x 8 float transpose for the conv VJP's per-call re-pack of the
// forward's direct-kernel weights (kernels/conv3d_direct_flip.cpp): two
// rounds of vpermt2ps, 8 per 64 floats, instead of 64 scalar moves.
#include <immintrin.h>

#include <cstdint>

#include "kernels/conv3d_direct.hpp"

namespace grasprt::kernels {

#define GRASPRT_FLIP_TARGET __attribute__((target("avx512f,avx512bw,avx512vl,fma")))

GRASPRT_FLIP_TARGET void f32_transpose_8x8_avx512(const float* src, int src_rows, float* dst,
                                                  int dst_rows) {
  // z[q] holds source rows 2q, 2q+1.
  __m512 z[4];
  for (int q = 0; q < 4; ++q) {
    const int valid = src_rows - 2 * q;  // rows of this pair that exist
    const __mmask16 m = valid >= 2 ? 0xFFFF : valid == 1 ? 0x00FF : 0;
    z[q] = _mm512_maskz_loadu_ps(m, src + 16 * q);
  }
  // Round 1 on 4 source rows: lane c * 4 + r (r < 4) = row r, column c, for
  // columns 0..3 (lo) and 4..7 (hi); index r * 8 + c addresses the pair
  // (z[2q], z[2q+1]) as 32 floats. Round 2: output rows 2m, 2m+1, lane
  // l = (output row l / 8, source row r = l % 8); r < 4 from the first
  // operand (lane (l / 8) * 4 + r), the rest from the second.
  const __m512i lo = _mm512_setr_epi32(0, 8, 16, 24, 1, 9, 17, 25, 2, 10, 18, 26, 3, 11, 19, 27);
  const __m512i hi = _mm512_setr_epi32(4, 12, 20, 28, 5, 13, 21, 29, 6, 14, 22, 30, 7, 15, 23, 31);
  const __m512i o0 = _mm512_setr_epi32(0, 1, 2, 3, 16, 17, 18, 19, 4, 5, 6, 7, 20, 21, 22, 23);
  const __m512i o1 =
      _mm512_setr_epi32(8, 9, 10, 11, 24, 25, 26, 27, 12, 13, 14, 15, 28, 29, 30, 31);
  const __m512 a_lo = _mm512_permutex2var_ps(z[0], lo, z[1]);  // rows 0..3, columns 0..3
  const __m512 b_lo = _mm512_permutex2var_ps(z[0], hi, z[1]);  // rows 0..3, columns 4..7
  const __m512 a_hi = _mm512_permutex2var_ps(z[2], lo, z[3]);  // rows 4..7, columns 0..3
  const __m512 b_hi = _mm512_permutex2var_ps(z[2], hi, z[3]);  // rows 4..7, columns 4..7
  const __m512 out[4] = {
      _mm512_permutex2var_ps(a_lo, o0, a_hi), _mm512_permutex2var_ps(a_lo, o1, a_hi),
      _mm512_permutex2var_ps(b_lo, o0, b_hi), _mm512_permutex2var_ps(b_lo, o1, b_hi)};
  for (int q = 0; q < 4; ++q) {
    const int valid = dst_rows - 2 * q;
    const __mmask16 m = valid >= 2 ? 0xFFFF : valid == 1 ? 0x00FF : 0;
    _mm512_mask_storeu_ps(dst + 16 * q, m, out[q]);
  }
}

}  // namespace grasprt::kernels

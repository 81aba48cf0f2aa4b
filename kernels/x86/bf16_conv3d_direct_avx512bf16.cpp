// AVX-512 BF16 direct conv3d: the f32 kernel's tiling with input-channel
// pairs in each 32-bit lane, multiplied by vdpbf16ps (two channels per
// instruction), plus the repack of an f32 image into those bf16 pairs.
#include <immintrin.h>

#include <algorithm>

#include "kernels/conv3d_direct.hpp"
#include "kernels/x86/bf16_pairs_avx512bf16.hpp"

namespace grasprt::kernels {

#define GRASPRT_CONV3D_TARGET __attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16,fma")))

namespace {
struct Bf16Policy {
  using T = uint32_t;  // (bf16 of channel 2c) | (bf16 of channel 2c+1) << 16
  GRASPRT_CONV3D_TARGET static __m512 load(const uint32_t* p) {
    return _mm512_castsi512_ps(_mm512_loadu_si512(p));
  }
  GRASPRT_CONV3D_TARGET static __m512 madd(__m512 acc, __m512 x, const uint32_t* w) {
    int32_t pair;
    __builtin_memcpy(&pair, w, sizeof(pair));
    return _mm512_dpbf16_ps(acc, (__m512bh)_mm512_castps_si512(x),
                            (__m512bh)_mm512_set1_epi32(pair));
  }
};
}  // namespace

#include "kernels/x86/conv3d_direct_body.inc"

GRASPRT_CONV3D_TARGET void bf16_conv3d_direct_avx512bf16(const Conv3dDirectJob& job, int64_t i0,
                                                         int64_t i1) {
  run_items<Bf16Policy>(job, i0, i1);
}

GRASPRT_CONV3D_TARGET void bf16_pack_rows_avx512bf16(const float* src, int64_t cin, int64_t d,
                                                     int64_t h, int64_t w, Conv3dRows rows,
                                                     int64_t d0, int64_t d1, int64_t c0, int64_t c1,
                                                     uint32_t* dst) {
  const __m512i interleave = x86::bf16_pair_interleave();
  const int64_t pairs = (cin + 1) / 2, plane = h * w, vol = d * plane;
  // Pairs [c0, c1) only.
  for (int64_t id = d0; id < d1; ++id)
    for (int64_t ih = 0; ih < h; ++ih)
      for (int64_t cp = c0; cp < c1; ++cp) {
        const float* s0 = src + 2 * cp * vol + id * plane + ih * w;
        const float* s1 = 2 * cp + 1 < cin ? s0 + vol : nullptr;
        uint32_t* row = dst + ((id * h + ih) * pairs + cp) * rows.wp;
        for (int64_t v = 0; v < rows.halo; ++v) row[v] = 0;
        for (int64_t v = rows.halo + w; v < rows.wp; ++v) row[v] = 0;
        uint32_t* o = row + rows.halo;
        // Whole vectors unmasked: masked loads and stores cost ~3x here
        // (32 x 64^3 at 2 threads: this pack 3.3-4.4 -> 1.7-2.3 ms).
        int64_t v = 0;
        for (; v + 16 <= w; v += 16) {
          const __m512 a = _mm512_loadu_ps(s0 + v);
          const __m512 b = s1 ? _mm512_loadu_ps(s1 + v) : _mm512_setzero_ps();
          _mm512_storeu_si512(o + v, x86::bf16_pairs(a, b, interleave));
        }
        for (; v < w; v += 16) {
          const __mmask16 m = lane_mask(v, w);
          const __m512 a = _mm512_maskz_loadu_ps(m, s0 + v);
          const __m512 b = s1 ? _mm512_maskz_loadu_ps(m, s1 + v) : _mm512_setzero_ps();
          _mm512_mask_storeu_epi32(o + v, m, x86::bf16_pairs(a, b, interleave));
        }
      }
}

}  // namespace grasprt::kernels

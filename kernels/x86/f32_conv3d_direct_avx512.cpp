// AVX-512 f32 direct conv3d: 3 vectors of 16 output pixels x 8 output
// channels (24 zmm accumulators), broadcast weights, masked input loads.
#include <immintrin.h>

#include <algorithm>

#include "kernels/conv3d_direct.hpp"
#include "kernels/conv3d_direct_vjp.hpp"

namespace grasprt::kernels {

#define GRASPRT_CONV3D_TARGET __attribute__((target("avx512f,avx512bw,avx512vl,fma")))

namespace {
struct F32Policy {
  using T = float;
  GRASPRT_CONV3D_TARGET static __m512 load(const float* p) { return _mm512_loadu_ps(p); }
  GRASPRT_CONV3D_TARGET static __m512 madd(__m512 acc, __m512 x, const float* w) {
    return _mm512_fmadd_ps(x, _mm512_set1_ps(*w), acc);
  }
};
}  // namespace

#include "kernels/x86/conv3d_direct_body.inc"

GRASPRT_CONV3D_TARGET void f32_conv3d_direct_avx512(const Conv3dDirectJob& job, int64_t i0,
                                                    int64_t i1) {
  run_items<F32Policy>(job, i0, i1);
}

GRASPRT_CONV3D_TARGET void f32_pack_rows_parity_avx512(const float* src, int64_t cin, int64_t d,
                                                       int64_t h, int64_t w, Conv3dRows rows,
                                                       int64_t d0, int64_t d1, int64_t c0,
                                                       int64_t c1, float* dst) {
  const __m512i even = _mm512_set_epi32(30, 28, 26, 24, 22, 20, 18, 16, 14, 12, 10, 8, 6, 4, 2, 0);
  const __m512i odd = _mm512_set_epi32(31, 29, 27, 25, 23, 21, 19, 17, 15, 13, 11, 9, 7, 5, 3, 1);
  const int64_t plane = h * w, vol = d * plane, half = rows.wp / 2;
  // Each row is first copied into a zero-padded local row, so the split
  // needs no masked loads: masked loads and stores are ~3x slower here
  // (measured, 32 x 64^3: 10.1 ms masked vs 3.8 ms, memcpy pack 3.0 ms).
  constexpr int64_t kLocal = 1024;
  alignas(64) float pad[kLocal + 32];
  const bool local = rows.wp <= kLocal;
  if (local) std::fill(pad, pad + kLocal + 32, 0.0f);
  // Rows outer, as in f32_pack_rows: one sequential stream of writes.
  for (int64_t id = d0; id < d1; ++id)
    for (int64_t ih = 0; ih < h; ++ih)
      for (int64_t ci = c0; ci < c1; ++ci) {
        const float* in = src + ci * vol + id * plane + ih * w;
        float* row = dst + ((id * h + ih) * cin + ci) * rows.wp;
        if (local) {
          // Padded columns [halo, halo + W) hold the row, the rest stay zero.
          std::copy(in, in + w, pad + rows.halo);
          for (int64_t k = 0; k < half; k += 16) {
            const __m512 lo = _mm512_load_ps(pad + 2 * k), hi = _mm512_load_ps(pad + 2 * k + 16);
            const __m512 e = _mm512_permutex2var_ps(lo, even, hi);
            const __m512 o = _mm512_permutex2var_ps(lo, odd, hi);
            if (k + 16 <= half) {
              _mm512_storeu_ps(row + k, e);
              _mm512_storeu_ps(row + half + k, o);
            } else {
              _mm512_mask_storeu_ps(row + k, lane_mask(k, half), e);
              _mm512_mask_storeu_ps(row + half + k, lane_mask(k, half), o);
            }
          }
          continue;
        }
        // Wide rows: padded columns 2k, 2k + 1 are input columns 2k - halo,
        // 2k + 1 - halo (zero outside [0, W); masked-off lanes are not read).
        for (int64_t k = 0; k < half; k += 16) {
          const int64_t col0 = 2 * k - rows.halo;
          const __m512 lo = _mm512_maskz_loadu_ps(lane_mask(col0, w), in + col0);
          const __m512 hi = _mm512_maskz_loadu_ps(lane_mask(col0 + 16, w), in + col0 + 16);
          const __mmask16 m = lane_mask(k, half);
          _mm512_mask_storeu_ps(row + k, m, _mm512_permutex2var_ps(lo, even, hi));
          _mm512_mask_storeu_ps(row + half + k, m, _mm512_permutex2var_ps(lo, odd, hi));
        }
      }
}

GRASPRT_CONV3D_TARGET void f32_interleave_pairs_avx512(const float* even, const float* odd,
                                                       int64_t n, float* out) {
  const __m512i lo = _mm512_set_epi32(23, 7, 22, 6, 21, 5, 20, 4, 19, 3, 18, 2, 17, 1, 16, 0);
  const __m512i hi = _mm512_set_epi32(31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8);
  const int64_t n0 = (n + 1) / 2, n1 = n / 2;  // even and odd counts
  // Whole 32-element blocks without masks: masked loads and stores cost ~3x
  // here (see the parity pack above; 32 x 64^3: 4.5 -> 1.85 ms per call).
  // Non-temporal stores measured no faster (1.9-2.5 ms).
  int64_t j = 0;
  if (even && odd) {
    for (; j + 16 <= n1; j += 16) {
      const __m512 e = _mm512_loadu_ps(even + j), o = _mm512_loadu_ps(odd + j);
      const __m512 a = _mm512_permutex2var_ps(e, lo, o), b = _mm512_permutex2var_ps(e, hi, o);
      _mm512_storeu_ps(out + 2 * j, a);
      _mm512_storeu_ps(out + 2 * j + 16, b);
    }
  }
  for (; j < n0; j += 16) {
    const __mmask16 m0 = lane_mask(j, n0), m1 = lane_mask(j, n1);
    const __m512 e = even ? _mm512_maskz_loadu_ps(m0, even + j) : _mm512_setzero_ps();
    const __m512 o = odd ? _mm512_maskz_loadu_ps(m1, odd + j) : _mm512_setzero_ps();
    // out[2j .. 2j+31]; lanes past n masked off.
    _mm512_mask_storeu_ps(out + 2 * j, lane_mask(2 * j, n), _mm512_permutex2var_ps(e, lo, o));
    _mm512_mask_storeu_ps(out + 2 * j + 16, lane_mask(2 * j + 16, n),
                          _mm512_permutex2var_ps(e, hi, o));
  }
}

}  // namespace grasprt::kernels

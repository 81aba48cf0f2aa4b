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

GRASPRT_CONV3D_TARGET void f32_interleave_pairs_avx512(const float* even, const float* odd,
                                                       int64_t n, float* out) {
  const __m512i lo = _mm512_set_epi32(23, 7, 22, 6, 21, 5, 20, 4, 19, 3, 18, 2, 17, 1, 16, 0);
  const __m512i hi = _mm512_set_epi32(31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8);
  const int64_t n0 = (n + 1) / 2, n1 = n / 2;  // even and odd counts
  for (int64_t j = 0; j < n0; j += 16) {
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

// AVX-512 repack for the direct kernel's lane-rows mode (narrow 2-D
// outputs, see kernels/conv3d_direct.hpp): each 16-lane vector holds R whole
// output rows of one tap's input pixels, so no lane idles on 8-wide planes.
#include <immintrin.h>

#include <algorithm>

#include "kernels/conv3d_direct.hpp"

namespace grasprt::kernels {

#define GRASPRT_LANE_ROWS_TARGET __attribute__((target("avx512f,avx512bw,avx512vl")))

GRASPRT_LANE_ROWS_TARGET void f32_pack_lane_rows_avx512(const float* x, const ConvGeometry& g,
                                                        int64_t r, int64_t nvec, int64_t i0,
                                                        int64_t i1, float* dst) {
  const int64_t ow = g.ow, s = g.sw;
  const int64_t span = (ow - 1) * s + 1;  // input columns one output row reads
  const __mmask16 row_lanes = static_cast<__mmask16>((1u << ow) - 1u);
  for (int64_t i = i0; i < i1; ++i) {
    const int64_t t = i / nvec, q = i % nvec;
    const int64_t bb = t / g.kw, c = t % g.kw;
    const int64_t iw0 = c - g.pw;
    // Columns of the span inside the image: lanes k with 0 <= iw0 + k < W.
    const int64_t lo = std::clamp<int64_t>(-iw0, 0, span),
                  hi = std::clamp<int64_t>(g.iw - iw0, lo, span);
    const __mmask16 load = static_cast<__mmask16>(((1u << hi) - 1u) & ~((1u << lo) - 1u));
    float* out = dst + i * g.cin * 16;
    for (int64_t ci = 0; ci < g.cin; ++ci) {
      const float* plane = x + ci * g.ih * g.iw;
      __m512 v = _mm512_setzero_ps();
      for (int64_t k = 0; k < r; ++k) {
        const int64_t oh = q * r + k;
        const int64_t ih = oh * s + bb - g.ph;
        if (oh >= g.oh || ih < 0 || ih >= g.ih || load == 0) continue;
        // Lanes outside [lo, hi) are not read, so the base may sit before
        // the row.
        __m512 row = _mm512_maskz_loadu_ps(load, plane + ih * g.iw + iw0);
        if (s == 2) row = _mm512_maskz_compress_ps(0x5555, row);
        v = _mm512_mask_expand_ps(v, static_cast<__mmask16>(row_lanes << (k * ow)), row);
      }
      _mm512_storeu_ps(out + ci * 16, v);
    }
  }
}

}  // namespace grasprt::kernels

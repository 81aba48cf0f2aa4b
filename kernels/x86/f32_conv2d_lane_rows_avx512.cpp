// AVX-512 repacks for the direct kernel's lane-rows mode (narrow 2-D
// outputs, see kernels/conv3d_direct.hpp): each 16-lane vector holds R whole
// output rows of one tap's input pixels, so no lane idles on 8-wide planes.
// The f32 pack and its bf16-pair variant (AVX-512 BF16) share the gather.
#include <immintrin.h>

#include <algorithm>

#include "kernels/conv3d_direct.hpp"
#include "kernels/x86/bf16_pairs_avx512bf16.hpp"

namespace grasprt::kernels {

#define GRASPRT_LANE_ROWS_TARGET __attribute__((target("avx512f,avx512bw,avx512vl")))
#define GRASPRT_LANE_ROWS_BF16_TARGET \
  __attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16")))

namespace {

// Tap t = (bb, c) of the kernel: its first input column and the lanes of an
// output row's span inside the image.
struct LaneRowsTap {
  int64_t bb, iw0;
  __mmask16 load;
};

GRASPRT_LANE_ROWS_TARGET inline LaneRowsTap lane_rows_tap(const ConvGeometry& g, int64_t t) {
  const int64_t span = (g.ow - 1) * g.sw + 1;  // input columns one output row reads
  LaneRowsTap tp;
  tp.bb = t / g.kw;
  tp.iw0 = t % g.kw - g.pw;
  // Columns of the span inside the image: lanes k with 0 <= iw0 + k < W.
  const int64_t lo = std::clamp<int64_t>(-tp.iw0, 0, span),
                hi = std::clamp<int64_t>(g.iw - tp.iw0, lo, span);
  tp.load = static_cast<__mmask16>(((1u << hi) - 1u) & ~((1u << lo) - 1u));
  return tp;
}

// Vector q of one input plane [H][W] at tap tp.
GRASPRT_LANE_ROWS_TARGET inline __m512 lane_rows_vector(const float* plane, const ConvGeometry& g,
                                                        const LaneRowsTap& tp, int64_t r,
                                                        int64_t q) {
  const __mmask16 row_lanes = static_cast<__mmask16>((1u << g.ow) - 1u);
  __m512 v = _mm512_setzero_ps();
  for (int64_t k = 0; k < r; ++k) {
    const int64_t oh = q * r + k;
    const int64_t ih = oh * g.sh + tp.bb - g.ph;
    if (oh >= g.oh || ih < 0 || ih >= g.ih || tp.load == 0) continue;
    // Lanes outside [lo, hi) are not read, so the base may sit before the row.
    __m512 row = _mm512_maskz_loadu_ps(tp.load, plane + ih * g.iw + tp.iw0);
    if (g.sw == 2) row = _mm512_maskz_compress_ps(0x5555, row);
    v = _mm512_mask_expand_ps(v, static_cast<__mmask16>(row_lanes << (k * g.ow)), row);
  }
  return v;
}

}  // namespace

GRASPRT_LANE_ROWS_TARGET void f32_pack_lane_rows_avx512(const float* x, const ConvGeometry& g,
                                                        int64_t r, int64_t nvec, int64_t i0,
                                                        int64_t i1, float* dst) {
  for (int64_t i = i0; i < i1; ++i) {
    const LaneRowsTap tp = lane_rows_tap(g, i / nvec);
    float* out = dst + i * g.cin * 16;
    for (int64_t ci = 0; ci < g.cin; ++ci)
      _mm512_storeu_ps(out + ci * 16, lane_rows_vector(x + ci * g.ih * g.iw, g, tp, r, i % nvec));
  }
}

GRASPRT_LANE_ROWS_BF16_TARGET void bf16_pack_lane_rows_avx512bf16(const float* x,
                                                                  const ConvGeometry& g, int64_t r,
                                                                  int64_t nvec, int64_t i0,
                                                                  int64_t i1, uint32_t* dst) {
  const __m512i interleave = x86::bf16_pair_interleave();
  const int64_t pairs = (g.cin + 1) / 2, plane = g.ih * g.iw;
  for (int64_t i = i0; i < i1; ++i) {
    const LaneRowsTap tp = lane_rows_tap(g, i / nvec);
    const int64_t q = i % nvec;
    uint32_t* out = dst + i * pairs * 16;
    for (int64_t cp = 0; cp < pairs; ++cp) {
      const __m512 a = lane_rows_vector(x + 2 * cp * plane, g, tp, r, q);
      const __m512 b = 2 * cp + 1 < g.cin ? lane_rows_vector(x + (2 * cp + 1) * plane, g, tp, r, q)
                                          : _mm512_setzero_ps();
      _mm512_storeu_si512(out + cp * 16, x86::bf16_pairs(a, b, interleave));
    }
  }
}

}  // namespace grasprt::kernels

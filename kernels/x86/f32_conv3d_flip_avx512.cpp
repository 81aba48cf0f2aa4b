// AVX-512 8 x 8 float transpose for the conv VJP's per-call re-pack of the
// forward's direct-kernel weights (kernels/conv3d_direct_flip.cpp): two
// rounds of vpermt2ps, 8 per 64 floats, instead of 64 scalar moves.
#include <immintrin.h>

#include <algorithm>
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

namespace grasprt::kernels {
namespace {

// One tile of the lane-rows VJP: vectors q0 .. q0 + NV - 1 of the plane x
// the 8 dx channels of block b (FULL: all 8 exist). Weights are broadcast
// straight from the forward's pack: W'[t'][co][c] = W[co][8b + c][taps - 1 -
// t'] sits at run(cb = co / 8, tap, 8b) + 8c + co % 8, one 256-byte run per
// (tap, 8 dy channels), each in another page, so the runs ahead are
// prefetched. FMAs in the resident flipped pack's order (taps outer, dy
// channels inner, from zero), so dx keeps its bits.
template <int NV, bool FULL>
GRASPRT_FLIP_TARGET void lane_rows_flip_tile(const Conv2dLaneRowsFlipJob& j, int64_t q0,
                                             int64_t b) {
  const ConvGeometry& f = *j.f;
  const int64_t taps = f.kh * f.kw, dyc = f.cin, dxc = f.cout;
  const int64_t ncb = (dyc + kConv3dCb - 1) / kConv3dCb;
  const int cv = static_cast<int>(std::min<int64_t>(kConv3dCb, dxc - b * kConv3dCb));
  // Broadcast offsets of the 8 dx channels inside a run (a partial block
  // re-reads its last channel instead of reading past the pack).
  int64_t wo[kConv3dCb];
  for (int c = 0; c < kConv3dCb; ++c) wo[c] = (FULL ? c : std::min(c, cv - 1)) * kConv3dCb;
  // Run (t, cb) starts at tap_base(t) + cb * cbs.
  const int64_t cbs = taps * dxc * kConv3dCb;
  auto tap_base = [&](int64_t t) {
    return j.w + conv3d_w_offset(0, taps - 1 - t, b * kConv3dCb, taps, dxc, j.w_ci_block);
  };
  // The prefetch cursor runs kAhead runs ahead of the FMAs, into L2
  // (1280 -> 1280 @8^2, min of 30: 8 runs into L1 6.63-6.70 ms, 16 into L2
  // 6.50-6.68, 32 into L2 6.60-6.70; per-run divisions instead of this
  // cursor 8.2 ms).
  constexpr int64_t kAhead = 16;
  int64_t pt = 0, pcb = 0;
  const float* pbase = tap_base(0);
  auto prefetch_next = [&] {
    if (pt >= taps) return;
    const char* p = reinterpret_cast<const char*>(pbase + pcb * cbs);
    for (int o = 0; o < 256; o += 64) _mm_prefetch(p + o, _MM_HINT_T1);
    if (++pcb == ncb) {
      pcb = 0;
      if (++pt < taps) pbase = tap_base(pt);
    }
  };
  __m512 acc[NV][kConv3dCb];
#pragma GCC unroll 8
  for (int c = 0; c < kConv3dCb; ++c)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) acc[v][c] = _mm512_setzero_ps();
  for (int64_t k = 0; k < kAhead; ++k) prefetch_next();
  for (int64_t t = 0; t < taps; ++t) {
    const float* xv_ptr[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) xv_ptr[v] = j.xp + (t * j.nvec + q0 + v) * dyc * 16;
    const float* wr = tap_base(t);
    for (int64_t cb = 0; cb < ncb; ++cb, wr += cbs) {
      prefetch_next();
      const int64_t n = std::min<int64_t>(kConv3dCb, dyc - cb * kConv3dCb);
      auto step = [&](int64_t jj) {
        __m512 xv[NV];
#pragma GCC unroll 4
        for (int v = 0; v < NV; ++v) xv[v] = _mm512_loadu_ps(xv_ptr[v] + jj * 16);
#pragma GCC unroll 8
        for (int c = 0; c < kConv3dCb; ++c) {
          const __m512 wv = _mm512_set1_ps(wr[(FULL ? c * kConv3dCb : wo[c]) + jj]);
#pragma GCC unroll 4
          for (int v = 0; v < NV; ++v) acc[v][c] = _mm512_fmadd_ps(xv[v], wv, acc[v][c]);
        }
      };
      if (n == kConv3dCb) {
#pragma GCC unroll 8
        for (int64_t jj = 0; jj < kConv3dCb; ++jj) step(jj);
      } else {
        for (int64_t jj = 0; jj < n; ++jj) step(jj);
      }
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) xv_ptr[v] += n * 16;
    }
  }
  const int64_t plane = f.oh * f.ow;
  float* yb = j.dx + b * kConv3dCb * plane;
#pragma GCC unroll 4
  for (int v = 0; v < NV; ++v) {
    const int64_t oh = (q0 + v) * j.lane_rows;
    const int64_t lanes = std::min<int64_t>(j.lane_rows, f.oh - oh) * f.ow;
    const __mmask16 m = static_cast<__mmask16>((1u << lanes) - 1u);
#pragma GCC unroll 8
    for (int c = 0; c < kConv3dCb; ++c)
      if (c < cv) _mm512_mask_storeu_ps(yb + c * plane + oh * f.ow, m, acc[v][c]);
  }
}

template <bool FULL>
GRASPRT_FLIP_TARGET void lane_rows_flip_item(const Conv2dLaneRowsFlipJob& j, int64_t tile,
                                             int64_t b) {
  // The forward's split of the plane's vector rows (run_tile): groups of 3,
  // a 3 + 1 remainder as 2 + 2.
  const int64_t rows = j.nvec, groups = j.tiles;
  int64_t q0 = tile * kConv3dNv;
  int64_t nv = std::min<int64_t>(kConv3dNv, rows - q0);
  if (rows % kConv3dNv == 1 && rows > kConv3dNv && tile >= groups - 2) {
    q0 = rows - 4 + (tile - (groups - 2)) * 2;
    nv = 2;
  }
  if (nv == 3)
    lane_rows_flip_tile<3, FULL>(j, q0, b);
  else if (nv == 2)
    lane_rows_flip_tile<2, FULL>(j, q0, b);
  else
    lane_rows_flip_tile<1, FULL>(j, q0, b);
}

}  // namespace

GRASPRT_FLIP_TARGET void f32_conv2d_lane_rows_flip_avx512(const Conv2dLaneRowsFlipJob& j,
                                                          int64_t i0, int64_t i1) {
  for (int64_t i = i0; i < i1; ++i) {
    const int64_t b = i / j.tiles, tile = i % j.tiles;
    if ((b + 1) * kConv3dCb <= j.f->cout)
      lane_rows_flip_item<true>(j, tile, b);
    else
      lane_rows_flip_item<false>(j, tile, b);
  }
}

}  // namespace grasprt::kernels

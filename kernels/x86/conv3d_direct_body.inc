// Body of the direct conv3d microkernel (see kernels/conv3d_direct.hpp),
// shared by the f32 and bf16 ISA files. The includer defines
// GRASPRT_CONV3D_TARGET and a policy struct with
//   using T;                                  // stored element (float or bf16 pair)
//   static __m512 load(const T*);              // 16 elements
//   static __m512 madd(__m512 acc, __m512 x, const T* w);  // acc += x * broadcast(*w)
// and then instantiates run_items<Policy>.

namespace {

constexpr int kCb = kConv3dCb;
constexpr int kNv = kConv3dNv;

// Lanes l in [0, 16) with 0 <= i0 + l < n.
GRASPRT_CONV3D_TARGET inline __mmask16 lane_mask(int64_t i0, int64_t n) {
  const int64_t lo = std::clamp<int64_t>(-i0, 0, 16);
  const int64_t hi = std::clamp<int64_t>(n - i0, lo, 16);
  return static_cast<__mmask16>(((1u << hi) - 1u) & ~((1u << lo) - 1u));
}

// One tile: the 16-pixel vector at column ow0 of NV consecutive output rows
// oh0.. of output plane od of image b, for every output-channel block. A
// column of rows (not a run along W) keeps the rows a tile reads small
// enough for L1: kD x (NV + kH - 1) rows of 16 + halo pixels per channel.
// PAR: stride-2 rows split by column parity (Conv3dDirectJob::w_parity).
template <class P, int S, bool PAR, int NV>
GRASPRT_CONV3D_TARGET void conv_tile(const Conv3dDirectJob& j, int64_t b, int64_t od, int64_t oh0,
                                     int64_t ow0_, int64_t cob0, int64_t cob1) {
  using T = typename P::T;
  const ConvGeometry& g = *j.g;
  const int64_t taps = g.kd * g.kh * g.kw;
  const int64_t out_plane = g.oh * g.ow;
  const int64_t steps = j.cin_steps;
  const T* xb = static_cast<const T*>(j.x);  // the repacked image b
  const T* zero = static_cast<const T*>(j.zero_rows);
  const int64_t cs = j.ci_stride, rs = j.row_stride, ps = j.plane_stride;
  int64_t oh[NV], ow0[NV];
  __mmask16 sm[NV];  // output lanes inside the row
  for (int v = 0; v < NV; ++v) {
    oh[v] = oh0 + v;
    ow0[v] = ow0_;
    sm[v] = lane_mask(0, g.ow - ow0[v]);
    if (j.lane_rows) {  // vector oh0 + v: lane_rows whole output rows from row oh[v]
      oh[v] = (oh0 + v) * j.lane_rows;
      sm[v] = lane_mask(0, std::min<int64_t>(j.lane_rows, g.oh - oh[v]) * g.ow);
    }
  }
  // The taps inside the volume along D, with each vector's first input
  // element (in the zero rows for rows outside H; the halo covers W).
  const T* base[kMaxTaps][NV];
  int64_t wtap[kMaxTaps];
  int nt = 0;
  if (j.lane_rows) {  // the pack already holds every tap's pixels (zeros outside)
    for (; nt < g.kh * g.kw; ++nt) {
      wtap[nt] = nt;
      for (int v = 0; v < NV; ++v) base[nt][v] = xb + (nt * j.nvec + oh0 + v) * steps * 16;
    }
  }
  for (int64_t a = 0; a < g.kd && !j.lane_rows; ++a) {
    const int64_t id = od * S + a - g.pd;
    if (id < 0 || id >= g.id) continue;
    for (int64_t bb = 0; bb < g.kh; ++bb)
      for (int64_t c = 0; c < g.kw; ++c, ++nt) {
        wtap[nt] = (a * g.kh + bb) * g.kw + c;
        for (int v = 0; v < NV; ++v) {
          const int64_t ih = oh[v] * S + bb - g.ph;
          int64_t iw0 = ow0[v] * S + c - g.pw + j.halo;  // >= 0: the halo is pw
          // Column iw0 of a parity-split row: half iw0 % 2, index iw0 / 2.
          if constexpr (PAR) iw0 = (iw0 & 1) * (cs / 2) + (iw0 >> 1);
          base[nt][v] = ih < 0 || ih >= g.ih ? zero + iw0 : xb + id * ps + ih * rs + iw0;
        }
      }
  }
  const __m512i even = _mm512_set_epi32(30, 28, 26, 24, 22, 20, 18, 16, 14, 12, 10, 8, 6, 4, 2, 0);
  for (int64_t cob = cob0; cob < cob1; ++cob) {
    const int64_t co0 = cob * kCb;
    const int cv = static_cast<int>(std::min<int64_t>(kCb, g.cout - co0));
    float* yc = j.y + ((b * g.cout + co0) * g.od + od) * out_plane;
    __m512 acc[NV][kCb];
#pragma GCC unroll 8
    for (int c = 0; c < kCb; ++c) {
      const __m512 init = j.bias && c < cv ? _mm512_set1_ps(j.bias[co0 + c]) : _mm512_setzero_ps();
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) acc[v][c] = init;
    }
    const T* wc = static_cast<const T*>(j.w) + cob * taps * steps * kCb;
    // Chunks outer, taps inner (the chunk's input rows stay in L1), except
    // in lane-rows mode: its pack holds each tap's rows apart, so there taps
    // stay outer and each tap's channels are one sequential stream.
    const int64_t nch = (steps + j.ci_block - 1) / j.ci_block;
    const bool tap_outer = j.lane_rows != 0;
    const int64_t n1 = tap_outer ? nt : nch, n2 = tap_outer ? nch : nt;
    for (int64_t i1 = 0; i1 < n1; ++i1)
      for (int64_t i2 = 0; i2 < n2; ++i2) {
        const int64_t t = tap_outer ? i1 : i2, c0 = (tap_outer ? i2 : i1) * j.ci_block;
        const int64_t len = std::min(j.ci_block, steps - c0);
        const T* ptr[NV];
#pragma GCC unroll 4
        for (int v = 0; v < NV; ++v) ptr[v] = base[t][v] + c0 * cs;
        // The chunk's weights are [taps][len][kCb].
        const T* wt = wc + c0 * taps * kCb + wtap[t] * len * kCb;
#pragma GCC unroll 2
        for (int64_t ci = 0; ci < len; ++ci) {
          __m512 xv[NV];
#pragma GCC unroll 4
          for (int v = 0; v < NV; ++v) {
            if constexpr (S == 1 || PAR) {
              xv[v] = P::load(ptr[v]);
            } else {
              const __m512 lo = P::load(ptr[v]);
              const __m512 hi = P::load(ptr[v] + 16);
              xv[v] = _mm512_permutex2var_ps(lo, even, hi);
            }
            ptr[v] += cs;
          }
#pragma GCC unroll 8
          for (int c2 = 0; c2 < kCb; ++c2)
#pragma GCC unroll 4
            for (int v = 0; v < NV; ++v) acc[v][c2] = P::madd(acc[v][c2], xv[v], wt + c2);
          wt += kCb;
        }
      }
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      float* yv = yc + oh[v] * g.ow + ow0[v];
      // Constant indices only, so acc stays in registers.
#pragma GCC unroll 8
      for (int c2 = 0; c2 < kCb; ++c2)
        if (c2 < cv) _mm512_mask_storeu_ps(yv + c2 * g.od * out_plane, sm[v], acc[v][c2]);
    }
  }
}

template <class P, int S, bool PAR>
GRASPRT_CONV3D_TARGET void run_tile(const Conv3dDirectJob& j, int64_t od, int64_t t, int64_t cob0,
                                    int64_t cob1) {
  const ConvGeometry& g = *j.g;
  const int64_t vr = (g.ow + 15) / 16;  // vector columns per output row
  const int64_t groups = j.tiles / vr;  // groups of kNv rows
  const int64_t grp = t / vr, col = t % vr, b = 0;
  const int64_t rows = j.lane_rows ? j.nvec : g.oh;  // vector rows of the plane
  int64_t oh0 = grp * kNv;
  int64_t nv = std::min<int64_t>(kNv, rows - oh0);
  if (rows % kNv == 1 && rows > kNv && grp >= groups - 2) {  // 3+1 rows -> 2+2
    oh0 = rows - 4 + (grp - (groups - 2)) * 2;
    nv = 2;
  }
  switch (nv) {
    case 3:
      conv_tile<P, S, PAR, 3>(j, b, od, oh0, col * 16, cob0, cob1);
      break;
    case 2:
      conv_tile<P, S, PAR, 2>(j, b, od, oh0, col * 16, cob0, cob1);
      break;
    default:
      conv_tile<P, S, PAR, 1>(j, b, od, oh0, col * 16, cob0, cob1);
      break;
  }
}

// Item i is (chunk, plane, band) with the band fastest (conv3d_items).
template <class P, int S, bool PAR>
GRASPRT_CONV3D_TARGET void run_items_s(const Conv3dDirectJob& j, int64_t i0, int64_t i1) {
  const ConvGeometry& g = *j.g;
  const int64_t ncob = (g.cout + kCb - 1) / kCb;
  const int64_t nb = (j.tiles + j.band - 1) / j.band;
  for (int64_t i = i0; i < i1; ++i) {
    const int64_t bi = i % nb, od = (i / nb) % g.od;
    const int64_t cob0 = i / (nb * g.od) * j.cob_chunk;
    const int64_t cob1 = std::min(ncob, cob0 + j.cob_chunk);
    const int64_t t0 = bi * j.band, t1 = std::min(j.tiles, t0 + j.band);
    if (t1 - t0 == 1) {
      run_tile<P, S, PAR>(j, od, t0, cob0, cob1);
      continue;
    }
    // Blocks outer, tiles inner: one block's weights are read from memory
    // once per band and from L2 by its other tiles, while the band's input
    // rows stay in L2 for the whole chunk.
    for (int64_t cob = cob0; cob < cob1; ++cob)
      for (int64_t t = t0; t < t1; ++t) run_tile<P, S, PAR>(j, od, t, cob, cob + 1);
  }
}

template <class P>
GRASPRT_CONV3D_TARGET void run_items(const Conv3dDirectJob& j, int64_t i0, int64_t i1) {
  if (j.g->sw == 2 && !j.lane_rows && j.w_parity)  // the lane-rows pack has the stride applied
    run_items_s<P, 2, true>(j, i0, i1);
  else if (j.g->sw == 2 && !j.lane_rows)
    run_items_s<P, 2, false>(j, i0, i1);
  else
    run_items_s<P, 1, false>(j, i0, i1);
}

}  // namespace

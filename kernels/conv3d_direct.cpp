#include "kernels/conv3d_direct.hpp"

#include <algorithm>
#include <cstring>

#include "engine/dtype.hpp"
#include "engine/threads.hpp"

namespace grasprt::kernels {

void f32_pack_rows(const float* src, int64_t cin, int64_t d, int64_t h, int64_t w, Conv3dRows rows,
                   int64_t d0, int64_t d1, int64_t c0, int64_t c1, float* dst) {
  const int64_t plane = h * w, vol = d * plane;
  // Rows outer, channels inner: the destination is written as one sequential
  // stream. (Channels outer, reading each plane sequentially, measured slower:
  // 32 -> 64 @64^3 s2 14.1-15.0 -> 18.0-18.2 ms, its rows of 66 floats then
  // share partly written lines with rows written 64 rows later.)
  for (int64_t id = d0; id < d1; ++id)
    for (int64_t ih = 0; ih < h; ++ih)
      for (int64_t ci = c0; ci < c1; ++ci) {
        float* row = dst + ((id * h + ih) * cin + ci) * rows.wp;
        std::fill(row, row + rows.halo, 0.0f);
        std::memcpy(row + rows.halo, src + ci * vol + id * plane + ih * w,
                    sizeof(float) * static_cast<size_t>(w));
        std::fill(row + rows.halo + w, row + rows.wp, 0.0f);
      }
}

Conv3dRows conv3d_rows(const ConvGeometry& g) {
  // Input columns the used lanes read: [-pw, (OW - 1) * sw + kw - 1 - pw].
  const int64_t left = std::max<int64_t>(g.pw, 0);
  const int64_t right = std::max<int64_t>((g.ow - 1) * g.sw + g.kw - 1 - g.pw - (g.iw - 1), 0);
  return {left, left + g.iw + right};
}

bool Conv3dDirect::supports(int64_t kd, int64_t kh, int64_t kw, int stride, int /*padding*/) {
  return (stride == 1 || stride == 2) && kd <= 7 && kh <= 7 && kw <= 7;
}

int64_t conv3d_ci_block(int64_t kd, int64_t steps) {
  // Chunks pay at the VAE shapes (docs/kernels-conv2d.md, session 5) but
  // cost 1280 -> 1280 @8^2 (lane rows, its 2.9 MB pack streamed from L3)
  // 6.5 -> 7.2-10.5 ms, so wider inputs keep one chunk. Session 6 measured
  // chunks at 640 -> 640 @16^2 (neutral) and 1280 @8^2 run as channel passes
  // with partial sums in y (6.0 -> 6.9-7.8 ms): not kept.
  int64_t cb = kd > 1 || steps > 512 ? steps : 64;
  return std::max<int64_t>(1, std::min(cb, steps));
}

Result<Conv3dDirect> Conv3dDirect::create(const float* w, int64_t cout, int64_t cin, int64_t kd,
                                          int64_t kh, int64_t kw, bool bf16) {
  Conv3dDirect d;
  d.cout_ = cout;
  d.cin_ = cin;
  d.kd_ = kd;
  d.taps_ = kd * kh * kw;
  d.bf16_ = bf16;
  const int64_t ncob = (cout + kConv3dCb - 1) / kConv3dCb;
  const int64_t steps = bf16 ? (cin + 1) / 2 : cin;
  d.ci_block_ = conv3d_ci_block(kd, steps);
  const size_t elems = static_cast<size_t>(ncob * d.taps_ * steps * kConv3dCb);
  GRASPRT_ASSIGN_OR_RETURN(d.w_, AlignedBuffer::allocate(elems * 4));
  // Large packs (1280 -> 1280 3x3: 59 MB) on huge pages: the lane-rows VJP
  // reads them in 256-byte runs a page apart.
  if (elems * 4 >= (size_t{8} << 20)) advise_huge_pages(d.w_.data(), elems * 4);
  std::memset(d.w_.data(), 0, elems * 4);
  // w [co][ci][tap] -> [co / Cb][ci chunk][tap][ci (or pair)][co % Cb]
  for (int64_t co = 0; co < cout; ++co)
    for (int64_t ci = 0; ci < cin; ++ci)
      for (int64_t t = 0; t < d.taps_; ++t) {
        const float v = w[(co * cin + ci) * d.taps_ + t];
        const int64_t cob = co / kConv3dCb, c = co % kConv3dCb;
        const size_t at = static_cast<size_t>(
            conv3d_w_offset(cob, t, bf16 ? ci / 2 : ci, d.taps_, steps, d.ci_block_) + c);
        if (bf16) {
          auto* dst = reinterpret_cast<uint16_t*>(d.w_.data());
          dst[2 * at + (ci & 1)] = f32_to_bf16(v);
        } else {
          reinterpret_cast<float*>(d.w_.data())[at] = v;
        }
      }
  return d;
}

namespace {
// Elements of the repacked image; after it a tail of 64 (the unused lanes of
// its last vectors, 32 elements for stride 2), then the zero rows and their
// tail.
int64_t packed_elems(const ConvGeometry& g, int64_t steps, Conv3dRows rows) {
  return steps * g.id * g.ih * rows.wp + 64;
}
int64_t zero_elems(int64_t steps, Conv3dRows rows) {
  return steps * rows.wp + 64;
}
}  // namespace

int64_t Conv3dDirect::lane_rows(const ConvGeometry& g) const {
  const bool two_d = g.kd == 1 && g.id == 1 && g.od == 1;
  return two_d && g.ow <= 8 && g.kh * g.kw <= kMaxTaps ? 16 / g.ow : 0;
}

bool Conv3dDirect::w_parity(const ConvGeometry& g) const {
  // 3-D only: measured (2 threads, min of 9) 32 -> 64 @64^3 s2 11.7-11.9 ms
  // vs 12.6-12.7 with two loads + a permute, but 2-D 320 -> 320 @32^2 s2
  // 1.74-1.79 vs 1.61-1.62 ms.
  const bool two_d = g.kd == 1 && g.id == 1 && g.od == 1;
  return !bf16_ && !two_d && g.sw == 2;
}

Conv3dRows Conv3dDirect::forward_rows(const ConvGeometry& g) const {
  Conv3dRows r = conv3d_rows(g);
  if (w_parity(g)) r.wp += r.wp & 1;
  return r;
}

size_t Conv3dDirect::scratch_bytes(const ConvGeometry& g) const {
  if (const int64_t r = lane_rows(g)) {
    const int64_t nvec = (g.oh + r - 1) / r, steps = bf16_ ? (g.cin + 1) / 2 : g.cin;
    return sizeof(float) * static_cast<size_t>(g.kh * g.kw * nvec * steps * 16);
  }
  return scratch_bytes(g, forward_rows(g));
}

size_t Conv3dDirect::scratch_bytes(const ConvGeometry& g, Conv3dRows rows) const {
  const int64_t steps = bf16_ ? (g.cin + 1) / 2 : g.cin;
  return sizeof(uint32_t) *
         static_cast<size_t>(packed_elems(g, steps, rows) + zero_elems(steps, rows));
}

void Conv3dDirect::pack(const float* xb, const ConvGeometry& g, Conv3dRows rows,
                        std::byte* dst) const {
  const int64_t steps = bf16_ ? (g.cin + 1) / 2 : g.cin;
  for_pack_items(g.id, steps, [&](int64_t d0, int64_t d1, int64_t c0, int64_t c1) {
    if (w_parity(g))
      f32_pack_rows_parity_avx512(xb, g.cin, g.id, g.ih, g.iw, rows, d0, d1, c0, c1,
                                  reinterpret_cast<float*>(dst));
    else if (bf16_)
      bf16_pack_rows_avx512bf16(xb, g.cin, g.id, g.ih, g.iw, rows, d0, d1, c0, c1,
                                reinterpret_cast<uint32_t*>(dst));
    else
      f32_pack_rows(xb, g.cin, g.id, g.ih, g.iw, rows, d0, d1, c0, c1,
                    reinterpret_cast<float*>(dst));
  });
  // The tails and the zero rows (32-bit elements).
  const int64_t image = packed_elems(g, steps, rows) - 64;
  std::memset(dst + 4 * image, 0,
              sizeof(uint32_t) * static_cast<size_t>(64 + zero_elems(steps, rows)));
}

void Conv3dDirect::run_packed(const std::byte* xp, Conv3dRows rows, const float* bias, float* yb,
                              const ConvGeometry& g) const {
  const int64_t steps = bf16_ ? (g.cin + 1) / 2 : g.cin;
  const int64_t ncob = (g.cout + kConv3dCb - 1) / kConv3dCb;
  const Conv3dSchedule sc = schedule(g, rows);
  const Conv3dDirectJob job{&g,
                            xp,
                            w_.data(),
                            bias,
                            yb,
                            steps,
                            tiles(g),
                            sc.chunk,
                            0,
                            0,
                            rows.wp,
                            steps * rows.wp,
                            g.ih * steps * rows.wp,
                            rows.halo,
                            xp + 4 * packed_elems(g, steps, rows),
                            w_parity(g),
                            sc.band,
                            ci_block_};
  parallel_for_claimed(conv3d_items(job, ncob), [&](int64_t i0, int64_t i1) {
    if (bf16_)
      bf16_conv3d_direct_avx512bf16(job, i0, i1);
    else
      f32_conv3d_direct_avx512(job, i0, i1);
  });
}

Conv3dSchedule conv3d_schedule(const ConvGeometry& g, int64_t tiles, int64_t wp, int64_t steps,
                               size_t block) {
  const int64_t ncob = (g.cout + kConv3dCb - 1) / kConv3dCb;
  constexpr size_t kL2 = size_t{1} << 20;  // per core (AMD EPYC here)
  if (static_cast<size_t>(ncob) * block <= kL2 / 2) {
    // Few tiles (2-D convs on small images): one block per item, tiles
    // fastest, both threads busy (1280 -> 1280 @8x8 has 3 tiles). Otherwise
    // a tile runs every block while its input rows stay in cache (conv3d).
    if (g.od * tiles >= 32) return {ncob, 1};
    return {1, tiles};
  }
  // Weights beyond L2: streamed once per band instead of once per tile
  // (512 -> 512 @64^2: 9.4 MB x 88 tiles = 830 MB per call, bound by the
  // memory once its bandwidth drops to ~50 GB/s). The band's input rows
  // (every channel) must stay in L2 for the whole chunk.
  const int64_t s = g.sh, vr = (g.ow + 15) / 16;
  auto footprint = [&](int64_t band) {
    int64_t rows = 0, bytes_per_row = 0;
    if (band <= vr) {
      rows = (kConv3dNv - 1) * s + g.kh;
      const int64_t cols = std::min(wp, band * 16 * g.sw + g.kw - 1);
      // Whole lines, no allowance for an unaligned row start: by this count
      // 512 -> 512 @64^2 runs bands of 2 tiles (491 KB), measured 57.8 ms
      // vs 64.3 with one tile per item.
      bytes_per_row = (cols * 4 + 63) / 64 * 64;
    } else {
      const int64_t m = (band + vr - 1) / vr;
      rows = std::min(g.ih, (m * kConv3dNv - 1) * s + g.kh);
      bytes_per_row = wp * 4;
    }
    return static_cast<size_t>(g.kd * rows * steps * bytes_per_row);
  };
  const size_t budget = std::max(kL2 / 4, kL2 - std::min(kL2, 2 * block + (size_t{128} << 10)));
  int64_t band = 1;
  for (int64_t b = 2; b <= std::min(vr, tiles); ++b)
    if (vr % b == 0 && footprint(b) <= budget) band = b;
  for (int64_t b = 2 * vr; b <= tiles && band == vr; b += vr)
    if (footprint(b) <= budget) band = b;  // whole row groups
  // Enough items for an even static split (<= 1/32 imbalance).
  const int64_t nb = (tiles + band - 1) / band;
  const int64_t chunks = std::clamp<int64_t>((64 + g.od * nb - 1) / (g.od * nb), 1, ncob);
  return {(ncob + chunks - 1) / chunks, band};
}

Conv3dSchedule Conv3dDirect::schedule(const ConvGeometry& g, Conv3dRows rows) const {
  const int64_t steps = bf16_ ? (g.cin + 1) / 2 : g.cin;
  return conv3d_schedule(g, tiles(g), rows.wp, steps,
                         sizeof(float) * static_cast<size_t>(taps_ * steps * kConv3dCb));
}

int64_t Conv3dDirect::tiles(const ConvGeometry& g) {
  return conv3d_tiles(g.oh) * ((g.ow + 15) / 16);
}

bool Conv3dDirect::run_parity_slabs(const float* x, const float* bias, float* y, int64_t n,
                                    const ConvGeometry& g, Conv3dRows rows,
                                    std::byte* scratch) const {
  // kParitySlab output planes at a time: their input planes are packed,
  // then their tiles run while the pack is still in cache. The whole-image
  // pack (32 -> 64 @64^3: 34 MB) went to memory and came back.
  // Measured (32 -> 64 @64^3 s2, min of 20, 7 rounds, noisy host): 4
  // planes 12.3-14.4 ms vs whole image 13.0-15.3; 2 planes 15.3-16.3, 8
  // 13.1-14.1, 16 14.3-14.9.
  constexpr int64_t kParitySlab = 4;
  const int64_t steps = g.cin, ncob = (g.cout + kConv3dCb - 1) / kConv3dCb;
  const Conv3dSchedule sc = schedule(g, rows);
  const int64_t span = (kParitySlab - 1) * g.sd + g.kd;  // input planes of a slab, at most
  // One chunk of blocks: a slab's items (chunk, plane, band) are then one
  // contiguous range. The slab buffer, its tail and zero rows fit the
  // whole-image scratch when span <= D.
  if (sc.chunk < ncob || g.od <= kParitySlab || span > g.id) return false;
  const int64_t ps = g.ih * steps * rows.wp;  // elements of one packed plane
  float* buf = reinterpret_cast<float*>(scratch);
  float* zero = buf + span * ps + 64;
  std::memset(buf + span * ps, 0,
              sizeof(float) * static_cast<size_t>(64 + zero_elems(steps, rows)));
  Conv3dDirectJob job{&g,       nullptr,   w_.data(), bias, nullptr, steps,
                      tiles(g), sc.chunk,  0,         0,    rows.wp, steps * rows.wp,
                      ps,       rows.halo, zero,      true, sc.band, ci_block_};
  const int64_t nb = (job.tiles + job.band - 1) / job.band;
  const int64_t parts = std::clamp<int64_t>(steps / 8, 1, 16);
  for (int64_t b = 0; b < n; ++b) {
    const float* xb = x + b * g.cin * g.in_plane();
    job.y = y + b * g.cout * g.p();
    for (int64_t od0 = 0; od0 < g.od; od0 += kParitySlab) {
      const int64_t od1 = std::min(g.od, od0 + kParitySlab);
      const int64_t lo = std::max<int64_t>(0, od0 * g.sd - g.pd);
      const int64_t hi = std::min(g.id, (od1 - 1) * g.sd - g.pd + g.kd);
      // Plane lo sits at buf: the pack and the tiles index planes absolutely.
      float* base = buf - lo * ps;
      parallel_for((hi - lo) * parts, [&](int64_t i0, int64_t i1) {
        for (int64_t i = i0; i < i1; ++i) {
          const int64_t d = lo + i / parts, p = i % parts;
          f32_pack_rows_parity_avx512(xb, g.cin, g.id, g.ih, g.iw, rows, d, d + 1,
                                      steps * p / parts, steps * (p + 1) / parts, base);
        }
      });
      job.x = base;
      parallel_for((od1 - od0) * nb, [&](int64_t i0, int64_t i1) {
        f32_conv3d_direct_avx512(job, od0 * nb + i0, od0 * nb + i1);
      });
    }
  }
  return true;
}

void Conv3dDirect::run(const float* x, const float* bias, float* y, int64_t n,
                       const ConvGeometry& g, std::byte* scratch) const {
  if (const int64_t r = lane_rows(g)) {
    const int64_t nvec = (g.oh + r - 1) / r, taps = g.kh * g.kw;
    const int64_t ncob = (g.cout + kConv3dCb - 1) / kConv3dCb;
    const int64_t steps = bf16_ ? (g.cin + 1) / 2 : g.cin;
    float* xp = reinterpret_cast<float*>(scratch);
    const int64_t tiles = conv3d_tiles(nvec);
    Conv3dDirectJob job{
        &g, xp, w_.data(), bias,    nullptr, steps, tiles,    tiles >= 32 ? ncob : 1, r, nvec, 16,
        0,  0,  0,         nullptr, false,   1,     ci_block_};
    for (int64_t b = 0; b < n; ++b) {
      const float* xb = x + b * g.cin * g.in_plane();
      parallel_for(taps * nvec, [&](int64_t i0, int64_t i1) {
        if (bf16_)
          bf16_pack_lane_rows_avx512bf16(xb, g, r, nvec, i0, i1, reinterpret_cast<uint32_t*>(xp));
        else
          f32_pack_lane_rows_avx512(xb, g, r, nvec, i0, i1, xp);
      });
      job.y = y + b * g.cout * g.p();
      parallel_for(conv3d_items(job, ncob), [&](int64_t i0, int64_t i1) {
        if (bf16_)
          bf16_conv3d_direct_avx512bf16(job, i0, i1);
        else
          f32_conv3d_direct_avx512(job, i0, i1);
      });
    }
    return;
  }
  const Conv3dRows rows = forward_rows(g);
  if (w_parity(g) && run_parity_slabs(x, bias, y, n, g, rows, scratch)) return;
  for (int64_t b = 0; b < n; ++b) {
    pack(x + b * g.cin * g.in_plane(), g, rows, scratch);
    run_packed(scratch, rows, bias, y + b * g.cout * g.p(), g);
  }
}

}  // namespace grasprt::kernels

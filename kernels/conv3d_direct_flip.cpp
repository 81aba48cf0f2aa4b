// The stride-1 input VJP of the direct kernel read from the forward's pack
// (see Conv3dDirect::run_flipped): no resident flipped copy of the weights.
#include <algorithm>
#include <cstring>

#include "engine/dtype.hpp"
#include "engine/threads.hpp"
#include "kernels/conv3d_direct.hpp"

namespace grasprt::kernels {
namespace {

// Target size of one thread's slab of re-packed weights: it stays in L2
// (1 MiB per core) next to the input rows the tiles read. On few-tile
// planes the weights outweigh the image and the re-pack is bound by its
// scattered reads (one 256-byte run per 8-channel block, tap and output
// block, each in a different page), so groups of blocks read longer runs.
constexpr size_t kFlipSlabBytes = size_t{256} << 10;
constexpr size_t kFewTileSlabBytes = size_t{3} << 20;
// Weights beyond half of L2 on planes of row tiles: one slab shared by the
// threads, re-packed by both, then run with the forward's band schedule
// (conv3d_schedule), so each block streams once per band, not once per tile
// (512 -> 512 @64^2: 1 block per 256 KiB slab read the 8.6 MB dy pack once
// per block, 64x per call). Bounded: a group of blocks at most this big.
constexpr size_t kSharedSlabBytes = size_t{4} << 20;
constexpr size_t kL2HalfBytes = size_t{512} << 10;

size_t align64(size_t b) {
  return (b + 63) / 64 * 64;
}
// The VJP always runs f32: output rows per vector of the lane-rows mode, or 0.
int64_t f32_lane_rows(const ConvGeometry& f) {
  const bool two_d = f.kd == 1 && f.id == 1 && f.od == 1;
  return two_d && f.ow <= 8 && f.kh * f.kw <= kMaxTaps ? 16 / f.ow : 0;
}
// Elements of the row repack (as Conv3dDirect::pack lays it out for f32):
// the image plus a 64-element tail, then the zero rows plus their tail.
int64_t image_elems(const ConvGeometry& f, Conv3dRows rows) {
  return f.cin * f.id * f.ih * rows.wp + 64;
}
int64_t zero_elems(const ConvGeometry& f, Conv3dRows rows) {
  return f.cin * rows.wp + 64;
}
size_t dy_pack_bytes(const ConvGeometry& f) {
  if (const int64_t r = f32_lane_rows(f)) {
    const int64_t nvec = (f.oh + r - 1) / r;
    return sizeof(float) * static_cast<size_t>(f.kh * f.kw * nvec * f.cin * 16);
  }
  const Conv3dRows rows = conv3d_rows(f);
  return sizeof(float) * static_cast<size_t>(image_elems(f, rows) + zero_elems(f, rows));
}
// Tiles per output plane and planes, as Conv3dDirect::run schedules them.
int64_t plane_tiles(const ConvGeometry& f) {
  if (const int64_t r = f32_lane_rows(f)) return conv3d_tiles((f.oh + r - 1) / r);
  return conv3d_tiles(f.oh) * ((f.ow + 15) / 16);
}
size_t slab_bytes(const ConvGeometry& f, int64_t blocks) {
  return align64(sizeof(float) *
                 static_cast<size_t>(blocks * f.kd * f.kh * f.kw * f.cin * kConv3dCb));
}

}  // namespace

bool Conv3dDirect::flip_shared(const ConvGeometry& f) const {
  return f32_lane_rows(f) == 0 && w_.size() > kL2HalfBytes;
}

int64_t Conv3dDirect::flip_group_blocks(const ConvGeometry& f) const {
  const int64_t ncob = (f.cout + kConv3dCb - 1) / kConv3dCb;
  const size_t block = sizeof(float) * static_cast<size_t>(taps_ * f.cin * kConv3dCb);
  if (flip_shared(f)) {  // equal groups of at most kSharedSlabBytes
    const int64_t most = std::max<int64_t>(1, static_cast<int64_t>(kSharedSlabBytes / block));
    const int64_t groups = (ncob + most - 1) / most;
    return (ncob + groups - 1) / groups;
  }
  // The forward runs one block per item on few-tile planes (2-D convs on
  // small images) and every block per tile otherwise; here as many blocks
  // as fit the slab.
  const bool few = f.od * plane_tiles(f) < 32;
  const size_t target = few ? kFewTileSlabBytes : kFlipSlabBytes;
  // Few tiles: keep >= 4 groups per thread, or the split is uneven.
  const int64_t cap = few ? std::max<int64_t>(1, ncob / (4 * std::max(num_threads(), 1))) : ncob;
  return std::clamp<int64_t>(static_cast<int64_t>(target / block), 1, cap);
}

void Conv3dDirect::repack_flipped(int64_t b0, int64_t b1, float* slab) const {
  // slab[b - b0][t'][co][c] = W[co][8b + c][taps - 1 - t'] (0 past Cin).
  const int64_t ncb = (cout_ + kConv3dCb - 1) / kConv3dCb;
  const int64_t steps = bf16_ ? (cin_ + 1) / 2 : cin_;
  // The slab uses the chunked layout of a pack with cout_ input steps.
  const int64_t fcb = conv3d_ci_block(kd_, cout_);
  const int64_t block_elems = taps_ * cout_ * kConv3dCb;
  // Blocks innermost: the group's source is one run of 8 x 8 weights per
  // (tap, cb, block), each in another page; the hardware prefetchers do not
  // follow that stride, so the runs kPrefetchAhead steps ahead are
  // requested now.
  constexpr int64_t kPrefetchAhead = 8;
  const int64_t run_bytes = (bf16_ ? 2 : 4) * kConv3dCb * kConv3dCb;
  auto src_at = [&](int64_t cb, int64_t ft, int64_t b) {  // element of (cb, tap ft, ci 8b)
    return conv3d_w_offset(cb, ft, bf16_ ? b * 4 : b * 8, taps_, steps, ci_block_);
  };
  for (int64_t t = 0; t < taps_; ++t) {
    const int64_t ft = taps_ - 1 - t;  // the forward's tap
    for (int64_t cb = 0; cb < ncb; ++cb) {
      if (const int64_t ahead = t * ncb + cb + kPrefetchAhead; ahead < taps_ * ncb) {
        const int64_t at = ahead / ncb, acb = ahead % ncb;
        for (int64_t b = b0; b < b1; ++b) {
          const char* p =
              reinterpret_cast<const char*>(w_.data()) + 4 * src_at(acb, taps_ - 1 - at, b);
          for (int64_t o = 0; o < run_bytes; o += 64) __builtin_prefetch(p + o, 0, 3);
        }
      }
      const int dst_rows = static_cast<int>(std::min<int64_t>(kConv3dCb, cout_ - cb * kConv3dCb));
      for (int64_t b = b0; b < b1; ++b) {
        const int src_rows = static_cast<int>(std::min<int64_t>(kConv3dCb, cin_ - b * kConv3dCb));
        float* dst = slab + (b - b0) * block_elems +
                     conv3d_w_offset(0, t, cb * kConv3dCb, taps_, cout_, fcb);
        if (!bf16_) {
          const float* src = reinterpret_cast<const float*>(w_.data()) + src_at(cb, ft, b);
          f32_transpose_8x8_avx512(src, src_rows, dst, dst_rows);
          continue;
        }
        // bf16 pairs [cb][chunk][tap][ci / 2][co % 8][ci & 1], widened.
        const auto* src = reinterpret_cast<const uint16_t*>(w_.data());
        for (int j = 0; j < dst_rows; ++j)
          for (int c = 0; c < kConv3dCb; ++c) {
            const int64_t ci = b * kConv3dCb + c;
            const int64_t at = conv3d_w_offset(cb, ft, ci / 2, taps_, steps, ci_block_) + j;
            dst[j * kConv3dCb + c] = c < src_rows ? bf16_to_f32(src[2 * at + (ci & 1)]) : 0.0f;
          }
      }
    }
  }
}

size_t Conv3dDirect::flipped_scratch_bytes(const ConvGeometry& f) const {
  if (f32_lane_rows(f) && !bf16_) return align64(dy_pack_bytes(f));  // read in place
  const size_t slabs = flip_shared(f) ? 1 : static_cast<size_t>(std::max(num_threads(), 1));
  return align64(dy_pack_bytes(f)) + slabs * slab_bytes(f, flip_group_blocks(f));
}

void Conv3dDirect::run_flipped(const float* dy, float* dx, int64_t n, const ConvGeometry& f,
                               std::byte* scratch) const {
  const int64_t ncob = (f.cout + kConv3dCb - 1) / kConv3dCb;
  const int64_t blocks = flip_group_blocks(f);
  const int64_t groups = (ncob + blocks - 1) / blocks;
  const int64_t per_group = f.od * plane_tiles(f);
  const int64_t out_plane = f.oh * f.ow;
  const int threads = std::max(num_threads(), 1);
  const size_t slab = slab_bytes(f, blocks);
  std::byte* slabs = scratch + align64(dy_pack_bytes(f));
  float* xp = reinterpret_cast<float*>(scratch);
  const int64_t r = f32_lane_rows(f);
  const int64_t nvec = r ? (f.oh + r - 1) / r : 0;
  const Conv3dRows rows = conv3d_rows(f);
  Conv3dDirectJob job{};
  job.g = &f;
  job.x = xp;
  job.cin_steps = f.cin;
  job.tiles = plane_tiles(f);
  job.band = 1;
  job.ci_block = conv3d_ci_block(f.kd, f.cin);
  if (r) {
    job.lane_rows = r;
    job.nvec = nvec;
    job.ci_stride = 16;
  } else {
    job.ci_stride = rows.wp;
    job.row_stride = f.cin * rows.wp;
    job.plane_stride = f.ih * f.cin * rows.wp;
    job.halo = rows.halo;
    job.zero_rows = xp + image_elems(f, rows);
  }
  for (int64_t b = 0; b < n; ++b) {
    const float* dyb = dy + b * f.cin * f.in_plane();
    if (r) {
      parallel_for(f.kh * f.kw * nvec, [&](int64_t i0, int64_t i1) {
        f32_pack_lane_rows_avx512(dyb, f, r, nvec, i0, i1, xp);
      });
      if (!bf16_) {
        // An f32 pack is read in place (its scalar broadcasts take any
        // stride): the per-call slab re-pack read the 59 MB of 1280 -> 1280
        // in 2 KB runs, 38 % of that VJP's samples (session 7).
        const Conv2dLaneRowsFlipJob fj{&f,
                                       xp,
                                       reinterpret_cast<const float*>(w_.data()),
                                       dx + b * f.cout * f.p(),
                                       r,
                                       nvec,
                                       job.tiles,
                                       ci_block_};
        parallel_for(ncob * job.tiles,
                     [&](int64_t i0, int64_t i1) { f32_conv2d_lane_rows_flip_avx512(fj, i0, i1); });
        continue;
      }
    } else {
      for_pack_items(f.id, f.cin, [&](int64_t d0, int64_t d1, int64_t c0, int64_t c1) {
        f32_pack_rows(dyb, f.cin, f.id, f.ih, f.iw, rows, d0, d1, c0, c1, xp);
      });
      const int64_t image = image_elems(f, rows) - 64;
      std::memset(xp + image, 0, sizeof(float) * static_cast<size_t>(64 + zero_elems(f, rows)));
    }
    float* dxb = dx + b * f.cout * f.p();
    // The group of blocks [b0, b1) as a conv of its own: its channels (gs),
    // its flipped slab w, its dx planes.
    auto group_job = [&](int64_t b0, int64_t b1, const float* w, ConvGeometry& gs) {
      gs = f;
      gs.cout = std::min(f.cout, b1 * kConv3dCb) - b0 * kConv3dCb;
      Conv3dDirectJob js = job;
      js.g = &gs;
      js.w = w;
      js.y = dxb + b0 * kConv3dCb * f.od * out_plane;
      return js;
    };
    if (flip_shared(f)) {
      float* slab_f = reinterpret_cast<float*>(slabs);
      const int64_t block_elems = taps_ * f.cin * kConv3dCb;
      for (int64_t grp = 0; grp < groups; ++grp) {
        const int64_t b0 = grp * blocks, b1 = std::min(ncob, b0 + blocks);
        parallel_for(b1 - b0, [&](int64_t k0, int64_t k1) {
          repack_flipped(b0 + k0, b0 + k1, slab_f + k0 * block_elems);
        });
        ConvGeometry gs;
        Conv3dDirectJob js = group_job(b0, b1, slab_f, gs);
        const Conv3dSchedule sc = conv3d_schedule(gs, job.tiles, rows.wp, f.cin,
                                                  sizeof(float) * static_cast<size_t>(block_elems));
        js.cob_chunk = sc.chunk;
        js.band = sc.band;
        // Claimed items as in run_packed: a core slowed from outside does
        // not hold the call at the join (docs/kernels-conv2d.md, session 8).
        parallel_for_claimed(conv3d_items(js, b1 - b0),
                             [&](int64_t i0, int64_t i1) { f32_conv3d_direct_avx512(js, i0, i1); });
      }
      continue;
    }
    const int64_t items = groups * per_group;
    parallel_for(threads, [&](int64_t c0, int64_t c1) {
      for (int64_t c = c0; c < c1; ++c) {
        const Range rg = static_chunk(items, static_cast<int>(c), threads);
        float* mine = reinterpret_cast<float*>(slabs + static_cast<size_t>(c) * slab);
        for (int64_t i = rg.begin; i < rg.end;) {
          const int64_t grp = i / per_group;
          const int64_t end = std::min(rg.end, (grp + 1) * per_group);
          const int64_t b0 = grp * blocks, b1 = std::min(ncob, b0 + blocks);
          repack_flipped(b0, b1, mine);
          ConvGeometry gs;
          Conv3dDirectJob js = group_job(b0, b1, mine, gs);
          js.cob_chunk = b1 - b0;
          f32_conv3d_direct_avx512(js, i - grp * per_group, end - grp * per_group);
          i = end;
        }
      }
    });
  }
}

}  // namespace grasprt::kernels

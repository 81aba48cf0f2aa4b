// Direct 3-D convolution (internal to kernels/conv.cpp): no im2col matrix.
//
// Layout: NCDHW in and out (the op interface). Each image is first repacked
// to [D][H][Cin][Wp] rows with a zero halo along W (memory-bound, ~2-4 % of
// the conv at the U-Net shapes): the input-channel loop then walks
// consecutive rows instead of jumping a whole plane (a new page per load),
// and no load needs a mask; measured 10-20 % faster each at 32^3 and 64^3.
// Output pixels run along W in the 16 zmm lanes and a block of kCb output
// channels sits in registers: a tile is one 16-pixel column of kNv
// consecutive output rows (so its input rows, kD x (kNv + kH - 1) per
// channel, stay in L1) x kCb output channels = 24 accumulators. For every tap
// (a, b, c) the tile's input rows are loaded once per input channel (rows
// outside H read a block of zero rows; taps outside D are skipped) and
// multiplied by broadcast weights. Stride 2 loads 32 input floats per vector
// and keeps the even lanes. Stores are masked at the end of each output row.
//
// Weights are packed once at create() as [Cout/kCb][Cin/64][taps][64][kCb]
// (conv3d_w_offset, conv3d_ci_block; the last block zero-padded). bf16: weights and activations
// rounded to bf16, channel pairs interleaved in the repack ([D][H][Cin/2][Wp][2]) and multiplied
// with vdpbf16ps: one instruction per pair of input channels.
//
// Threads: a static split of the (image, output plane, tile) items, whose
// tails a thread that is done first takes over (parallel_for_claimed); each
// output element is summed by one thread in a fixed order (bias, then taps in
// (a, b, c) order, input channels inside), so results are bit-identical for
// every thread count and timing.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "engine/aligned_buffer.hpp"
#include "engine/status.hpp"
#include "engine/threads.hpp"
#include "kernels/conv_geometry.hpp"

namespace grasprt::kernels {

// Register tile (see above). kCb output channels x kNv pixel vectors.
inline constexpr int kConv3dCb = 8;
inline constexpr int kConv3dNv = 3;

// What the ISA files run: items [i0, i1) of the (cob chunk, plane, tile) split.
struct Conv3dDirectJob {
  const ConvGeometry* g;
  const void* x;      // f32 [N][Cin][D][H][W], or bf16 pairs [N][ceil(Cin/2)][D][H][W][2]
  const void* w;      // packed weights [Cout/kCb][taps][cin_steps][kCb] (f32 or bf16 pairs)
  const float* bias;  // [Cout] or nullptr
  float* y;           // [N][Cout][OD][OH][OW]
  int64_t cin_steps;  // Cin (f32) or ceil(Cin/2) (bf16)
  int64_t tiles;      // tiles per output plane (see conv3d_tiles)
  // Output-channel blocks per work item: items are (chunk, plane, tile) with
  // the tile fastest, so a chunk's weights stay in cache across the tiles
  // (2-D convs on small images, where the weights outweigh the image).
  int64_t cob_chunk;
  // Lane-rows mode (2-D outputs at most 8 wide, f32): x is the lane-rows
  // pack [taps][nvec][Cin][16] (see f32_pack_lane_rows_avx512), each vector
  // holding lane_rows whole output rows; 0 otherwise.
  int64_t lane_rows, nvec;
  // The repacked image: element strides between input channels, rows (h)
  // and planes (d) of [D][H][Cin][Wp], the left halo, and a block of zero
  // rows ([Cin][Wp]) that stands in for rows outside H.
  int64_t ci_stride, row_stride, plane_stride, halo;
  const void* zero_rows;
  // Stride-2 rows split by column parity ([even cols][odd cols], each
  // ci_stride / 2 long; see f32_pack_rows_parity_avx512): one load per vector
  // instead of two loads and a permute.
  bool w_parity;
  // Tiles per band: an item runs its chunk's blocks one at a time over a
  // band of consecutive tiles (row-major within the plane), so each block's
  // weights stream in once per band (see Conv3dDirect::band). 1: one tile
  // per item, all its blocks.
  int64_t band;
  // Input-channel steps per weight chunk (see conv3d_w_offset): a tile runs
  // every tap over one chunk, then the next, so the chunk's input rows stay
  // in L1 (2-D: 5 rows x 64 channels x 2 lines = 40 KB, vs 320 KB for all
  // 512 channels, which came from L2 at every load).
  int64_t ci_block;
};
// Element offset of packed weight (block cob, tap, input step) in the pack
// [Cout/kCb][Cin/cb][taps][cb][kCb] (the last chunk holds the remaining
// steps): each chunk of a block is one contiguous run.
inline int64_t conv3d_w_offset(int64_t cob, int64_t tap, int64_t step, int64_t taps, int64_t steps,
                               int64_t cb) {
  const int64_t c0 = step / cb * cb, len = steps - c0 < cb ? steps - c0 : cb;
  return (cob * taps * steps + c0 * taps + tap * len + step - c0) * kConv3dCb;
}
// Input steps per weight chunk for a kernel of depth kd (f32 channels or bf16
// pairs): 64 for 2-D convs of at most 512 steps; all of them (one chunk) for
// wider ones and for 3-D ones, whose tiles read kD x 5 rows per channel and
// whose Cin is 32-64.
int64_t conv3d_ci_block(int64_t kd, int64_t steps);
// Work items of job j: (output-channel chunk, output plane, band of tiles).
inline int64_t conv3d_items(const Conv3dDirectJob& j, int64_t ncob) {
  return (ncob + j.cob_chunk - 1) / j.cob_chunk * j.g->od * ((j.tiles + j.band - 1) / j.band);
}
// Row layout of the repack for geometry g: Wp = halo + W + right halo, so
// that every lane an output pixel uses is inside its padded row (zeros in
// the halo) and loads need no masks.
struct Conv3dRows {
  int64_t halo, wp;
};
Conv3dRows conv3d_rows(const ConvGeometry& g);
// How run_packed splits a plane's tiles over items (see Conv3dDirectJob):
// output-channel blocks per chunk and tiles per band.
struct Conv3dSchedule {
  int64_t chunk, band;
};
// For geometry g with `tiles` tiles per plane, input rows wp elements wide,
// `steps` input-channel steps and `block` bytes of packed weights per
// output-channel block. Weights that fit half of L2 keep one tile per item
// (many-tile planes) or one block per item over all tiles (few tiles);
// larger ones run bands whose input rows fit L2 next to two weight blocks.
Conv3dSchedule conv3d_schedule(const ConvGeometry& g, int64_t tiles, int64_t wp, int64_t steps,
                               size_t block);
// Largest kernel volume the direct kernel takes (7 per axis).
inline constexpr int kMaxTaps = 343;

// Row groups per output plane: 3 rows each, except that a 3 + 1 remainder
// runs as 2 + 2 (a plane has groups x vector columns tiles).
inline int64_t conv3d_tiles(int64_t rows) {
  return (rows + kConv3dNv - 1) / kConv3dNv;
}
void f32_conv3d_direct_avx512(const Conv3dDirectJob& job, int64_t i0, int64_t i1);
// Lane-rows pack of one image x [Cin][H][W] for a 2-D geometry g (OW <= 8,
// stride 1 or 2): dst[(t * nvec + q)][ci][l] = x[ci] at output pixel
// (q * r + l / OW, l % OW) shifted by tap t = (b, c), zero outside the image
// and for lanes past r * OW or past the last row. Items [i0, i1) of t * nvec + q.
void f32_pack_lane_rows_avx512(const float* x, const ConvGeometry& g, int64_t r, int64_t nvec,
                               int64_t i0, int64_t i1, float* dst);
// The same in bf16 pairs of channels 2c, 2c+1 (zero past Cin, round to
// nearest even): dst[(t * nvec + q)][c][l] as in bf16_pack_rows_avx512bf16.
void bf16_pack_lane_rows_avx512bf16(const float* x, const ConvGeometry& g, int64_t r, int64_t nvec,
                                    int64_t i0, int64_t i1, uint32_t* dst);
void bf16_conv3d_direct_avx512bf16(const Conv3dDirectJob& job, int64_t i0, int64_t i1);
// Repacks an image [Cin][D][H][W] into [D][H][Cin][Wp] rows (zero halo, see
// Conv3dRows) for input planes [d0, d1): f32, or bf16 pairs of channels 2c,
// 2c+1 (zero past Cin) as [D][H][ceil(Cin/2)][Wp] (round to nearest even).
// Channels (f32) or channel pairs (bf16) [c0, c1) only.
void f32_pack_rows(const float* src, int64_t cin, int64_t d, int64_t h, int64_t w, Conv3dRows rows,
                   int64_t d0, int64_t d1, int64_t c0, int64_t c1, float* dst);
// Runs fn(d0, d1, c0, c1) in parallel over a split of `planes` input planes x
// `steps` channel steps that covers each (plane, step) once (2-D images,
// a single plane, are split by channel).
template <class Fn>
void for_pack_items(int64_t planes, int64_t steps, const Fn& fn) {
  // 2-D images are one plane: split their channels, or one thread packs it
  // all (256 -> 256 @128^2: 16.8 MB) while the other waits.
  if (planes >= 2 * num_threads()) {
    parallel_for(planes, [&](int64_t d0, int64_t d1) { fn(d0, d1, int64_t{0}, steps); });
    return;
  }
  const int64_t parts = std::clamp<int64_t>(steps / 8, 1, 16);
  parallel_for(planes * parts, [&](int64_t i0, int64_t i1) {
    for (int64_t i = i0; i < i1; ++i) {
      const int64_t d = i / parts, p = i % parts;
      fn(d, d + 1, steps * p / parts, steps * (p + 1) / parts);
    }
  });
}
// Stride-2 forward variant of f32_pack_rows: each padded row (rows.wp even)
// is stored as its even columns then its odd columns, rows.wp / 2 each, so
// the pixels a stride-2 output vector reads for one tap are contiguous.
void f32_pack_rows_parity_avx512(const float* src, int64_t cin, int64_t d, int64_t h, int64_t w,
                                 Conv3dRows rows, int64_t d0, int64_t d1, int64_t c0, int64_t c1,
                                 float* dst);
// dst[c][r] = src[r][c] for an 8 x 8 tile of floats (rows of 8, contiguous):
// rows r >= src_rows read as 0, only the first dst_rows rows of dst are
// written. AVX-512.
void f32_transpose_8x8_avx512(const float* src, int src_rows, float* dst, int dst_rows);
void bf16_pack_rows_avx512bf16(const float* src, int64_t cin, int64_t d, int64_t h, int64_t w,
                               Conv3dRows rows, int64_t d0, int64_t d1, int64_t c0, int64_t c1,
                               uint32_t* dst);

class Conv3dDirect {
 public:
  // True when the direct kernel handles this conv (AVX-512, stride 1 or 2,
  // every kernel extent <= 7 and padding < kernel extent).
  static bool supports(int64_t kd, int64_t kh, int64_t kw, int stride, int padding);
  // w: [Cout, Cin, kD, kH, kW] f32 (already bf16-rounded when bf16).
  static Result<Conv3dDirect> create(const float* w, int64_t cout, int64_t cin, int64_t kd,
                                     int64_t kh, int64_t kw, bool bf16);
  bool bf16() const { return bf16_; }
  size_t weight_bytes() const { return w_.size(); }  // the resident pack
  // Scratch for one call on geometry g (the repacked image).
  size_t scratch_bytes(const ConvGeometry& g) const;
  // y = conv(x) + bias for n images; scratch of scratch_bytes(g).
  void run(const float* x, const float* bias, float* y, int64_t n, const ConvGeometry& g,
           std::byte* scratch) const;
  // The same in two steps for one image, so several convs over the same
  // input (the VJP's phases) repack it once, with a row layout wide enough
  // for all of them: pack() writes scratch_bytes(g, rows) bytes at dst.
  size_t scratch_bytes(const ConvGeometry& g, Conv3dRows rows) const;
  void pack(const float* xb, const ConvGeometry& g, Conv3dRows rows, std::byte* dst) const;
  void run_packed(const std::byte* xp, Conv3dRows rows, const float* bias, float* yb,
                  const ConvGeometry& g) const;

  // Input VJP of a stride-1 conv whose forward weights this object packs,
  // with no second resident copy of them (kernels/conv3d_direct_flip.cpp):
  // dx = conv(dy, W', padding k-1-p), W'[ci][co][a][b][c] =
  // W[co][ci][kD-1-a][kH-1-b][kW-1-c], always f32 (a bf16 pack is widened).
  // `f` is the VJP's geometry (cin = the forward's Cout, cout = its Cin).
  // Each thread re-packs W' for the group of 8-channel dx blocks it is
  // working on (taps x Cout x 8 floats per block, see flip_group_blocks)
  // into its own slab of scratch and runs this kernel on it; every dx
  // element keeps one owner and the same summation order, so dx is
  // bit-identical to running the kernel on a resident flipped pack.
  size_t flipped_scratch_bytes(const ConvGeometry& f) const;
  void run_flipped(const float* dy, float* dx, int64_t n, const ConvGeometry& f,
                   std::byte* scratch) const;

 private:
  static int64_t tiles(const ConvGeometry& g);
  Conv3dSchedule schedule(const ConvGeometry& g, Conv3dRows rows) const;
  // Output rows per vector in lane-rows mode, or 0 (see Conv3dDirectJob).
  int64_t lane_rows(const ConvGeometry& g) const;
  // The forward's row layout: f32 3-D convs of stride 2 split rows by
  // column parity (wp rounded up to even), else conv3d_rows(g). pack() and
  // run_packed() follow w_parity(g) too (the VJP's phases are stride 1).
  bool w_parity(const ConvGeometry& g) const;
  Conv3dRows forward_rows(const ConvGeometry& g) const;
  // The w_parity forward in slabs of output planes, each packing only the
  // input planes it reads (false: not taken, run() packs the whole image).
  bool run_parity_slabs(const float* x, const float* bias, float* y, int64_t n,
                        const ConvGeometry& g, Conv3dRows rows, std::byte* scratch) const;
  // dx blocks per re-packed group in run_flipped (1 on few-tile planes).
  int64_t flip_group_blocks(const ConvGeometry& f) const;
  // run_flipped re-packs into one slab shared by the threads (large weights
  // on row-tile planes) instead of one per thread.
  bool flip_shared(const ConvGeometry& f) const;
  void repack_flipped(int64_t b0, int64_t b1, float* slab) const;
  AlignedBuffer w_;
  int64_t cout_ = 0, cin_ = 0, kd_ = 1, taps_ = 0, ci_block_ = 0;
  bool bf16_ = false;
};

// The stride-1 lane-rows VJP read from the forward's f32 pack in place
// (Conv3dDirect::run_flipped; no flipped slab): items i = b * tiles + tile
// of 8-channel dx blocks b and the plane's row tiles (conv3d_tiles(nvec)).
struct Conv2dLaneRowsFlipJob {
  const ConvGeometry* f;  // the VJP's geometry: cin = the forward's Cout, cout = its Cin
  const float* xp;        // dy lane-rows pack [taps][nvec][f.cin][16]
  const float* w;         // the forward's f32 pack [f.cin / kCb][chunks][taps][...][kCb]
  float* dx;              // [f.cout][oh][ow] of one image
  int64_t lane_rows, nvec, tiles;
  int64_t w_ci_block;  // input steps per chunk of the forward's pack
};
void f32_conv2d_lane_rows_flip_avx512(const Conv2dLaneRowsFlipJob& j, int64_t i0, int64_t i1);

}  // namespace grasprt::kernels

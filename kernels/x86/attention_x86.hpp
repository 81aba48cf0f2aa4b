// ISA entry points of the tiled attention kernels (kernels/attention.hpp).
// Keys are processed in blocks of kBlockKeys = 4 SIMD vectors; K (and, for
// the VJP, V) of one (batch, head) is packed block-major: element (key j,
// channel c) at ((j / BK) * d + c) * BK + j % BK, zero-padded to a whole block.
#pragma once

#include <cstdint>

namespace grasprt::kernels::x86 {

// Forward: key sequences up to this length take the exact two-pass
// softmax over whole rows (4 x Lk scores in L1); longer ones the online
// softmax. attn_fwd_tiles can then also export the head-averaged map.
// attn_fwd_tiles runs the 4-row tiles from i_begin (a multiple of 4) up to
// i_end of one (batch, head); attn_pack multiplies the packed values by mul.
constexpr int64_t attn_whole_row_keys = 1024;

// Saved per-head probabilities (kernels/attention.hpp): per (batch, head),
// blocks of 64 keys, element (i, j) at ((j / 64) * Lq + i) * 64 + j % 64, so
// the VJP's key-block-outer loop reads them contiguously.
constexpr int64_t attn_saved_block = 64;
inline int64_t attn_saved_at(int64_t lq, int64_t i, int64_t j) {
  return ((j / attn_saved_block) * lq + i) * attn_saved_block + j % attn_saved_block;
}
inline int64_t attn_saved_head_floats(int64_t lq, int64_t lk) {
  return (lk + attn_saved_block - 1) / attn_saved_block * lq * attn_saved_block;
}

// Head dims up to this (the small diffusion config: 8 / 12 / 16) make the
// VJP accumulate dK and dV transposed, keys in the SIMD lanes (packed like
// K, d x BK per key block): a row of 8-16 channels would fill half a vector
// with only 4 dependency chains. dkv_t (attn_bwd_head's last argument, per
// call) then holds attn_bwd_small_floats(lk, dk, dv) floats; nullptr
// otherwise. Head dims <= 8 (half a vector) also keep there the K rows
// padded to 8 channels, for a dQ with two keys per vector.
constexpr int64_t attn_small_head_dim = 16;
inline bool attn_small_head(int64_t dk, int64_t dv) {
  return dk <= attn_small_head_dim && dv <= attn_small_head_dim;
}
inline int64_t attn_bwd_small_floats(int64_t lk, int64_t dk, int64_t dv) {
  return attn_small_head(dk, dv) ? (lk + 63) / 64 * 64 * (dk + dv + 8) : 0;
}

// The VJP handles a head's queries in chunks of at most this many rows;
// rows_buf (per call) holds a chunk's scaled q and dO rows (and, for small
// head dims, the chunk's private dQ rows: written to dq once at the end, as
// heads of 8-16 channels on different threads share dq's cache lines):
// attn_bwd_rows_floats(rows, dk, dv) floats for a call over `rows` queries.
constexpr int64_t attn_bwd_chunk_rows = 2048;
inline int64_t attn_bwd_rows_floats(int64_t rows, int64_t dk, int64_t dv) {
  const int64_t r = rows < attn_bwd_chunk_rows ? rows : attn_bwd_chunk_rows;
  return (r + 3) / 4 * 4 * (dk + dv + (attn_small_head(dk, dv) ? dk : 0));
}

// Head dims up to attn_pair_dim() (half a vector: 8 on AVX-512, 4 on AVX2)
// put two keys' rows in one vector for P V (forward) and dS K (VJP's dQ):
// attn_pack_pairs writes a head's rows with attn_pair_dim() channels each
// (zero past d), zero rows up to a whole key block; at most 8 floats a key.
constexpr int64_t attn_pair_dim_max = 8;
// Head dims of whole vectors plus half a vector (40 = 2.5 vectors on
// AVX-512: the SD U-Net's 320-channel, 8-head level) run the forward's P V
// for their last pair_d channels the same way (V's channels [dv - pair_d,
// dv) packed by attn_pack_pairs): the half-empty last vector computed all
// 16 lanes per key, ~1/6 of the P V FMAs at d 40 wasted.
inline bool attn_pair_tail(int64_t dv, int64_t pair_d) {
  return dv > 2 * pair_d && dv % (2 * pair_d) == pair_d;
}

// Whole-row forward: V of one (batch, head), channels [0, d), packed in
// panels of attn_block_keys() channels (the widths accumulate_rows passes
// over): channels [c0, c0 + w) of all len rows contiguous at dst + c0 * len,
// row j at + j * w. Read from the strided V rows, each pass's loads touched
// a new cache line per key (perf annotate, 256x77 d 80: the last 16-channel
// pass's V load was ~23 % of accumulate_rows).

struct AttnDims {
  int64_t b, h, lq, lk, dk, dv;
  float scale;
  bool causal;
};

#define GRASPRT_ATTN_DECLS                                                                       \
  int64_t attn_block_keys();                                                                     \
  void attn_pack(const float* src, int64_t ld, int64_t len, int64_t d, float* dst, float mul);   \
  int64_t attn_pair_dim();                                                                       \
  void attn_pack_pairs(const float* src, int64_t ld, int64_t len, int64_t d, float* dst);        \
  void attn_pack_panels(const float* src, int64_t ld, int64_t len, int64_t d, float* dst);       \
  void attn_fwd_tiles(const AttnDims& a, const float* q, const float* kt, const float* v,        \
                      int64_t b, int64_t h, int64_t i_begin, int64_t i_end, float* out,          \
                      float* lse, float* probs, float* head_probs, const float* vc,              \
                      const float* vpan);                                                        \
  void attn_probs_tile(const AttnDims& a, const float* q, const float* kt, const float* lse,     \
                       int64_t b, int64_t h, int64_t i0, float* probs);                          \
  void attn_bwd_head(const AttnDims& a, const float* q, const float* k, const float* v,          \
                     const float* out, const float* lse, const float* dout, const float* dlse,   \
                     const float* dprobs, int64_t b, int64_t h, float* kt, float* vt, float* dq, \
                     float* dk, float* dv, int64_t i_begin, int64_t i_end, float* dk_part,       \
                     float* dv_part, float* rows_buf, const float* head_probs, float* dkv_t);
namespace avx512 {
GRASPRT_ATTN_DECLS
}
namespace avx2 {
GRASPRT_ATTN_DECLS
}
#undef GRASPRT_ATTN_DECLS

}  // namespace grasprt::kernels::x86

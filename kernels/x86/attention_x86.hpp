// ISA entry points of the tiled attention kernels (kernels/attention.hpp).
// Keys are processed in blocks of kBlockKeys = 4 SIMD vectors; K (and, for
// the VJP, V) of one (batch, head) is packed block-major: element (key j,
// channel c) at ((j / BK) * d + c) * BK + j % BK, zero-padded to a whole block.
#pragma once

#include <cstdint>

namespace grasprt::kernels::x86 {

struct AttnDims {
  int64_t b, h, lq, lk, dk, dv;
  float scale;
  bool causal;
};

#define GRASPRT_ATTN_DECLS                                                                       \
  int64_t attn_block_keys();                                                                     \
  void attn_pack(const float* src, int64_t ld, int64_t len, int64_t d, float* dst);              \
  void attn_fwd_tile(const AttnDims& a, const float* q, const float* kt, const float* v,         \
                     int64_t b, int64_t h, int64_t i0, float* out, float* lse);                  \
  void attn_probs_tile(const AttnDims& a, const float* q, const float* kt, const float* lse,     \
                       int64_t b, int64_t h, int64_t i0, float* probs);                          \
  void attn_bwd_head(const AttnDims& a, const float* q, const float* k, const float* v,          \
                     const float* out, const float* lse, const float* dout, const float* dlse,   \
                     const float* dprobs, int64_t b, int64_t h, float* kt, float* vt, float* dq, \
                     float* dk, float* dv);
namespace avx512 {
GRASPRT_ATTN_DECLS
}
namespace avx2 {
GRASPRT_ATTN_DECLS
}
#undef GRASPRT_ATTN_DECLS

}  // namespace grasprt::kernels::x86

// Multi-head scaled dot-product attention (self or cross, optional causal
// mask), forward and VJP w.r.t. q, k and v, with export of the attention
// probabilities averaged over heads (the maps the guidance loss reads).
//
// Layout (transformer tokens, row-major, heads interleaved in channels the
// way diffusers' head_to_batch_dim splits them: head h owns channels
// [h*d, (h+1)*d)):
//   q: (B, Lq, H*dk)   k: (B, Lk, H*dk)   v: (B, Lk, H*dv)   out: (B, Lq, H*dv)
//   lse: (B, H, Lq)    log-sum-exp of each query's scaled scores (the VJP's
//                      only saved statistic)
//   probs: (B, Lq, Lk) mean over heads of softmax(scale q k^T) (optional)
// scale = 1/sqrt(dk) unless set; causal masks key j > query i (top-left
// aligned, as torch's is_causal).
//
// Paths: the reference materialises every probability row in f64
// accumulation; the fast path is tiled with an online softmax (4 query rows
// x 4 SIMD vectors of keys per tile, keys packed once per head) so its extra
// memory is O(L * d), never L x L; the exported map, when asked for, is
// recomputed tile by tile from lse in a second pass (O(Lq * Lk) is then the
// export itself). dk, dv <= 1024 on the fast path.
// VJP: the cotangents of out, lse and probs may each be undefined (zero);
// the FlashAttention-2 recurrence with D_i = <dO_i, O_i> - dlse_i +
// (1/H) sum_j P_ij dA_ij. Fast-path parallelism: forward over (batch, head,
// query tile), VJP over (batch, head), or over query tiles of each head
// with private dK/dV partials when there are fewer heads than threads; all
// deterministic for a given thread count.
// Scratch: pass a ScratchArena of at least attention_scratch_bytes(...) to
// run without allocating; with nullptr the op allocates what it needs.
#pragma once

#include <cstddef>

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "engine/workspace.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

struct AttentionParams {
  int64_t heads = 1;
  double scale = 0;  // 0: 1/sqrt(dk)
  bool causal = false;
};

size_t attention_scratch_bytes(const Shape& q, const Shape& k, const Shape& v,
                               const AttentionParams& p, bool backward);

// lse and probs may be nullptr (not produced).
// head_probs (optional, nullptr: not produced): the per-head probabilities
// softmax(scale q k^T), saved for attention_vjp so that it reads P instead
// of recomputing S = q k^T (4 GEMM-like passes instead of 5). Shape
// attention_saved_probs_shape(): (B, H, ceil(Lk / 64), Lq, 64), i.e. per
// head blocks of 64 keys, P[i][j] at [j / 64][i][j % 64], padding keys 0
// (the VJP walks key blocks outermost and reads each block contiguously).
// Costs about B*H*Lq*Lk floats, so callers save it only for short key
// sequences; the fast path supports it for Lk <= kAttentionSavedProbsMaxKeys
// (kUnsupported above; the reference path for any Lk).
constexpr int64_t kAttentionSavedProbsMaxKeys = 1024;
Shape attention_saved_probs_shape(const Shape& q, const Shape& k, const AttentionParams& p);
Status attention(const Tensor& q, const Tensor& k, const Tensor& v, const AttentionParams& p,
                 Tensor& out, Tensor* lse, Tensor* probs, KernelPath path = KernelPath::kBest,
                 ScratchArena* scratch = nullptr, Tensor* head_probs = nullptr);

struct AttentionGrads {
  Tensor* dq = nullptr;  // any may be nullptr (not needed)
  Tensor* dk = nullptr;
  Tensor* dv = nullptr;
};
// out and lse are the forward's outputs. dout, dlse, dprobs: cotangents of
// out, lse and probs (undefined Tensor() for zero). head_probs: the
// forward's saved per-head probabilities (undefined: recomputed from q, k,
// lse); the gradients agree either way to f32 rounding.
Status attention_vjp(const Tensor& q, const Tensor& k, const Tensor& v, const Tensor& out,
                     const Tensor& lse, const AttentionParams& p, const Tensor& dout,
                     const Tensor& dlse, const Tensor& dprobs, const AttentionGrads& grads,
                     KernelPath path = KernelPath::kBest, ScratchArena* scratch = nullptr,
                     const Tensor& head_probs = Tensor());

}  // namespace grasprt::kernels

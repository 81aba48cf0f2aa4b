#include "kernels/attention.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "engine/aligned_buffer.hpp"
#include "engine/threads.hpp"
#include "kernels/op_checks.hpp"
#include "kernels/x86/attention_x86.hpp"

namespace grasprt::kernels {
namespace {

struct Dims {
  int64_t b, h, lq, lk, dk, dv;
  double scale;
  bool causal;
};

Result<Dims> dims_of(const Tensor& q, const Tensor& k, const Tensor& v, const AttentionParams& p) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", "q", q));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", "k", k));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", "v", v));
  if (q.rank() != 3 || k.rank() != 3 || v.rank() != 3)
    return make_error(ErrorCode::kShapeMismatch,
                      "attention: q, k, v must be (B, L, H*d), got " + q.shape().to_string() +
                          ", " + k.shape().to_string() + ", " + v.shape().to_string());
  if (k.dtype() != q.dtype() || v.dtype() != q.dtype())
    return make_error(ErrorCode::kInvalidArgument, "attention: q, k, v must share one dtype");
  if (p.heads <= 0) return make_error(ErrorCode::kInvalidArgument, "attention: heads must be > 0");
  if (k.dim(0) != q.dim(0) || v.dim(0) != q.dim(0) || v.dim(1) != k.dim(1))
    return make_error(ErrorCode::kShapeMismatch,
                      "attention: batch or key length disagree: q " + q.shape().to_string() +
                          ", k " + k.shape().to_string() + ", v " + v.shape().to_string());
  if (q.dim(2) != k.dim(2))
    return make_error(ErrorCode::kShapeMismatch,
                      "attention: q and k channels differ: " + q.shape().to_string() + " vs " +
                          k.shape().to_string());
  if (q.dim(2) % p.heads != 0 || v.dim(2) % p.heads != 0)
    return make_error(ErrorCode::kShapeMismatch,
                      "attention: channels of q (" + std::to_string(q.dim(2)) + ") and v (" +
                          std::to_string(v.dim(2)) + ") must be multiples of heads (" +
                          std::to_string(p.heads) + ")");
  if (q.dim(1) == 0 || k.dim(1) == 0 || q.dim(2) == 0 || v.dim(2) == 0)
    return make_error(ErrorCode::kShapeMismatch, "attention: empty sequence or channel axis");
  Dims d{q.dim(0),           p.heads, q.dim(1), k.dim(1), q.dim(2) / p.heads,
         v.dim(2) / p.heads, p.scale, p.causal};
  if (d.scale == 0) d.scale = 1.0 / std::sqrt(static_cast<double>(d.dk));
  return d;
}

// ---- reference: one probability row at a time, f64 accumulation ----
template <typename T>
void ref_forward(const Dims& d, const T* q, const T* k, const T* v, T* out, T* lse, T* probs,
                 T* head_probs) {
  std::vector<double> s(static_cast<size_t>(d.lk));
  if (probs) std::memset(probs, 0, sizeof(T) * static_cast<size_t>(d.b * d.lq * d.lk));
  for (int64_t b = 0; b < d.b; ++b)
    for (int64_t h = 0; h < d.h; ++h)
      for (int64_t i = 0; i < d.lq; ++i) {
        const T* qr = q + ((b * d.lq + i) * d.h + h) * d.dk;
        double m = -std::numeric_limits<double>::infinity();
        const int64_t kend = d.causal ? std::min(d.lk, i + 1) : d.lk;
        for (int64_t j = 0; j < kend; ++j) {
          const T* kr = k + ((b * d.lk + j) * d.h + h) * d.dk;
          double acc = 0;
          for (int64_t c = 0; c < d.dk; ++c) acc += static_cast<double>(qr[c]) * kr[c];
          s[static_cast<size_t>(j)] = acc * d.scale;
          m = std::isnan(acc) ? acc : std::max(m, s[static_cast<size_t>(j)]);
        }
        double l = 0;
        for (int64_t j = 0; j < kend; ++j) l += std::exp(s[static_cast<size_t>(j)] - m);
        for (int64_t j = 0; j < kend; ++j)
          s[static_cast<size_t>(j)] = std::exp(s[static_cast<size_t>(j)] - m) / l;  // P row
        if (head_probs) {
          T* hr = head_probs + (b * d.h + h) * x86::attn_saved_head_floats(d.lq, d.lk);
          const int64_t pad = x86::attn_saved_head_floats(1, d.lk);
          for (int64_t j = 0; j < pad; ++j)
            hr[x86::attn_saved_at(d.lq, i, j)] =
                j < kend ? static_cast<T>(s[static_cast<size_t>(j)]) : T(0);
        }
        T* orow = out + ((b * d.lq + i) * d.h + h) * d.dv;
        for (int64_t c = 0; c < d.dv; ++c) {
          double acc = 0;
          for (int64_t j = 0; j < kend; ++j)
            acc += s[static_cast<size_t>(j)] * v[((b * d.lk + j) * d.h + h) * d.dv + c];
          orow[c] = static_cast<T>(acc);
        }
        // +Inf scores: log-sum-exp is +Inf (as torch.logsumexp), not Inf - Inf
        if (lse)
          lse[(b * d.h + h) * d.lq + i] =
              static_cast<T>(m == std::numeric_limits<double>::infinity() ? m : m + std::log(l));
        if (probs) {
          T* pr = probs + (b * d.lq + i) * d.lk;
          if (!std::isfinite(
                  m)) {  // NaN or +Inf scores: the whole row is NaN, masked keys too (as torch)
            for (int64_t j = 0; j < d.lk; ++j) pr[j] = std::numeric_limits<T>::quiet_NaN();
          } else {
            for (int64_t j = 0; j < kend; ++j)
              pr[j] += static_cast<T>(s[static_cast<size_t>(j)] / static_cast<double>(d.h));
          }
        }
      }
}

template <typename T>
void ref_backward(const Dims& d, const T* q, const T* k, const T* v, const T* dout, const T* dlse,
                  const T* dprobs, T* dq, T* dk, T* dv) {
  if (dq) std::memset(dq, 0, sizeof(T) * static_cast<size_t>(d.b * d.lq * d.h * d.dk));
  if (dk) std::memset(dk, 0, sizeof(T) * static_cast<size_t>(d.b * d.lk * d.h * d.dk));
  if (dv) std::memset(dv, 0, sizeof(T) * static_cast<size_t>(d.b * d.lk * d.h * d.dv));
  std::vector<double> p(static_cast<size_t>(d.lk)), dp(static_cast<size_t>(d.lk));
  for (int64_t b = 0; b < d.b; ++b)
    for (int64_t h = 0; h < d.h; ++h)
      for (int64_t i = 0; i < d.lq; ++i) {
        const T* qr = q + ((b * d.lq + i) * d.h + h) * d.dk;
        const int64_t kend = d.causal ? std::min(d.lk, i + 1) : d.lk;
        double m = -std::numeric_limits<double>::infinity();
        for (int64_t j = 0; j < kend; ++j) {
          double acc = 0;
          for (int64_t c = 0; c < d.dk; ++c)
            acc += static_cast<double>(qr[c]) * k[((b * d.lk + j) * d.h + h) * d.dk + c];
          p[static_cast<size_t>(j)] = acc * d.scale;
          m = std::max(m, p[static_cast<size_t>(j)]);
        }
        double l = 0;
        for (int64_t j = 0; j < kend; ++j) l += std::exp(p[static_cast<size_t>(j)] - m);
        for (int64_t j = 0; j < kend; ++j)
          p[static_cast<size_t>(j)] = std::exp(p[static_cast<size_t>(j)] - m) / l;
        // dP_ij = dO_i . v_j + dA_ij / H;  dS = P (dP - sum_j P dP) + P dlse
        double dsum = 0;
        for (int64_t j = 0; j < kend; ++j) {
          double acc = 0;
          if (dout)
            for (int64_t c = 0; c < d.dv; ++c)
              acc += static_cast<double>(dout[((b * d.lq + i) * d.h + h) * d.dv + c]) *
                     v[((b * d.lk + j) * d.h + h) * d.dv + c];
          if (dprobs)
            acc +=
                static_cast<double>(dprobs[(b * d.lq + i) * d.lk + j]) / static_cast<double>(d.h);
          dp[static_cast<size_t>(j)] = acc;
          dsum += acc * p[static_cast<size_t>(j)];
        }
        const double gl = dlse ? static_cast<double>(dlse[(b * d.h + h) * d.lq + i]) : 0.0;
        for (int64_t j = 0; j < kend; ++j) {
          const double pj = p[static_cast<size_t>(j)];
          const double ds = pj * (dp[static_cast<size_t>(j)] - dsum + gl) * d.scale;
          const T* kr = k + ((b * d.lk + j) * d.h + h) * d.dk;
          if (dq)
            for (int64_t c = 0; c < d.dk; ++c)
              dq[((b * d.lq + i) * d.h + h) * d.dk + c] += static_cast<T>(ds * kr[c]);
          if (dk)
            for (int64_t c = 0; c < d.dk; ++c)
              dk[((b * d.lk + j) * d.h + h) * d.dk + c] += static_cast<T>(ds * qr[c]);
          if (dv && dout)
            for (int64_t c = 0; c < d.dv; ++c)
              dv[((b * d.lk + j) * d.h + h) * d.dv + c] +=
                  static_cast<T>(pj * dout[((b * d.lq + i) * d.h + h) * d.dv + c]);
        }
      }
}

int64_t block_keys(KernelPath p) {
  return p == KernelPath::kAvx2 ? x86::avx2::attn_block_keys() : x86::avx512::attn_block_keys();
}
int64_t padded(int64_t n, int64_t bk) {
  return (n + bk - 1) / bk * bk;
}

// Borrowed scratch from the arena, or an owned fallback buffer.
struct Scratch {
  AlignedBuffer own;
  float* p = nullptr;
  Status take(ScratchArena* arena, size_t bytes) {
    if (arena) {
      std::byte* b = arena->take(bytes);
      if (!b)
        return make_error(ErrorCode::kOutOfMemory, "attention: scratch arena too small (" +
                                                       std::to_string(bytes) + " bytes needed)");
      p = reinterpret_cast<float*>(b);
      return Status::ok();
    }
    GRASPRT_ASSIGN_OR_RETURN(own, AlignedBuffer::allocate(std::max<size_t>(bytes, 64)));
    p = reinterpret_cast<float*>(own.data());
    return Status::ok();
  }
};

x86::AttnDims x86_dims(const Dims& d) {
  return {d.b, d.h, d.lq, d.lk, d.dk, d.dv, static_cast<float>(d.scale), d.causal};
}

template <typename T>
const T* opt(const Tensor& t) {
  return t.defined() && t.raw() != nullptr ? t.data<T>() : nullptr;
}

}  // namespace

Shape attention_saved_probs_shape(const Shape& q, const Shape& k, const AttentionParams& p) {
  if (q.rank() != 3 || k.rank() != 3) return Shape{};
  const int64_t blk = x86::attn_saved_block;
  return Shape{q[0], p.heads, (k[1] + blk - 1) / blk, q[1], blk};
}

size_t attention_scratch_bytes(const Shape& q, const Shape& k, const Shape& v,
                               const AttentionParams& p, bool backward) {
  if (q.rank() != 3 || k.rank() != 3 || v.rank() != 3 || p.heads <= 0) return 0;
  const int64_t bk = 64;  // the widest ISA's block; narrower ones need less
  const int64_t dk = q[2] / p.heads, dv = v[2] / p.heads, lk = padded(k[1], bk);
  if (!backward) {
    // V rows for the paired P V (head dims <= x86::attn_pair_dim_max or a
    // half-vector tail on either ISA, whole-row keys)
    const bool paired = dv <= x86::attn_pair_dim_max ||
                        x86::attn_pair_tail(dv, x86::attn_pair_dim_max) ||
                        x86::attn_pair_tail(dv, x86::attn_pair_dim_max / 2);
    const int64_t pairs = paired && k[1] <= x86::attn_whole_row_keys
                              ? q[0] * p.heads * lk * x86::attn_pair_dim_max
                              : 0;
    // V in channel panels (x86::attn_pack_panels; whole-row keys)
    const int64_t panels = k[1] <= x86::attn_whole_row_keys ? q[0] * p.heads * k[1] * dv : 0;
    // whole rows: one packed copy per thread (attention(): private packing)
    const size_t copies = k[1] <= x86::attn_whole_row_keys ? static_cast<size_t>(num_threads()) : 1;
    return copies * (static_cast<size_t>(q[0] * p.heads * dk * lk) * sizeof(float) + 64 +
                     (pairs ? static_cast<size_t>(pairs) * sizeof(float) + 64 : 0) +
                     (panels ? static_cast<size_t>(panels) * sizeof(float) + 64 : 0)) +
           static_cast<size_t>(q[0] * p.heads * q[1]) * sizeof(float) + 64;
  }
  // per thread: packed K and V, private dK/dV partials when heads are split,
  // and a chunk of scaled q / dO rows
  return static_cast<size_t>(num_threads()) *
             static_cast<size_t>((dk + dv) * (lk + k[1]) + x86::attn_bwd_rows_floats(q[1], dk, dv) +
                                 x86::attn_bwd_small_floats(k[1], dk, dv)) *
             sizeof(float) +
         128;
}

Status attention(const Tensor& q, const Tensor& k, const Tensor& v, const AttentionParams& p,
                 Tensor& out, Tensor* lse, Tensor* probs, KernelPath path, ScratchArena* scratch,
                 Tensor* head_probs) {
  GRASPRT_ASSIGN_OR_RETURN(const Dims d, dims_of(q, k, v, p));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", "out", out, true));
  GRASPRT_RETURN_IF_ERROR(
      detail::check_shape("attention", "out", out, Shape{d.b, d.lq, d.h * d.dv}));
  if (lse) {
    GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", "lse", *lse, true));
    GRASPRT_RETURN_IF_ERROR(detail::check_shape("attention", "lse", *lse, Shape{d.b, d.h, d.lq}));
  }
  if (probs) {
    GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", "probs", *probs, true));
    GRASPRT_RETURN_IF_ERROR(
        detail::check_shape("attention", "probs", *probs, Shape{d.b, d.lq, d.lk}));
  }
  if (head_probs) {
    GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", "head_probs", *head_probs, true));
    GRASPRT_RETURN_IF_ERROR(
        detail::check_shape("attention", "head_probs", *head_probs,
                            attention_saved_probs_shape(q.shape(), k.shape(), p)));
  }
  for (const Tensor* t : {&out, lse, probs, head_probs})
    if (t && t->dtype() != q.dtype())
      return make_error(ErrorCode::kInvalidArgument, "attention: outputs must have the dtype of q");
  GRASPRT_ASSIGN_OR_RETURN(KernelPath kp, detail::path_for(q.dtype(), path));
  if (kp == KernelPath::kScalar)
    kp = KernelPath::kReference;  // no separate scalar tiling: the reference is the scalar path
  if ((d.dk > 1024 || d.dv > 1024) && kp != KernelPath::kReference)
    return make_error(ErrorCode::kUnsupported,
                      "attention: fast path supports head dims <= 1024, got " +
                          std::to_string(d.dk) + "/" + std::to_string(d.dv));
  if (q.dtype() == DType::kF64) {
    ref_forward(d, q.data<double>(), k.data<double>(), v.data<double>(), out.data<double>(),
                lse ? lse->data<double>() : nullptr, probs ? probs->data<double>() : nullptr,
                head_probs ? head_probs->data<double>() : nullptr);
    return Status::ok();
  }
  if (kp == KernelPath::kReference) {
    ref_forward(d, q.data<float>(), k.data<float>(), v.data<float>(), out.data<float>(),
                lse ? lse->data<float>() : nullptr, probs ? probs->data<float>() : nullptr,
                head_probs ? head_probs->data<float>() : nullptr);
    return Status::ok();
  }
  if (head_probs && d.lk > kAttentionSavedProbsMaxKeys)
    return make_error(ErrorCode::kUnsupported,
                      "attention: saved per-head probabilities need Lk <= " +
                          std::to_string(kAttentionSavedProbsMaxKeys) + " keys, got " +
                          std::to_string(d.lk));
  const bool avx2 = kp == KernelPath::kAvx2;
  const int64_t bk = block_keys(kp), lkp = padded(d.lk, bk);
  float* hpp = head_probs ? head_probs->data<float>() : nullptr;
  // Whole rows: when every rank reads every head (query-tile groups, the
  // fused map), each rank packs all heads into its own copy (slot): with
  // one shared copy, each rank's packing wrote lines the other core had
  // read in the previous call and the tiles then read the other half from
  // the other core's cache (perf, 256x77 d 80 maps on 2 threads: the
  // barrier after the packing ~11 % of the samples against ~40 % in the
  // kernel).
  const int64_t slots = d.lk <= x86::attn_whole_row_keys ? std::max<int64_t>(1, num_threads()) : 1;
  const int64_t k_slot = d.b * d.h * d.dk * lkp;
  Scratch pack, lse_own;
  GRASPRT_RETURN_IF_ERROR(pack.take(scratch, static_cast<size_t>(slots * k_slot) * sizeof(float)));
  float* lsep = lse ? lse->data<float>() : nullptr;
  if (!lsep) {
    GRASPRT_RETURN_IF_ERROR(
        lse_own.take(scratch, static_cast<size_t>(d.b * d.h * d.lq) * sizeof(float)));
    lsep = lse_own.p;
  }
  // head dims <= the pair width (the small config's 8): V rows two keys per
  // vector; whole vectors + a half one (d 40 on AVX-512): the last pair_d
  // channels two keys per vector, the others from the channel panels below
  const int64_t pair_d = avx2 ? x86::avx2::attn_pair_dim() : x86::avx512::attn_pair_dim();
  const bool pairs =
      (d.dv <= pair_d || x86::attn_pair_tail(d.dv, pair_d)) && d.lk <= x86::attn_whole_row_keys;
  const int64_t pair_c0 = d.dv <= pair_d ? 0 : d.dv - pair_d;  // first paired channel
  const int64_t vc_slot = d.b * d.h * lkp * pair_d;
  Scratch vpack;
  if (pairs)
    GRASPRT_RETURN_IF_ERROR(
        vpack.take(scratch, static_cast<size_t>(slots * vc_slot) * sizeof(float)));
  // whole rows: V's channels not in vpack, in contiguous panels per head
  const int64_t pan_d = d.lk <= x86::attn_whole_row_keys ? (pairs ? pair_c0 : d.dv) : 0;
  const int64_t pan_slot = d.b * d.h * d.lk * pan_d;
  Scratch vpan;
  if (pan_d > 0)
    GRASPRT_RETURN_IF_ERROR(
        vpan.take(scratch, static_cast<size_t>(slots * pan_slot) * sizeof(float)));
  const float* qp = q.data<float>();
  const float* kp_ = k.data<float>();
  const float* vp = v.data<float>();
  float* op = out.data<float>();
  const x86::AttnDims xd = x86_dims(d);
  const int64_t ld = d.h * d.dk;
  auto pack_heads = [&](int64_t t0, int64_t t1, int64_t slot) {
    for (int64_t t = t0; t < t1; ++t) {
      const int64_t b = t / d.h, h = t % d.h;
      float* dst = pack.p + slot * k_slot + t * d.dk * lkp;
      if (avx2)
        x86::avx2::attn_pack(kp_ + b * d.lk * ld + h * d.dk, ld, d.lk, d.dk, dst, 1.0f);
      else
        x86::avx512::attn_pack(kp_ + b * d.lk * ld + h * d.dk, ld, d.lk, d.dk, dst, 1.0f);
      if (pairs) {
        const float* src = vp + b * d.lk * d.h * d.dv + h * d.dv + pair_c0;
        float* vdst = vpack.p + slot * vc_slot + t * lkp * pair_d;
        if (avx2)
          x86::avx2::attn_pack_pairs(src, d.h * d.dv, d.lk, d.dv - pair_c0, vdst);
        else
          x86::avx512::attn_pack_pairs(src, d.h * d.dv, d.lk, d.dv - pair_c0, vdst);
      }
      if (pan_d > 0) {
        const float* src = vp + b * d.lk * d.h * d.dv + h * d.dv;
        float* vdst = vpan.p + slot * pan_slot + t * d.lk * pan_d;
        if (avx2)
          x86::avx2::attn_pack_panels(src, d.h * d.dv, d.lk, pan_d, vdst);
        else
          x86::avx512::attn_pack_panels(src, d.h * d.dv, d.lk, pan_d, vdst);
      }
    }
  };
  const int64_t tiles = (d.lq + 3) / 4;
  auto fwd_tiles = [&](int64_t b, int64_t h, int64_t i0, int64_t i1, float* pp, int64_t slot) {
    const float* kt = pack.p + slot * k_slot + (b * d.h + h) * d.dk * lkp;
    const float* vc = pairs ? vpack.p + slot * vc_slot + (b * d.h + h) * lkp * pair_d : nullptr;
    const float* vpn =
        pan_d > 0 ? vpan.p + slot * pan_slot + (b * d.h + h) * d.lk * pan_d : nullptr;
    if (avx2)
      x86::avx2::attn_fwd_tiles(xd, qp, kt, vp, b, h, i0, i1, op, lsep, pp, hpp, vc, vpn);
    else
      x86::avx512::attn_fwd_tiles(xd, qp, kt, vp, b, h, i0, i1, op, lsep, pp, hpp, vc, vpn);
  };
  // Tasks: when one batch's q rows exceed kQStreamBytes (1024^2 x 8 heads:
  // 1.3 MB; heads interleave in channels, so a head reads 2.5 cache lines
  // of each 1280-byte row at d 40 and every head's pass streamed all of q
  // from L3), groups of up to kGroupTiles query tiles running every head,
  // so the group's q rows stay in L2 across its heads (1024 x 77: 1.2x
  // faster). Otherwise one tile per task, heads outermost (each head's K and
  // V stay in cache across its tiles; grouping measured slower at 64^2
  // d 160 and the small config), or, with the fused map, the heads of a tile
  // in one task. Heads always run in order within a task, so the fused map
  // is summed deterministically; results do not depend on the grouping.
  constexpr int64_t kGroupTiles = 16;
  constexpr size_t kQStreamBytes = size_t{512} << 10;
  const bool fused_map = probs && d.lk <= x86::attn_whole_row_keys;
  float* map = fused_map ? probs->data<float>() : nullptr;
  const bool grouped =
      static_cast<size_t>(d.lq * d.h * d.dk) * sizeof(float) > kQStreamBytes && d.h > 1;
  const bool heads_outer = !grouped && !fused_map;
  const int64_t units = d.b * (heads_outer ? d.h : 1);
  const int64_t group =
      grouped ? std::clamp<int64_t>(units * tiles / (2 * num_threads()), 1, kGroupTiles) : 1;
  const int64_t groups = (tiles + group - 1) / group;
  const int64_t tasks = units * groups;
  auto run_tiles = [&](int64_t t0, int64_t t1, int64_t slot) {
    for (int64_t t = t0; t < t1; ++t) {
      const int64_t u = t / groups, i0 = (t % groups) * group * 4;
      const int64_t i1 = std::min(d.lq, i0 + group * 4);
      if (heads_outer)
        fwd_tiles(u / d.h, u % d.h, i0, i1, map, slot);
      else
        for (int64_t h = 0; h < d.h; ++h) fwd_tiles(u, h, i0, i1, map, slot);
    }
  };
  // One parallel region: static shares of the K packing, a barrier, then
  // static shares of the tiles (the small shapes, e.g. 64^2 or the small
  // config's 16^2, spent a visible part of a call in a second fork / join).
  // When every rank's tiles are whole (batch, head)s (heads outermost and
  // the shares end on head boundaries: the small config's 4 heads on 2
  // threads), each rank packs just its own heads and needs no barrier (the
  // wait for the slower rank's packing was ~0.5-1.5 us of a 4-20 us call).
  auto own_heads = [&](int n) {
    if (!heads_outer) return false;
    for (int c = 1; c < n; ++c)
      if (static_chunk(tasks, c, n).begin % groups != 0) return false;
    return true;
  };
  const int nt = static_cast<int>(std::min<int64_t>(num_threads(), tasks));
  if (nt <= 1) {
    pack_heads(0, d.b * d.h, 0);
    run_tiles(0, tasks, 0);
  } else {
    parallel_region(nt, [&](int c, int n) {
      const Range tr = static_chunk(tasks, c, n);
      if (own_heads(n)) {
        pack_heads(tr.begin / groups, tr.end / groups, 0);
        run_tiles(tr.begin, tr.end, 0);
      } else if (!heads_outer && n <= slots) {  // every rank reads every head
        pack_heads(0, d.b * d.h, c);
        run_tiles(tr.begin, tr.end, c);
      } else {
        const Range pr = static_chunk(d.b * d.h, c, n);
        pack_heads(pr.begin, pr.end, 0);
        team_barrier();
        run_tiles(tr.begin, tr.end, 0);
      }
    });
  }
  if (fused_map) return Status::ok();
  if (probs) {  // long key sequences: the map from lse, tile by tile, in a second pass
    float* pp = probs->data<float>();
    // heads in order inside each (batch, query tile): deterministic sums
    parallel_for(
        d.b * tiles,
        [&](int64_t t0, int64_t t1) {
          for (int64_t t = t0; t < t1; ++t) {
            const int64_t b = t / tiles, i0 = (t % tiles) * 4;
            if (d.causal)  // keys past the diagonal stay exactly 0
              for (int64_t r = i0; r < std::min(d.lq, i0 + 4); ++r)
                std::memset(pp + (b * d.lq + r) * d.lk, 0,
                            sizeof(float) * static_cast<size_t>(d.lk));
            for (int64_t h = 0; h < d.h; ++h) {
              const float* kt = pack.p + (b * d.h + h) * d.dk * lkp;
              if (avx2)
                x86::avx2::attn_probs_tile(xd, qp, kt, lsep, b, h, i0, pp);
              else
                x86::avx512::attn_probs_tile(xd, qp, kt, lsep, b, h, i0, pp);
            }
          }
        },
        4);
  }
  return Status::ok();
}

Status attention_vjp(const Tensor& q, const Tensor& k, const Tensor& v, const Tensor& out,
                     const Tensor& lse, const AttentionParams& p, const Tensor& dout,
                     const Tensor& dlse, const Tensor& dprobs, const AttentionGrads& g,
                     KernelPath path, ScratchArena* scratch, const Tensor& head_probs) {
  GRASPRT_ASSIGN_OR_RETURN(const Dims d, dims_of(q, k, v, p));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", "out", out));
  GRASPRT_RETURN_IF_ERROR(
      detail::check_shape("attention", "out", out, Shape{d.b, d.lq, d.h * d.dv}));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", "lse", lse));
  GRASPRT_RETURN_IF_ERROR(detail::check_shape("attention", "lse", lse, Shape{d.b, d.h, d.lq}));
  auto check_opt = [&](const Tensor& t, const char* name, const Shape& s) -> Status {
    if (!t.defined() || t.raw() == nullptr) return Status::ok();
    GRASPRT_RETURN_IF_ERROR(detail::check_float("attention", name, t));
    GRASPRT_RETURN_IF_ERROR(detail::check_shape("attention", name, t, s));
    if (t.dtype() != q.dtype())
      return make_error(ErrorCode::kInvalidArgument,
                        std::string("attention: '") + name + "' dtype differs from q");
    return Status::ok();
  };
  GRASPRT_RETURN_IF_ERROR(check_opt(dout, "dout", out.shape()));
  GRASPRT_RETURN_IF_ERROR(check_opt(dlse, "dlse", lse.shape()));
  GRASPRT_RETURN_IF_ERROR(check_opt(dprobs, "dprobs", Shape{d.b, d.lq, d.lk}));
  GRASPRT_RETURN_IF_ERROR(
      check_opt(head_probs, "head_probs", attention_saved_probs_shape(q.shape(), k.shape(), p)));
  if (g.dq) GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("attention", "q", q, "dq", *g.dq));
  if (g.dk) GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("attention", "k", k, "dk", *g.dk));
  if (g.dv) GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("attention", "v", v, "dv", *g.dv));
  GRASPRT_ASSIGN_OR_RETURN(KernelPath kp, detail::path_for(q.dtype(), path));
  if (kp == KernelPath::kScalar) kp = KernelPath::kReference;
  if ((d.dk > 1024 || d.dv > 1024) && kp != KernelPath::kReference)
    return make_error(ErrorCode::kUnsupported, "attention: fast path supports head dims <= 1024");
  if (q.dtype() == DType::kF64) {
    ref_backward(d, q.data<double>(), k.data<double>(), v.data<double>(), opt<double>(dout),
                 opt<double>(dlse), opt<double>(dprobs), g.dq ? g.dq->data<double>() : nullptr,
                 g.dk ? g.dk->data<double>() : nullptr, g.dv ? g.dv->data<double>() : nullptr);
    return Status::ok();
  }
  float* dq = g.dq ? g.dq->data<float>() : nullptr;
  float* dk = g.dk ? g.dk->data<float>() : nullptr;
  float* dv = g.dv ? g.dv->data<float>() : nullptr;
  if (kp == KernelPath::kReference) {
    ref_backward(d, q.data<float>(), k.data<float>(), v.data<float>(), opt<float>(dout),
                 opt<float>(dlse), opt<float>(dprobs), dq, dk, dv);
    return Status::ok();
  }
  const bool avx2 = kp == KernelPath::kAvx2;
  const int64_t bk = block_keys(kp), lkp = padded(d.lk, bk);
  const int threads = num_threads();
  const int64_t tasks = d.b * d.h;
  // Fewer (batch, head) tasks than threads (e.g. the VAE's single head):
  // split each head's queries over the threads, with private dK/dV partial
  // sums added in thread order afterwards (deterministic).
  const bool split = tasks < threads && d.lq >= 8 * threads;
  const size_t rows_floats = static_cast<size_t>(x86::attn_bwd_rows_floats(d.lq, d.dk, d.dv));
  // small head dims: transposed dK/dV accumulators (x86::attn_small_head)
  const size_t small_floats = static_cast<size_t>(x86::attn_bwd_small_floats(d.lk, d.dk, d.dv));
  const size_t per_thread = static_cast<size_t>((d.dk + d.dv) * lkp) +
                            (split ? static_cast<size_t>((d.dk + d.dv) * d.lk) : 0) + small_floats +
                            rows_floats;
  Scratch buf;
  GRASPRT_RETURN_IF_ERROR(
      buf.take(scratch, static_cast<size_t>(threads) * per_thread * sizeof(float)));
  const x86::AttnDims xd = x86_dims(d);
  auto run_head = [&](int64_t t, float* slot, int64_t i0, int64_t i1, bool partial) {
    const int64_t b = t / d.h, h = t % d.h;
    float* kt = slot;
    float* vt = kt + d.dk * lkp;
    float* dkp = partial && dk ? vt + d.dv * lkp : nullptr;
    float* dvp = partial && dv ? vt + d.dv * lkp + d.dk * d.lk : nullptr;
    float* rows_buf = slot + per_thread - rows_floats;
    float* dkv_t = small_floats ? rows_buf - small_floats : nullptr;
    if (avx2)
      x86::avx2::attn_bwd_head(xd, q.data<float>(), k.data<float>(), v.data<float>(),
                               out.data<float>(), lse.data<float>(), opt<float>(dout),
                               opt<float>(dlse), opt<float>(dprobs), b, h, kt, vt, dq, dk, dv, i0,
                               i1, dkp, dvp, rows_buf, opt<float>(head_probs), dkv_t);
    else
      x86::avx512::attn_bwd_head(xd, q.data<float>(), k.data<float>(), v.data<float>(),
                                 out.data<float>(), lse.data<float>(), opt<float>(dout),
                                 opt<float>(dlse), opt<float>(dprobs), b, h, kt, vt, dq, dk, dv, i0,
                                 i1, dkp, dvp, rows_buf, opt<float>(head_probs), dkv_t);
  };
  if (!split) {
    // One chunk per thread so each thread owns one scratch slice.
    const int chunks = static_cast<int>(std::min<int64_t>(threads, tasks));
    parallel_for(chunks, [&](int64_t c0, int64_t c1) {
      for (int64_t c = c0; c < c1; ++c) {
        const Range r = static_chunk(tasks, static_cast<int>(c), chunks);
        for (int64_t t = r.begin; t < r.end; ++t)
          run_head(t, buf.p + static_cast<size_t>(c) * per_thread, 0, d.lq, false);
      }
    });
    return Status::ok();
  }
  const int64_t tiles = (d.lq + 3) / 4;
  const int64_t ldk = d.h * d.dk, ldv = d.h * d.dv;
  for (int64_t t = 0; t < tasks; ++t) {
    parallel_for(threads, [&](int64_t c0, int64_t c1) {
      for (int64_t c = c0; c < c1; ++c) {
        const Range r = static_chunk(tiles, static_cast<int>(c), threads);  // whole 4-row tiles
        run_head(t, buf.p + static_cast<size_t>(c) * per_thread, r.begin * 4,
                 std::min(d.lq, r.end * 4), true);
      }
    });
    const int64_t b = t / d.h, h = t % d.h;
    parallel_for(d.lk, [&](int64_t j0, int64_t j1) {
      for (int c = 0; c < threads; ++c) {
        const float* part = buf.p + static_cast<size_t>(c) * per_thread + (d.dk + d.dv) * lkp;
        for (int64_t j = j0; j < j1; ++j) {
          if (dk) {
            float* o = dk + (b * d.lk + j) * ldk + h * d.dk;
            const float* pk = part + j * d.dk;
            for (int64_t e = 0; e < d.dk; ++e) o[e] = c == 0 ? pk[e] : o[e] + pk[e];
          }
          if (dv) {
            float* o = dv + (b * d.lk + j) * ldv + h * d.dv;
            const float* pv = part + d.dk * d.lk + j * d.dv;
            for (int64_t e = 0; e < d.dv; ++e) o[e] = c == 0 ? pv[e] : o[e] + pv[e];
          }
        }
      }
    });
  }
  return Status::ok();
}

}  // namespace grasprt::kernels

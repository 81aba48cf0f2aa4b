// Minimal SIMD vocabulary for kernels written once and compiled per ISA
// (see *_body.inc files): 16 f32 lanes, masked partial loads/stores.
#pragma once

#include <cstdint>

#include "kernels/x86/vec_math_avx512.hpp"

namespace grasprt::kernels::x86::avx512 {

struct Simd {
  using V = __m512;
  static constexpr int kW = 16;
  static GRASPRT_AVX512 __mmask16 mask(int64_t n) {
    return n >= 16 ? kAll16 : static_cast<__mmask16>((1u << n) - 1u);
  }
  static GRASPRT_AVX512 V load(const float* p) { return _mm512_loadu_ps(p); }
  static GRASPRT_AVX512 V load(const float* p, int64_t n) {
    return _mm512_maskz_loadu_ps(mask(n), p);
  }
  static GRASPRT_AVX512 void store(float* p, V v) { _mm512_storeu_ps(p, v); }
  static GRASPRT_AVX512 void store(float* p, V v, int64_t n) {
    _mm512_mask_storeu_ps(p, mask(n), v);
  }
  // Non-temporal store (p aligned to the vector size); store_fence orders
  // such stores before later ones (call it before other threads read p).
  static GRASPRT_AVX512 void store_stream(float* p, V v) { _mm512_stream_ps(p, v); }
  static GRASPRT_AVX512 void store_fence() { _mm_sfence(); }
  static GRASPRT_AVX512 V set1(float x) { return _mm512_set1_ps(x); }
  static GRASPRT_AVX512 V zero() { return _mm512_setzero_ps(); }
  static GRASPRT_AVX512 V add(V a, V b) { return _mm512_add_ps(a, b); }
  static GRASPRT_AVX512 V sub(V a, V b) { return _mm512_sub_ps(a, b); }
  static GRASPRT_AVX512 V mul(V a, V b) { return _mm512_mul_ps(a, b); }
  static GRASPRT_AVX512 V div(V a, V b) { return _mm512_div_ps(a, b); }
  static GRASPRT_AVX512 V fmadd(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
  static GRASPRT_AVX512 V fnmadd(V a, V b, V c) { return _mm512_fnmadd_ps(a, b, c); }  // c - a b
  static GRASPRT_AVX512 V fmsub(V a, V b, V c) { return _mm512_fmsub_ps(a, b, c); }
  static GRASPRT_AVX512 V max(V a, V b) { return max512(a, b); }
  static GRASPRT_AVX512 float hsum(V v) { return hsum512(v); }
  static GRASPRT_AVX512 float hmax(V v) { return hmax512(v); }
  static GRASPRT_AVX512 V exp(V v) { return exp512(v); }
  static GRASPRT_AVX512 V sigmoid(V v) { return sigmoid512(v); }
  // cheapest sigmoid within ~1e-6 relative (GN + SiLU); -Inf -> ~6e-39
  static GRASPRT_AVX512 V sigmoid_lean(V v) { return sigmoid_exp2_512(v); }
  // GN + SiLU: silu(z) from t = -z log2 e (silu_neg_log2e512), and the
  // divide sigmoid (sigmoid_div512) for its VJP
  static constexpr float kNegLog2e = -1.44269504088896341f;
  static GRASPRT_AVX512 V silu_neg_log2e(V t) { return silu_neg_log2e512(t); }
  static GRASPRT_AVX512 V sigmoid_div(V v) { return sigmoid_div512(v); }
  static GRASPRT_AVX512 V erf(V v) { return erf512(v); }
  static GRASPRT_AVX512 V tanh(V v) { return tanh512(v); }
  // 2^v (exp2_512: vreduceps + degree 5 + scalef; no clamps needed).
  static GRASPRT_AVX512 V exp2(V v) { return exp2_512(v); }
  // a * b on the first n lanes, `fill` on the others (one masked multiply).
  static GRASPRT_AVX512 V mul_fill(V a, V b, int64_t n, float fill) {
    return _mm512_mask_mul_ps(_mm512_set1_ps(fill), mask(n), a, b);
  }
  // Horizontal max / sum of four vectors at once (4 rows' reductions in 9
  // ops instead of 4 x ~8 with far shorter latency): 128-bit block j of the
  // result holds the reduction of input j in all four of its lanes. Fixed
  // order: halves, then quarters, then pairs of lanes. NaN propagates.
  static GRASPRT_AVX512 V hmax4(V a, V b, V c, V d) {
    const V ab = max512(_mm512_shuffle_f32x4(a, b, 0x44), _mm512_shuffle_f32x4(a, b, 0xEE));
    const V cd = max512(_mm512_shuffle_f32x4(c, d, 0x44), _mm512_shuffle_f32x4(c, d, 0xEE));
    V v = max512(_mm512_shuffle_f32x4(ab, cd, 0x88), _mm512_shuffle_f32x4(ab, cd, 0xDD));
    v = max512(v, _mm512_permute_ps(v, 0x4E));
    return max512(v, _mm512_permute_ps(v, 0xB1));
  }
  static GRASPRT_AVX512 V hsum4(V a, V b, V c, V d) {
    const V ab = _mm512_add_ps(_mm512_shuffle_f32x4(a, b, 0x44), _mm512_shuffle_f32x4(a, b, 0xEE));
    const V cd = _mm512_add_ps(_mm512_shuffle_f32x4(c, d, 0x44), _mm512_shuffle_f32x4(c, d, 0xEE));
    V v = _mm512_add_ps(_mm512_shuffle_f32x4(ab, cd, 0x88), _mm512_shuffle_f32x4(ab, cd, 0xDD));
    v = _mm512_add_ps(v, _mm512_permute_ps(v, 0x4E));
    return _mm512_add_ps(v, _mm512_permute_ps(v, 0xB1));
  }
  // Block j (0..3) of v broadcast to every lane (the reduce4 results).
  template <int J>
  static GRASPRT_AVX512 V bcast4(V v) {
    return _mm512_shuffle_f32x4(v, v, J * 0x55);
  }
  // Lanes past n become `fill` (for max reductions over partial vectors).
  static GRASPRT_AVX512 V load_fill(const float* p, int64_t n, float fill) {
    return _mm512_mask_loadu_ps(_mm512_set1_ps(fill), mask(n), p);
  }
  // Lanes 2q and 2q + 1 of v, each repeated over one half of the vector
  // (two keys' weights against a vector holding two keys' rows of <= 8).
  template <int Q>
  static GRASPRT_AVX512 V dup_pair(V v) {
    return _mm512_permutexvar_ps(_mm512_set_epi32(2 * Q + 1, 2 * Q + 1, 2 * Q + 1, 2 * Q + 1,
                                                  2 * Q + 1, 2 * Q + 1, 2 * Q + 1, 2 * Q + 1, 2 * Q,
                                                  2 * Q, 2 * Q, 2 * Q, 2 * Q, 2 * Q, 2 * Q, 2 * Q),
                                 v);
  }
  // Lanes [0, 8): the sum of the two halves of v.
  static GRASPRT_AVX512 V fold_halves(V v) {
    return _mm512_add_ps(v, _mm512_shuffle_f32x4(v, v, 0x4E));
  }
};

}  // namespace grasprt::kernels::x86::avx512

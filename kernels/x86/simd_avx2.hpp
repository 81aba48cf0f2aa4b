// Minimal SIMD vocabulary, AVX2+FMA: 8 f32 lanes (see simd_avx512.hpp).
#pragma once

#include <cstdint>

#include "kernels/x86/vec_math_avx2.hpp"

namespace grasprt::kernels::x86::avx2 {

struct Simd {
  using V = __m256;
  static constexpr int kW = 8;
  static GRASPRT_AVX2 __m256i mask(int64_t n) {
    const int k = n >= 8 ? 8 : static_cast<int>(n);
    return _mm256_cmpgt_epi32(_mm256_set1_epi32(k), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  }
  static GRASPRT_AVX2 V load(const float* p) { return _mm256_loadu_ps(p); }
  static GRASPRT_AVX2 V load(const float* p, int64_t n) { return _mm256_maskload_ps(p, mask(n)); }
  static GRASPRT_AVX2 void store(float* p, V v) { _mm256_storeu_ps(p, v); }
  static GRASPRT_AVX2 void store(float* p, V v, int64_t n) { _mm256_maskstore_ps(p, mask(n), v); }
  // Non-temporal store (p aligned to the vector size); store_fence orders
  // such stores before later ones (call it before other threads read p).
  static GRASPRT_AVX2 void store_stream(float* p, V v) { _mm256_stream_ps(p, v); }
  static GRASPRT_AVX2 void store_fence() { _mm_sfence(); }
  static GRASPRT_AVX2 V set1(float x) { return _mm256_set1_ps(x); }
  static GRASPRT_AVX2 V zero() { return _mm256_setzero_ps(); }
  static GRASPRT_AVX2 V add(V a, V b) { return _mm256_add_ps(a, b); }
  static GRASPRT_AVX2 V sub(V a, V b) { return _mm256_sub_ps(a, b); }
  static GRASPRT_AVX2 V mul(V a, V b) { return _mm256_mul_ps(a, b); }
  static GRASPRT_AVX2 V div(V a, V b) { return _mm256_div_ps(a, b); }
  static GRASPRT_AVX2 V fmadd(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  static GRASPRT_AVX2 V fnmadd(V a, V b, V c) { return _mm256_fnmadd_ps(a, b, c); }  // c - a b
  static GRASPRT_AVX2 V fmsub(V a, V b, V c) { return _mm256_fmsub_ps(a, b, c); }
  static GRASPRT_AVX2 V max(V a, V b) { return _mm256_max_ps(a, b); }
  static GRASPRT_AVX2 float hsum(V v) { return hsum256(v); }
  static GRASPRT_AVX2 float hmax(V v) { return hmax256(v); }
  static GRASPRT_AVX2 V exp(V v) { return exp256(v); }
  static GRASPRT_AVX2 V sigmoid(V v) { return sigmoid256(v); }
  // AVX2 has no vreduceps/vscalefps: the lean sigmoid is the rcp one there
  static GRASPRT_AVX2 V sigmoid_lean(V v) { return sigmoid_rcp256(v); }
  // GN + SiLU (see simd_avx512.hpp): here through the rcp sigmoid
  static constexpr float kNegLog2e = -1.44269504088896341f;
  static GRASPRT_AVX2 V silu_neg_log2e(V t) {
    const V z = _mm256_mul_ps(t, _mm256_set1_ps(-0.693147180559945309f));
    return _mm256_mul_ps(z, sigmoid_rcp256(z));
  }
  static GRASPRT_AVX2 V sigmoid_div(V v) { return sigmoid_rcp256(v); }
  static GRASPRT_AVX2 V erf(V v) { return erf256(v); }
  static GRASPRT_AVX2 V tanh(V v) { return tanh256(v); }
  static GRASPRT_AVX2 V load_fill(const float* p, int64_t n, float fill) {
    const __m256i m = mask(n);
    return _mm256_blendv_ps(_mm256_set1_ps(fill), _mm256_maskload_ps(p, m), _mm256_castsi256_ps(m));
  }
  // Lanes 2q and 2q + 1 of v, each repeated over one half of the vector
  // (two keys' weights against a vector holding two keys' rows of <= 4).
  template <int Q>
  static GRASPRT_AVX2 V dup_pair(V v) {
    return _mm256_permutevar8x32_ps(v, _mm256_set_epi32(2 * Q + 1, 2 * Q + 1, 2 * Q + 1, 2 * Q + 1,
                                                        2 * Q, 2 * Q, 2 * Q, 2 * Q));
  }
  // Lanes [0, 4): the sum of the two halves of v.
  static GRASPRT_AVX2 V fold_halves(V v) {
    return _mm256_add_ps(v, _mm256_permute2f128_ps(v, v, 1));
  }
};

}  // namespace grasprt::kernels::x86::avx2

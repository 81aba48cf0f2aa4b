// AVX-512 single-precision exp/erf/tanh/sigmoid for the element-wise and
// softmax kernels. Accuracy: exp within ~2 ulp (Cephes polynomial, range
// reduction by ln 2 in two parts, scalef for 2^n); erf absolute error
// < 2e-7 (Numerical Recipes erfc Chebyshev fit); tanh via exp, absolute
// error < 3e-7. NaN propagates; +-Inf give the IEEE limits.
#pragma once

// GCC 12 reports the _mm512_undefined_* idiom inside its own intrinsics
// headers as maybe-uninitialized (a known false positive); the warning is
// attributed to header lines, so it is silenced before they are read. Every
// AVX-512 kernel file includes this header first.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>

#define GRASPRT_AVX512 \
  __attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,fma"), always_inline)) inline

namespace grasprt::kernels::x86 {

// GCC 12 flags the unmasked forms of these intrinsics (they start from
// _mm512_undefined_ps) as maybe-uninitialized under -Werror; the all-ones
// zero-masked forms compute the same thing without the warning.
inline constexpr __mmask16 kAll16 = 0xffff;
GRASPRT_AVX512 __m512 min512(__m512 a, __m512 b) {
  return _mm512_maskz_min_ps(kAll16, a, b);
}
GRASPRT_AVX512 __m512 max512(__m512 a, __m512 b) {
  return _mm512_maskz_max_ps(kAll16, a, b);
}

GRASPRT_AVX512 __m512 exp512(__m512 x) {
  const __m512 hi = _mm512_set1_ps(88.72283935546875f), lo = _mm512_set1_ps(-103.97208404541016f);
  // min/max return their second operand when either is NaN: keep x there.
  __m512 v = max512(lo, min512(hi, x));
  const __m512 n =
      _mm512_maskz_roundscale_ps(kAll16, _mm512_mul_ps(v, _mm512_set1_ps(1.44269504088896341f)),
                                 _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  v = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693359375f), v);
  v = _mm512_fnmadd_ps(n, _mm512_set1_ps(-2.12194440e-4f), v);
  __m512 p = _mm512_set1_ps(1.9875691500e-4f);
  p = _mm512_fmadd_ps(p, v, _mm512_set1_ps(1.3981999507e-3f));
  p = _mm512_fmadd_ps(p, v, _mm512_set1_ps(8.3334519073e-3f));
  p = _mm512_fmadd_ps(p, v, _mm512_set1_ps(4.1665795894e-2f));
  p = _mm512_fmadd_ps(p, v, _mm512_set1_ps(1.6666665459e-1f));
  p = _mm512_fmadd_ps(p, v, _mm512_set1_ps(5.0000001201e-1f));
  p = _mm512_fmadd_ps(p, _mm512_mul_ps(v, v), _mm512_add_ps(v, _mm512_set1_ps(1.0f)));
  __m512 r = _mm512_maskz_scalef_ps(kAll16, p, n);
  r = _mm512_mask_blend_ps(_mm512_cmp_ps_mask(x, hi, _CMP_GT_OQ), r,
                           _mm512_set1_ps(__builtin_inff()));
  return _mm512_mask_blend_ps(_mm512_cmp_ps_mask(x, lo, _CMP_LT_OQ), r, _mm512_setzero_ps());
}

GRASPRT_AVX512 __m512 sigmoid512(__m512 x) {
  const __m512 one = _mm512_set1_ps(1.0f);
  return _mm512_div_ps(one, _mm512_add_ps(one, exp512(_mm512_sub_ps(_mm512_setzero_ps(), x))));
}

GRASPRT_AVX512 __m512 tanh512(__m512 x) {
  const __m512 one = _mm512_set1_ps(1.0f), two = _mm512_set1_ps(2.0f);
  return _mm512_sub_ps(one, _mm512_div_ps(two, _mm512_add_ps(exp512(_mm512_mul_ps(two, x)), one)));
}

GRASPRT_AVX512 __m512 erf512(__m512 x) {
  const __m512 one = _mm512_set1_ps(1.0f);
  const __m512 z = _mm512_abs_ps(x);
  const __m512 t = _mm512_div_ps(one, _mm512_fmadd_ps(_mm512_set1_ps(0.5f), z, one));
  __m512 p = _mm512_set1_ps(0.17087277f);
  p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(-0.82215223f));
  p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(1.48851587f));
  p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(-1.13520398f));
  p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(0.27886807f));
  p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(-0.18628806f));
  p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(0.09678418f));
  p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(0.37409196f));
  p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(1.00002368f));
  p = _mm512_fmadd_ps(p, t, _mm512_set1_ps(-1.26551223f));
  const __m512 erfc = _mm512_mul_ps(t, exp512(_mm512_fnmadd_ps(z, z, p)));
  const __m512 r = _mm512_sub_ps(one, erfc);
  // copy the sign of x (erf is odd); NaN stays NaN through r.
  return _mm512_castsi512_ps(
      _mm512_or_si512(_mm512_castps_si512(r),
                      _mm512_and_si512(_mm512_castps_si512(x), _mm512_set1_epi32(INT32_MIN))));
}

GRASPRT_AVX512 float hsum512(__m512 v) {
  return _mm512_reduce_add_ps(v);
}
GRASPRT_AVX512 float hmax512(__m512 v) {
  return _mm512_reduce_max_ps(v);
}

}  // namespace grasprt::kernels::x86

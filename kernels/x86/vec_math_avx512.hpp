// AVX-512 single-precision exp/erf/tanh/sigmoid for the element-wise,
// softmax and attention kernels. Accuracy: exp within ~2 ulp (Cephes
// polynomial, range reduction by ln 2 in two parts, scalef for 2^n); erf
// absolute error < 4e-7 (rational fit, see erf512); tanh via exp, absolute
// error < 3e-7. NaN propagates; +-Inf give the IEEE limits.
#pragma once

// GCC 12 reports the _mm512_undefined_* idiom inside its own intrinsics
// headers as maybe-uninitialized, and in some inlining contexts (-O1 with
// the sanitizers: _mm512_unpacklo_ps, _mm512_reduce_add_ps) as uninitialized
// (a known false positive). The warning is attributed to header lines, so
// it is silenced only for those lines, before they are read; every AVX-512
// kernel file includes this header first, and our own code keeps both checks.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
#include <immintrin.h>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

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

// exp with the limits folded into the clamp: x is clamped to [-104, 89]
// (NaN passes through min/max unchanged), and scalef then overflows to +Inf
// above ~88.72 and underflows to 0 below ~-103.3 by itself, so no compare /
// blend pair is needed for +-Inf or the saturated tails.
GRASPRT_AVX512 __m512 exp512(__m512 x) {
  __m512 v = max512(_mm512_set1_ps(-104.0f), min512(_mm512_set1_ps(89.0f), x));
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
  return _mm512_maskz_scalef_ps(kAll16, p, n);
}

GRASPRT_AVX512 __m512 sigmoid512(__m512 x) {
  const __m512 one = _mm512_set1_ps(1.0f);
  return _mm512_div_ps(one, _mm512_add_ps(one, exp512(_mm512_sub_ps(_mm512_setzero_ps(), x))));
}

// 2^t for any t with 4 vector ops + the polynomial: f = t - floor(t) in
// [0, 1] by vreduceps, p(f) ~ 2^f (degree 5, relative-error fit on [0, 1] in
// f64, rounded to f32: max relative error 9e-8 before the f32 evaluation
// rounding), and scalef multiplies by 2^floor(t). No clamps: vreduceps maps
// +-Inf to 0 and scalef then gives Inf / 0; overflow gives Inf, underflow
// 0 (through the denormals); NaN propagates.
GRASPRT_AVX512 __m512 exp2_512(__m512 t) {
  const __m512 f = _mm512_maskz_reduce_ps(kAll16, t, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
  __m512 p = _mm512_set1_ps(0.00187757669f);
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.00898934063f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.0558263175f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.240153611f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.693153083f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.99999994f));
  return _mm512_maskz_scalef_ps(kAll16, p, t);
}

// sigmoid(x) = 1 / (1 + 2^(-x log2 e)) with exp2_512 and rcp14 + one Newton
// step, for the kernels where the sigmoid is the bottleneck (GN + SiLU): 13
// vector ops (exp(-|x|) with the reciprocal took 17). The exponent is clamped to 126
// so that 1 + e stays finite (x < -87.3 gives ~6e-39 instead of e^x, both
// 0 to f32 precision of any sum they enter). Accuracy: the rounding of
// -x log2 e costs |x| * 6e-8 relative on e, so the relative error is
// ~1e-7 (|x| <= 1) to ~6e-7 (|x| = 10), ~1e-6 near the clamp. x = +Inf
// gives 1, x = -Inf gives ~6e-39 (not 0), NaN propagates.
GRASPRT_AVX512 __m512 sigmoid_exp2_512(__m512 x) {
  const __m512 one = _mm512_set1_ps(1.0f);
  const __m512 t =
      min512(_mm512_set1_ps(126.0f), _mm512_mul_ps(x, _mm512_set1_ps(-1.44269504088896341f)));
  const __m512 d = _mm512_add_ps(one, exp2_512(t));
  const __m512 r = _mm512_rcp14_ps(d);
  return _mm512_fmadd_ps(r, _mm512_fnmadd_ps(d, r, one), r);
}

// 2^t * k for a constant k folded into exp2_512's coefficients (one
// rounding each, ~6e-8 relative): same accuracy and limits as exp2_512
// times k, without the extra multiply.
GRASPRT_AVX512 __m512 exp2_scaled512(__m512 t, float k) {
  const __m512 f = _mm512_maskz_reduce_ps(kAll16, t, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
  __m512 p = _mm512_set1_ps(0.00187757669f * k);
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.00898934063f * k));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.0558263175f * k));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.240153611f * k));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.693153083f * k));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.99999994f * k));
  return _mm512_maskz_scalef_ps(kAll16, p, t);
}

// SiLU from t = -z log2 e (callers fold -log2 e into the affine map that
// produces z, e.g. GN's gamma * rstd and beta): z sigmoid(z) = z / (1 +
// 2^t) = t / (c (1 + 2^t)) with c = -log2 e. 9 vector ops after t (reduce,
// 5 FMA, scalef, add, divide): on Zen 5 one vdivps beats rcp14 + Newton
// (measured 1.54 vs 2.23 ns per vector for GN + SiLU's loop). No clamps:
// t >= 128 (z < -88.7) overflows 2^t to Inf and gives -0 (|silu| < 1e-36
// there); t = -Inf (z = +Inf) gives +Inf; t = +Inf (z = -Inf) gives NaN,
// as z * sigmoid(z) = -Inf * 0 does; NaN propagates. Accuracy: exp2's 9e-8
// plus the rounding of t (|t| * 6e-8 relative on 2^t, i.e. ~1e-7 for |z| <=
// 1, ~6e-7 at |z| = 10); measured in Norm.LeanSiluAndSigmoidAccuracy.
GRASPRT_AVX512 __m512 silu_neg_log2e512(__m512 t) {
  constexpr float c = -1.44269504088896341f;
  const __m512 d = _mm512_add_ps(_mm512_set1_ps(c), exp2_scaled512(t, c));
  return _mm512_div_ps(t, d);
}

// sigmoid(x) = 1 / (1 + 2^(-x log2 e)) with exp2_512 and a divide: 10
// vector ops, exact limits (x = -Inf gives 0, +Inf gives 1), NaN
// propagates; accuracy as silu_neg_log2e512.
GRASPRT_AVX512 __m512 sigmoid_div512(__m512 x) {
  const __m512 one = _mm512_set1_ps(1.0f);
  const __m512 e = exp2_512(_mm512_mul_ps(x, _mm512_set1_ps(-1.44269504088896341f)));
  return _mm512_div_ps(one, _mm512_add_ps(one, e));
}

GRASPRT_AVX512 __m512 tanh512(__m512 x) {
  const __m512 one = _mm512_set1_ps(1.0f), two = _mm512_set1_ps(2.0f);
  return _mm512_sub_ps(one, _mm512_div_ps(two, _mm512_add_ps(exp512(_mm512_mul_ps(two, x)), one)));
}

// erf as x P(x^2) / Q(x^2) on [-4, 4] (outside, erf is +-1 in f32): the
// rational fit Eigen and XLA use; absolute error < 4e-7, no exp needed.
GRASPRT_AVX512 __m512 erf512(__m512 a) {
  const __m512 x = max512(_mm512_set1_ps(-4.0f), min512(_mm512_set1_ps(4.0f), a));
  const __m512 x2 = _mm512_mul_ps(x, x);
  __m512 p = _mm512_fmadd_ps(x2, _mm512_set1_ps(-2.72614225801306e-10f),
                             _mm512_set1_ps(2.77068142495902e-08f));
  p = _mm512_fmadd_ps(x2, p, _mm512_set1_ps(-2.10102402082508e-06f));
  p = _mm512_fmadd_ps(x2, p, _mm512_set1_ps(-5.69250639462346e-05f));
  p = _mm512_fmadd_ps(x2, p, _mm512_set1_ps(-7.34990630326855e-04f));
  p = _mm512_fmadd_ps(x2, p, _mm512_set1_ps(-2.95459980854025e-03f));
  p = _mm512_fmadd_ps(x2, p, _mm512_set1_ps(-1.60960333262415e-02f));
  p = _mm512_mul_ps(x, p);
  __m512 q = _mm512_fmadd_ps(x2, _mm512_set1_ps(-1.45660718464996e-05f),
                             _mm512_set1_ps(-2.13374055278905e-04f));
  q = _mm512_fmadd_ps(x2, q, _mm512_set1_ps(-1.68282697438203e-03f));
  q = _mm512_fmadd_ps(x2, q, _mm512_set1_ps(-7.37332916720468e-03f));
  q = _mm512_fmadd_ps(x2, q, _mm512_set1_ps(-1.42647390514189e-02f));
  return _mm512_div_ps(p, q);
}

// 2^t * k under one name for the kernels written once over both ISAs
// (activations_body.inc): exp2_scaled512 here.
GRASPRT_AVX512 __m512 exp2_scaled(__m512 t, float k) {
  return exp2_scaled512(t, k);
}

GRASPRT_AVX512 float hsum512(__m512 v) {
  return _mm512_reduce_add_ps(v);
}
GRASPRT_AVX512 float hmax512(__m512 v) {
  return _mm512_reduce_max_ps(v);
}

}  // namespace grasprt::kernels::x86

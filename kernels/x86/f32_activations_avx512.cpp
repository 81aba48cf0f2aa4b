// AVX-512 activations: 16 lanes, masked tail (no scalar remainder loop).
#include "kernels/x86/activations_x86.hpp"
#include "kernels/x86/vec_math_avx512.hpp"

namespace grasprt::kernels::x86 {
namespace {

constexpr float kSqrt1_2 = 0.70710678118654752f;
constexpr float kInvSqrt2Pi = 0.39894228040143268f;
constexpr float kSqrt2OverPi = 0.79788456080286536f;

GRASPRT_AVX512 __m512 fwd(Activation a, __m512 x) {
  const __m512 half = _mm512_set1_ps(0.5f), one = _mm512_set1_ps(1.0f);
  switch (a) {
    case Activation::kSilu:
      return _mm512_mul_ps(x, sigmoid512(x));
    case Activation::kGelu:
      return _mm512_mul_ps(_mm512_mul_ps(half, x),
                           _mm512_add_ps(one, erf512(_mm512_mul_ps(x, _mm512_set1_ps(kSqrt1_2)))));
    case Activation::kGeluTanh: {
      const __m512 x3 = _mm512_mul_ps(_mm512_mul_ps(x, x), x);
      const __m512 u = _mm512_mul_ps(_mm512_set1_ps(2 * kSqrt2OverPi),
                                     _mm512_fmadd_ps(_mm512_set1_ps(0.044715f), x3, x));
      return _mm512_mul_ps(x, sigmoid512(u));  // (1 + tanh v)/2 = sigmoid(2v): no cancellation
    }
    case Activation::kQuickGelu:
      return _mm512_mul_ps(x, sigmoid512(_mm512_mul_ps(_mm512_set1_ps(1.702f), x)));
  }
  return x;
}

GRASPRT_AVX512 __m512 deriv(Activation a, __m512 x) {
  const __m512 half = _mm512_set1_ps(0.5f), one = _mm512_set1_ps(1.0f);
  switch (a) {
    case Activation::kSilu: {
      const __m512 s = sigmoid512(x);
      return _mm512_mul_ps(s, _mm512_fmadd_ps(x, _mm512_sub_ps(one, s), one));
    }
    case Activation::kGelu: {
      const __m512 cdf = _mm512_mul_ps(
          half, _mm512_add_ps(one, erf512(_mm512_mul_ps(x, _mm512_set1_ps(kSqrt1_2)))));
      const __m512 pdf =
          _mm512_mul_ps(_mm512_set1_ps(kInvSqrt2Pi),
                        exp512(_mm512_mul_ps(_mm512_set1_ps(-0.5f), _mm512_mul_ps(x, x))));
      return _mm512_fmadd_ps(x, pdf, cdf);
    }
    case Activation::kGeluTanh: {
      const __m512 x2 = _mm512_mul_ps(x, x);
      const __m512 u =
          _mm512_mul_ps(_mm512_set1_ps(2 * kSqrt2OverPi),
                        _mm512_fmadd_ps(_mm512_mul_ps(_mm512_set1_ps(0.044715f), x2), x, x));
      const __m512 s = sigmoid512(u);
      const __m512 du = _mm512_mul_ps(_mm512_set1_ps(2 * kSqrt2OverPi),
                                      _mm512_fmadd_ps(_mm512_set1_ps(3 * 0.044715f), x2, one));
      // d/dx x s(2v) = s + x s (1 - s) 2v'
      return _mm512_fmadd_ps(_mm512_mul_ps(_mm512_mul_ps(x, s), _mm512_sub_ps(one, s)), du, s);
    }
    case Activation::kQuickGelu: {
      const __m512 k = _mm512_set1_ps(1.702f);
      const __m512 s = sigmoid512(_mm512_mul_ps(k, x));
      return _mm512_mul_ps(s, _mm512_fmadd_ps(_mm512_mul_ps(k, x), _mm512_sub_ps(one, s), one));
    }
  }
  return x;
}

__attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,fma"))) __mmask16 tail_mask(
    int64_t left) {
  return left >= 16 ? static_cast<__mmask16>(0xffff) : static_cast<__mmask16>((1u << left) - 1u);
}

}  // namespace

__attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,fma"))) void f32_activation_avx512(
    Activation act, const float* x, float* y, int64_t n) {
  for (int64_t i = 0; i < n; i += 16) {
    const __mmask16 m = tail_mask(n - i);
    _mm512_mask_storeu_ps(y + i, m, fwd(act, _mm512_maskz_loadu_ps(m, x + i)));
  }
}

__attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,fma"))) void f32_activation_vjp_avx512(
    Activation act, const float* x, const float* dy, float* dx, int64_t n) {
  for (int64_t i = 0; i < n; i += 16) {
    const __mmask16 m = tail_mask(n - i);
    const __m512 d = deriv(act, _mm512_maskz_loadu_ps(m, x + i));
    _mm512_mask_storeu_ps(dx + i, m, _mm512_mul_ps(_mm512_maskz_loadu_ps(m, dy + i), d));
  }
}

__attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,fma"))) void f32_geglu_avx512(
    const float* x, float* y, int64_t rows, int64_t h) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* a = x + r * 2 * h;
    const float* g = a + h;
    float* o = y + r * h;
    for (int64_t i = 0; i < h; i += 16) {
      const __mmask16 m = tail_mask(h - i);
      const __m512 gv = fwd(Activation::kGelu, _mm512_maskz_loadu_ps(m, g + i));
      _mm512_mask_storeu_ps(o + i, m, _mm512_mul_ps(_mm512_maskz_loadu_ps(m, a + i), gv));
    }
  }
}

__attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,fma"))) void f32_geglu_vjp_avx512(
    const float* x, const float* dy, float* dx, int64_t rows, int64_t h) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* a = x + r * 2 * h;
    const float* g = a + h;
    const float* d = dy + r * h;
    float* da = dx + r * 2 * h;
    float* dg = da + h;
    for (int64_t i = 0; i < h; i += 16) {
      const __mmask16 m = tail_mask(h - i);
      const __m512 gv = _mm512_maskz_loadu_ps(m, g + i);
      const __m512 dv = _mm512_maskz_loadu_ps(m, d + i);
      _mm512_mask_storeu_ps(da + i, m, _mm512_mul_ps(dv, fwd(Activation::kGelu, gv)));
      _mm512_mask_storeu_ps(dg + i, m,
                            _mm512_mul_ps(_mm512_mul_ps(dv, _mm512_maskz_loadu_ps(m, a + i)),
                                          deriv(Activation::kGelu, gv)));
    }
  }
}

}  // namespace grasprt::kernels::x86

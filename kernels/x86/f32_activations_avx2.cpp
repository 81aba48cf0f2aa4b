// AVX2 activations: 8 lanes, masked loads/stores for the tail.
#include "kernels/x86/activations_x86.hpp"
#include "kernels/x86/vec_math_avx2.hpp"

namespace grasprt::kernels::x86 {
namespace {

constexpr float kSqrt1_2 = 0.70710678118654752f;
constexpr float kInvSqrt2Pi = 0.39894228040143268f;
constexpr float kSqrt2OverPi = 0.79788456080286536f;

GRASPRT_AVX2 __m256 fwd(Activation a, __m256 x) {
  const __m256 half = _mm256_set1_ps(0.5f), one = _mm256_set1_ps(1.0f);
  switch (a) {
    case Activation::kSilu:
      return _mm256_mul_ps(x, sigmoid256(x));
    case Activation::kGelu:
      return _mm256_mul_ps(_mm256_mul_ps(half, x),
                           _mm256_add_ps(one, erf256(_mm256_mul_ps(x, _mm256_set1_ps(kSqrt1_2)))));
    case Activation::kGeluTanh: {
      const __m256 x3 = _mm256_mul_ps(_mm256_mul_ps(x, x), x);
      const __m256 u = _mm256_mul_ps(_mm256_set1_ps(2 * kSqrt2OverPi),
                                     _mm256_fmadd_ps(_mm256_set1_ps(0.044715f), x3, x));
      return _mm256_mul_ps(x, sigmoid256(u));  // (1 + tanh v)/2 = sigmoid(2v): no cancellation
    }
    case Activation::kQuickGelu:
      return _mm256_mul_ps(x, sigmoid256(_mm256_mul_ps(_mm256_set1_ps(1.702f), x)));
  }
  return x;
}

GRASPRT_AVX2 __m256 deriv(Activation a, __m256 x) {
  const __m256 half = _mm256_set1_ps(0.5f), one = _mm256_set1_ps(1.0f);
  switch (a) {
    case Activation::kSilu: {
      const __m256 s = sigmoid256(x);
      return _mm256_mul_ps(s, _mm256_fmadd_ps(x, _mm256_sub_ps(one, s), one));
    }
    case Activation::kGelu: {
      const __m256 cdf = _mm256_mul_ps(
          half, _mm256_add_ps(one, erf256(_mm256_mul_ps(x, _mm256_set1_ps(kSqrt1_2)))));
      const __m256 pdf =
          _mm256_mul_ps(_mm256_set1_ps(kInvSqrt2Pi),
                        exp256(_mm256_mul_ps(_mm256_set1_ps(-0.5f), _mm256_mul_ps(x, x))));
      return _mm256_fmadd_ps(x, pdf, cdf);
    }
    case Activation::kGeluTanh: {
      const __m256 x2 = _mm256_mul_ps(x, x);
      const __m256 u =
          _mm256_mul_ps(_mm256_set1_ps(2 * kSqrt2OverPi),
                        _mm256_fmadd_ps(_mm256_mul_ps(_mm256_set1_ps(0.044715f), x2), x, x));
      const __m256 s = sigmoid256(u);
      const __m256 du = _mm256_mul_ps(_mm256_set1_ps(2 * kSqrt2OverPi),
                                      _mm256_fmadd_ps(_mm256_set1_ps(3 * 0.044715f), x2, one));
      // d/dx x s(2v) = s + x s (1 - s) 2v'
      return _mm256_fmadd_ps(_mm256_mul_ps(_mm256_mul_ps(x, s), _mm256_sub_ps(one, s)), du, s);
    }
    case Activation::kQuickGelu: {
      const __m256 k = _mm256_set1_ps(1.702f);
      const __m256 s = sigmoid256(_mm256_mul_ps(k, x));
      return _mm256_mul_ps(s, _mm256_fmadd_ps(_mm256_mul_ps(k, x), _mm256_sub_ps(one, s), one));
    }
  }
  return x;
}

__attribute__((target("avx2,fma"))) __m256i tail_mask(int64_t left) {
  const int k = left >= 8 ? 8 : static_cast<int>(left);
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(k), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
}

}  // namespace

__attribute__((target("avx2,fma"))) void f32_activation_avx2(Activation act, const float* x,
                                                             float* y, int64_t n) {
  for (int64_t i = 0; i < n; i += 8) {
    const __m256i m = tail_mask(n - i);
    _mm256_maskstore_ps(y + i, m, fwd(act, _mm256_maskload_ps(x + i, m)));
  }
}

__attribute__((target("avx2,fma"))) void f32_activation_vjp_avx2(Activation act, const float* x,
                                                                 const float* dy, float* dx,
                                                                 int64_t n) {
  for (int64_t i = 0; i < n; i += 8) {
    const __m256i m = tail_mask(n - i);
    const __m256 d = deriv(act, _mm256_maskload_ps(x + i, m));
    _mm256_maskstore_ps(dx + i, m, _mm256_mul_ps(_mm256_maskload_ps(dy + i, m), d));
  }
}

__attribute__((target("avx2,fma"))) void f32_geglu_avx2(const float* x, float* y, int64_t rows,
                                                        int64_t h) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* a = x + r * 2 * h;
    const float* g = a + h;
    float* o = y + r * h;
    for (int64_t i = 0; i < h; i += 8) {
      const __m256i m = tail_mask(h - i);
      const __m256 gv = fwd(Activation::kGelu, _mm256_maskload_ps(g + i, m));
      _mm256_maskstore_ps(o + i, m, _mm256_mul_ps(_mm256_maskload_ps(a + i, m), gv));
    }
  }
}

__attribute__((target("avx2,fma"))) void f32_geglu_vjp_avx2(const float* x, const float* dy,
                                                            float* dx, int64_t rows, int64_t h) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* a = x + r * 2 * h;
    const float* g = a + h;
    const float* d = dy + r * h;
    float* da = dx + r * 2 * h;
    float* dg = da + h;
    for (int64_t i = 0; i < h; i += 8) {
      const __m256i m = tail_mask(h - i);
      const __m256 gv = _mm256_maskload_ps(g + i, m);
      const __m256 dv = _mm256_maskload_ps(d + i, m);
      _mm256_maskstore_ps(da + i, m, _mm256_mul_ps(dv, fwd(Activation::kGelu, gv)));
      _mm256_maskstore_ps(dg + i, m,
                          _mm256_mul_ps(_mm256_mul_ps(dv, _mm256_maskload_ps(a + i, m)),
                                        deriv(Activation::kGelu, gv)));
    }
  }
}

}  // namespace grasprt::kernels::x86

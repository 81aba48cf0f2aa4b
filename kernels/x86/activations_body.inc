// Activation kernels (SiLU, GELU erf/tanh, quick-GELU, GEGLU) written once
// over `Simd` (simd_avx512.hpp or simd_avx2.hpp) and compiled per ISA by
// f32_activations_<isa>.cpp. Each works on a contiguous range (one thread
// chunk); the tail is one masked vector, no scalar remainder loop.

namespace {

constexpr float kSqrt1_2 = 0.70710678118654752f;
constexpr float kInvSqrt2Pi = 0.39894228040143268f;
constexpr float kSqrt2OverPi = 0.79788456080286536f;

inline Simd::V act_fwd(Activation a, Simd::V x) {
  switch (a) {
    case Activation::kSilu:
      return Simd::mul(x, Simd::sigmoid(x));
    case Activation::kGelu: {
      const Simd::V hx = Simd::mul(Simd::set1(0.5f), x);
      return Simd::fmadd(hx, Simd::erf(Simd::mul(x, Simd::set1(kSqrt1_2))), hx);
    }
    case Activation::kGeluTanh: {
      const Simd::V x3 = Simd::mul(Simd::mul(x, x), x);
      const Simd::V u =
          Simd::mul(Simd::set1(2 * kSqrt2OverPi), Simd::fmadd(Simd::set1(0.044715f), x3, x));
      return Simd::mul(x, Simd::sigmoid(u));  // (1 + tanh v)/2 = sigmoid(2v): no cancellation
    }
    case Activation::kQuickGelu:
      return Simd::mul(x, Simd::sigmoid(Simd::mul(Simd::set1(1.702f), x)));
  }
  return x;
}

inline Simd::V act_deriv(Activation a, Simd::V x) {
  const Simd::V one = Simd::set1(1.0f);
  switch (a) {
    case Activation::kSilu: {
      const Simd::V s = Simd::sigmoid(x);
      return Simd::mul(s, Simd::fmadd(x, Simd::sub(one, s), one));
    }
    case Activation::kGelu: {
      const Simd::V cdf = Simd::mul(Simd::set1(0.5f),
                                    Simd::add(one, Simd::erf(Simd::mul(x, Simd::set1(kSqrt1_2)))));
      const Simd::V pdf = Simd::mul(Simd::set1(kInvSqrt2Pi),
                                    Simd::exp(Simd::mul(Simd::set1(-0.5f), Simd::mul(x, x))));
      return Simd::fmadd(x, pdf, cdf);
    }
    case Activation::kGeluTanh: {
      const Simd::V x2 = Simd::mul(x, x);
      const Simd::V u = Simd::mul(Simd::set1(2 * kSqrt2OverPi),
                                  Simd::fmadd(Simd::mul(Simd::set1(0.044715f), x2), x, x));
      const Simd::V s = Simd::sigmoid(u);
      const Simd::V du =
          Simd::mul(Simd::set1(2 * kSqrt2OverPi), Simd::fmadd(Simd::set1(3 * 0.044715f), x2, one));
      // d/dx x s(2v) = s + x s (1 - s) 2v'
      return Simd::fmadd(Simd::mul(Simd::mul(x, s), Simd::sub(one, s)), du, s);
    }
    case Activation::kQuickGelu: {
      const Simd::V kx = Simd::mul(Simd::set1(1.702f), x);
      const Simd::V s = Simd::sigmoid(kx);
      return Simd::mul(s, Simd::fmadd(kx, Simd::sub(one, s), one));
    }
  }
  return x;
}

// The switch is hoisted out of the element loop: one loop per activation.
template <Activation A>
void fwd_span(const float* x, float* y, int64_t n) {
  constexpr int W = Simd::kW;
  int64_t i = 0;
  for (; i + W <= n; i += W) Simd::store(y + i, act_fwd(A, Simd::load(x + i)));
  if (i < n) Simd::store(y + i, act_fwd(A, Simd::load(x + i, n - i)), n - i);
}

template <Activation A>
void vjp_span(const float* x, const float* dy, float* dx, int64_t n) {
  constexpr int W = Simd::kW;
  int64_t i = 0;
  for (; i + W <= n; i += W)
    Simd::store(dx + i, Simd::mul(Simd::load(dy + i), act_deriv(A, Simd::load(x + i))));
  if (i < n)
    Simd::store(dx + i,
                Simd::mul(Simd::load(dy + i, n - i), act_deriv(A, Simd::load(x + i, n - i))),
                n - i);
}

}  // namespace

void f32_activation(Activation act, const float* x, float* y, int64_t n) {
  switch (act) {
    case Activation::kSilu:
      return fwd_span<Activation::kSilu>(x, y, n);
    case Activation::kGelu:
      return fwd_span<Activation::kGelu>(x, y, n);
    case Activation::kGeluTanh:
      return fwd_span<Activation::kGeluTanh>(x, y, n);
    case Activation::kQuickGelu:
      return fwd_span<Activation::kQuickGelu>(x, y, n);
  }
}

void f32_activation_vjp(Activation act, const float* x, const float* dy, float* dx, int64_t n) {
  switch (act) {
    case Activation::kSilu:
      return vjp_span<Activation::kSilu>(x, dy, dx, n);
    case Activation::kGelu:
      return vjp_span<Activation::kGelu>(x, dy, dx, n);
    case Activation::kGeluTanh:
      return vjp_span<Activation::kGeluTanh>(x, dy, dx, n);
    case Activation::kQuickGelu:
      return vjp_span<Activation::kQuickGelu>(x, dy, dx, n);
  }
}

void f32_geglu(const float* x, float* y, int64_t rows, int64_t h) {
  constexpr int W = Simd::kW;
  for (int64_t r = 0; r < rows; ++r) {
    const float* a = x + r * 2 * h;
    const float* g = a + h;
    float* o = y + r * h;
    for (int64_t i = 0; i < h; i += W) {
      const int64_t left = std::min<int64_t>(W, h - i);
      const Simd::V gv = act_fwd(Activation::kGelu, Simd::load(g + i, left));
      Simd::store(o + i, Simd::mul(Simd::load(a + i, left), gv), left);
    }
  }
}

void f32_geglu_vjp(const float* x, const float* dy, float* dx, int64_t rows, int64_t h) {
  constexpr int W = Simd::kW;
  for (int64_t r = 0; r < rows; ++r) {
    const float* a = x + r * 2 * h;
    const float* g = a + h;
    const float* d = dy + r * h;
    float* da = dx + r * 2 * h;
    float* dg = da + h;
    for (int64_t i = 0; i < h; i += W) {
      const int64_t left = std::min<int64_t>(W, h - i);
      const Simd::V gv = Simd::load(g + i, left), dv = Simd::load(d + i, left);
      Simd::store(da + i, Simd::mul(dv, act_fwd(Activation::kGelu, gv)), left);
      Simd::store(dg + i,
                  Simd::mul(Simd::mul(dv, Simd::load(a + i, left)), act_deriv(Activation::kGelu, gv)),
                  left);
    }
  }
}

// Activation kernels (SiLU, GELU erf/tanh, quick-GELU, GEGLU) written once
// over `Simd` (simd_avx512.hpp or simd_avx2.hpp) and compiled per ISA by
// f32_activations_<isa>.cpp. Each works on a contiguous range (one thread
// chunk); the tail is one masked vector, no scalar remainder loop.

namespace {

constexpr float kSqrt1_2 = 0.70710678118654752f;
constexpr float kInvSqrt2Pi = 0.39894228040143268f;
constexpr float kSqrt2OverPi = 0.79788456080286536f;
constexpr float kNegHalfLog2e = -0.72134752044448170f;  // -log2(e) / 2

// Phi(x) = (1 + erf(x / sqrt 2)) / 2, the normal CDF: GELU(x) = x Phi(x).
inline Simd::V gelu_cdf(Simd::V x) {
  const Simd::V h = Simd::set1(0.5f);
  return Simd::fmadd(h, Simd::erf(Simd::mul(x, Simd::set1(kSqrt1_2))), h);
}

// GELU'(x) = Phi(x) + x phi(x) given Phi(x) (shared with the forward value
// in GEGLU's VJP), phi(x) = e^(-x^2/2) / sqrt(2 pi) as 2^(x^2 (-log2 e / 2))
// with 1/sqrt(2 pi) folded into exp2's coefficients: 9 vector ops instead of
// exp's 13 plus a multiply. The rounding of the exponent costs |t| 6e-8
// relative on phi, t = x^2 0.72: ~1e-6 at |x| = 4, where x phi(x) < 6e-4;
// below ~-103 the exponent underflows phi to 0 (|x| > 12: phi < 1e-32).
inline Simd::V gelu_deriv_from_cdf(Simd::V x, Simd::V cdf) {
  const Simd::V t = Simd::mul(Simd::mul(x, x), Simd::set1(kNegHalfLog2e));
  return Simd::fmadd(x, exp2_scaled(t, kInvSqrt2Pi), cdf);
}

// Output stores of the spans: with kStream, non-temporal for full vectors at
// 64-byte-aligned addresses (outputs far larger than the caches: no read for
// ownership of y's lines, a third of a map's memory traffic), plain stores
// elsewhere; the alignment test is a predictable branch.
template <bool kStream>
inline void store_out(float* p, Simd::V v) {
  if (kStream && reinterpret_cast<uintptr_t>(p) % 64 == 0)
    Simd::store_stream(p, v);
  else
    Simd::store(p, v);
}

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
    case Activation::kGelu:
      return gelu_deriv_from_cdf(x, gelu_cdf(x));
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
template <Activation A, bool kStream>
void fwd_span(const float* x, float* y, int64_t n) {
  constexpr int W = Simd::kW;
  int64_t i = 0;
  for (; i + W <= n; i += W) store_out<kStream>(y + i, act_fwd(A, Simd::load(x + i)));
  if (i < n) Simd::store(y + i, act_fwd(A, Simd::load(x + i, n - i)), n - i);
}

// Software prefetch distance of the VJP spans (floats: 2 KiB, as the norms'
// passes; 8 KiB for the streamed, DRAM-sized spans): their two input streams
// plus the output ran below the forward's bandwidth (GELU VAE: 50 vs 67 GB/s,
// GEGLU 1024 x 1280 from L3). Measured in session 7 (docs/kernels-ops.md).
constexpr int64_t kVjpPrefetchAhead = 512;

template <Activation A, bool kStream>
void vjp_span(const float* x, const float* dy, float* dx, int64_t n) {
  constexpr int W = Simd::kW;
  constexpr int64_t ahead = kStream ? 4 * kVjpPrefetchAhead : kVjpPrefetchAhead;
  int64_t i = 0;
  for (; i + W <= n; i += W) {
    __builtin_prefetch(x + i + ahead);
    __builtin_prefetch(dy + i + ahead);
    store_out<kStream>(dx + i, Simd::mul(Simd::load(dy + i), act_deriv(A, Simd::load(x + i))));
  }
  if (i < n)
    Simd::store(dx + i,
                Simd::mul(Simd::load(dy + i, n - i), act_deriv(A, Simd::load(x + i, n - i))),
                n - i);
}

template <Activation A>
void fwd_dispatch(const float* x, float* y, int64_t n, bool stream) {
  if (stream) {
    fwd_span<A, true>(x, y, n);
    Simd::store_fence();
  } else {
    fwd_span<A, false>(x, y, n);
  }
}
template <Activation A>
void vjp_dispatch(const float* x, const float* dy, float* dx, int64_t n, bool stream) {
  if (stream) {
    vjp_span<A, true>(x, dy, dx, n);
    Simd::store_fence();
  } else {
    vjp_span<A, false>(x, dy, dx, n);
  }
}

}  // namespace

void f32_activation(Activation act, const float* x, float* y, int64_t n, bool stream) {
  switch (act) {
    case Activation::kSilu:
      return fwd_dispatch<Activation::kSilu>(x, y, n, stream);
    case Activation::kGelu:
      return fwd_dispatch<Activation::kGelu>(x, y, n, stream);
    case Activation::kGeluTanh:
      return fwd_dispatch<Activation::kGeluTanh>(x, y, n, stream);
    case Activation::kQuickGelu:
      return fwd_dispatch<Activation::kQuickGelu>(x, y, n, stream);
  }
}

void f32_activation_vjp(Activation act, const float* x, const float* dy, float* dx, int64_t n,
                        bool stream) {
  switch (act) {
    case Activation::kSilu:
      return vjp_dispatch<Activation::kSilu>(x, dy, dx, n, stream);
    case Activation::kGelu:
      return vjp_dispatch<Activation::kGelu>(x, dy, dx, n, stream);
    case Activation::kGeluTanh:
      return vjp_dispatch<Activation::kGeluTanh>(x, dy, dx, n, stream);
    case Activation::kQuickGelu:
      return vjp_dispatch<Activation::kQuickGelu>(x, dy, dx, n, stream);
  }
}

namespace {

template <bool kStream>
void geglu_rows_span(const float* x, float* y, int64_t rows, int64_t h) {
  constexpr int W = Simd::kW;
  for (int64_t r = 0; r < rows; ++r) {
    const float* a = x + r * 2 * h;
    const float* g = a + h;
    float* o = y + r * h;
    int64_t i = 0;
    for (; i + W <= h; i += W)
      store_out<kStream>(o + i, Simd::mul(Simd::load(a + i),
                                          act_fwd(Activation::kGelu, Simd::load(g + i))));
    if (i < h) {
      const int64_t left = h - i;
      const Simd::V gv = act_fwd(Activation::kGelu, Simd::load(g + i, left));
      Simd::store(o + i, Simd::mul(Simd::load(a + i, left), gv), left);
    }
  }
}

// One GELU CDF per gate element serves both halves: da = dy gelu(g) =
// dy g Phi(g), dg = dy a gelu'(g) = dy a (Phi(g) + g phi(g)).
template <bool kStream>
void geglu_vjp_rows_span(const float* x, const float* dy, float* dx, int64_t rows, int64_t h) {
  constexpr int W = Simd::kW;
  for (int64_t r = 0; r < rows; ++r) {
    const float* a = x + r * 2 * h;
    const float* g = a + h;
    const float* d = dy + r * h;
    float* da = dx + r * 2 * h;
    float* dg = da + h;
    for (int64_t i = 0; i < h; i += W) {
      const int64_t left = std::min<int64_t>(W, h - i);
      const bool full = left == W;
      // prefetches past the row's end touch the next row (or at most 2 KiB
      // past the buffer: a prefetch never faults)
      __builtin_prefetch(a + i + kVjpPrefetchAhead);
      __builtin_prefetch(g + i + kVjpPrefetchAhead);
      __builtin_prefetch(d + i + kVjpPrefetchAhead);
      const Simd::V gv = full ? Simd::load(g + i) : Simd::load(g + i, left);
      const Simd::V dv = full ? Simd::load(d + i) : Simd::load(d + i, left);
      const Simd::V av = full ? Simd::load(a + i) : Simd::load(a + i, left);
      const Simd::V cdf = gelu_cdf(gv);
      const Simd::V va = Simd::mul(dv, Simd::mul(gv, cdf));
      const Simd::V vg = Simd::mul(Simd::mul(dv, av), gelu_deriv_from_cdf(gv, cdf));
      if (full) {
        store_out<kStream>(da + i, va);
        store_out<kStream>(dg + i, vg);
      } else {
        Simd::store(da + i, va, left);
        Simd::store(dg + i, vg, left);
      }
    }
  }
}

}  // namespace

void f32_geglu(const float* x, float* y, int64_t rows, int64_t h, bool stream) {
  if (stream) {
    geglu_rows_span<true>(x, y, rows, h);
    Simd::store_fence();
  } else {
    geglu_rows_span<false>(x, y, rows, h);
  }
}

void f32_geglu_vjp(const float* x, const float* dy, float* dx, int64_t rows, int64_t h,
                   bool stream) {
  if (stream) {
    geglu_vjp_rows_span<true>(x, dy, dx, rows, h);
    Simd::store_fence();
  } else {
    geglu_vjp_rows_span<false>(x, dy, dx, rows, h);
  }
}

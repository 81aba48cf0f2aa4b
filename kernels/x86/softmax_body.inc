// Softmax row kernels over `Simd`, compiled per ISA by f32_softmax_<isa>.cpp.

void softmax_rows(const float* x, float* y, int64_t r0, int64_t r1, int64_t n, float scale) {
  constexpr int W = Simd::kW;
  const Simd::V sv = Simd::set1(scale);
  for (int64_t r = r0; r < r1; ++r) {
    const float* xr = x + r * n;
    float* yr = y + r * n;
    Simd::V mx = Simd::set1(-__builtin_inff());
    int64_t i = 0;
    for (; i + W <= n; i += W) mx = Simd::max(mx, Simd::mul(Simd::load(xr + i), sv));
    if (i < n) mx = Simd::max(mx, Simd::mul(Simd::load_fill(xr + i, n - i, -__builtin_inff()), sv));
    // A NaN input needs no scan: exp(NaN - m) makes the sum, and so every
    // output of the row, NaN, whatever the max came out as.
    const Simd::V mv = Simd::set1(Simd::hmax(mx));
    Simd::V acc = Simd::zero();
    for (i = 0; i + W <= n; i += W) {
      const Simd::V e = Simd::exp(Simd::fmsub(Simd::load(xr + i), sv, mv));
      acc = Simd::add(acc, e);
      Simd::store(yr + i, e);
    }
    if (i < n) {
      // lanes past the end load -inf: exp gives 0 there, so the sum is exact
      const Simd::V e =
          Simd::exp(Simd::fmsub(Simd::load_fill(xr + i, n - i, -__builtin_inff()), sv, mv));
      acc = Simd::add(acc, e);
      Simd::store(yr + i, e, n - i);
    }
    const Simd::V inv = Simd::set1(1.0f / Simd::hsum(acc));
    for (i = 0; i + W <= n; i += W) Simd::store(yr + i, Simd::mul(Simd::load(yr + i), inv));
    if (i < n) Simd::store(yr + i, Simd::mul(Simd::load(yr + i, n - i), inv), n - i);
  }
}

void softmax_rows_vjp(const float* y, const float* dy, float* dx, int64_t r0, int64_t r1, int64_t n, float scale) {
  constexpr int W = Simd::kW;
  for (int64_t r = r0; r < r1; ++r) {
    const float* yr = y + r * n;
    const float* gr = dy + r * n;
    float* dr = dx + r * n;
    Simd::V acc = Simd::zero();
    for (int64_t i = 0; i < n; i += W) acc = Simd::fmadd(Simd::load(yr + i, n - i), Simd::load(gr + i, n - i), acc);
    const Simd::V dot = Simd::set1(Simd::hsum(acc));
    const Simd::V sv = Simd::set1(scale);
    for (int64_t i = 0; i < n; i += W) {
      const int64_t left = std::min<int64_t>(W, n - i);
      const Simd::V v = Simd::mul(sv, Simd::mul(Simd::load(yr + i, left), Simd::sub(Simd::load(gr + i, left), dot)));
      Simd::store(dr + i, v, left);
    }
  }
}

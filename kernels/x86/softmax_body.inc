// Softmax row kernels over `Simd`, compiled per ISA by f32_softmax_<isa>.cpp.

namespace {

// A row of NV vectors (the last one partial: n - (NV-1) W lanes) kept in
// registers: one load, max, exp, sum, scale, one store. Short rows (CLIP's
// 77 tokens) spend most of their time in the two horizontal reductions, so
// rows are done in pairs to overlap one row's reductions with the other's.
template <int NV>
inline void softmax_rows_reg(const float* x, float* y, int64_t r0, int64_t r1, int64_t n, float scale) {
  constexpr int W = Simd::kW;
  const int64_t tail = n - (NV - 1) * W;  // 1..W lanes in the last vector
  const Simd::V sv = Simd::set1(scale);
  int64_t r = r0;
  // pairs only while both rows fit the 32 (AVX-512) / 16 (AVX2) registers
  for (; NV * Simd::kW <= 128 && NV <= 8 && r + 2 <= r1; r += 2) {
    Simd::V a[NV], b[NV];
    const float* xa = x + r * n;
    const float* xb = xa + n;
#pragma GCC unroll 16
    for (int k = 0; k + 1 < NV; ++k) {
      a[k] = Simd::mul(Simd::load(xa + k * W), sv);
      b[k] = Simd::mul(Simd::load(xb + k * W), sv);
    }
    a[NV - 1] = Simd::mul(Simd::load_fill(xa + (NV - 1) * W, tail, -__builtin_inff()), sv);
    b[NV - 1] = Simd::mul(Simd::load_fill(xb + (NV - 1) * W, tail, -__builtin_inff()), sv);
    Simd::V ma = a[0], mb = b[0];
#pragma GCC unroll 16
    for (int k = 1; k < NV; ++k) {
      ma = Simd::max(ma, a[k]);
      mb = Simd::max(mb, b[k]);
    }
    // A NaN input needs no scan: exp(NaN - m) makes the sum, and so every
    // output of the row, NaN, whatever the max came out as.
    const Simd::V mva = Simd::set1(Simd::hmax(ma)), mvb = Simd::set1(Simd::hmax(mb));
    Simd::V sa = Simd::zero(), sb = Simd::zero();
#pragma GCC unroll 16
    for (int k = 0; k < NV; ++k) {
      // lanes past the end hold -inf: exp gives 0 there, so the sum is exact
      a[k] = Simd::exp(Simd::sub(a[k], mva));
      b[k] = Simd::exp(Simd::sub(b[k], mvb));
      sa = Simd::add(sa, a[k]);
      sb = Simd::add(sb, b[k]);
    }
    const Simd::V ia = Simd::set1(1.0f / Simd::hsum(sa)), ib = Simd::set1(1.0f / Simd::hsum(sb));
    float* ya = y + r * n;
    float* yb = ya + n;
#pragma GCC unroll 16
    for (int k = 0; k + 1 < NV; ++k) {
      Simd::store(ya + k * W, Simd::mul(a[k], ia));
      Simd::store(yb + k * W, Simd::mul(b[k], ib));
    }
    Simd::store(ya + (NV - 1) * W, Simd::mul(a[NV - 1], ia), tail);
    Simd::store(yb + (NV - 1) * W, Simd::mul(b[NV - 1], ib), tail);
  }
  for (; r < r1; ++r) {
    Simd::V a[NV];
    const float* xa = x + r * n;
#pragma GCC unroll 16
    for (int k = 0; k + 1 < NV; ++k) a[k] = Simd::mul(Simd::load(xa + k * W), sv);
    a[NV - 1] = Simd::mul(Simd::load_fill(xa + (NV - 1) * W, tail, -__builtin_inff()), sv);
    Simd::V ma = a[0];
#pragma GCC unroll 16
    for (int k = 1; k < NV; ++k) ma = Simd::max(ma, a[k]);
    const Simd::V mva = Simd::set1(Simd::hmax(ma));
    Simd::V sa = Simd::zero();
#pragma GCC unroll 16
    for (int k = 0; k < NV; ++k) {
      a[k] = Simd::exp(Simd::sub(a[k], mva));
      sa = Simd::add(sa, a[k]);
    }
    const Simd::V ia = Simd::set1(1.0f / Simd::hsum(sa));
    float* ya = y + r * n;
#pragma GCC unroll 16
    for (int k = 0; k + 1 < NV; ++k) Simd::store(ya + k * W, Simd::mul(a[k], ia));
    Simd::store(ya + (NV - 1) * W, Simd::mul(a[NV - 1], ia), tail);
  }
}

// Rows of any length: max pass, exp pass (stored), scale pass.
inline void softmax_rows_long(const float* x, float* y, int64_t r0, int64_t r1, int64_t n, float scale) {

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

}  // namespace

void softmax_rows(const float* x, float* y, int64_t r0, int64_t r1, int64_t n, float scale) {
  constexpr int W = Simd::kW;
  // rows of up to 8 vectors (128 floats with AVX-512, 64 with AVX2) in
  // registers, in pairs
  switch ((n + W - 1) / W) {
    case 1: return softmax_rows_reg<1>(x, y, r0, r1, n, scale);
    case 2: return softmax_rows_reg<2>(x, y, r0, r1, n, scale);
    case 3: return softmax_rows_reg<3>(x, y, r0, r1, n, scale);
    case 4: return softmax_rows_reg<4>(x, y, r0, r1, n, scale);
    case 5: return softmax_rows_reg<5>(x, y, r0, r1, n, scale);
    case 6: return softmax_rows_reg<6>(x, y, r0, r1, n, scale);
    case 7: return softmax_rows_reg<7>(x, y, r0, r1, n, scale);
    case 8: return softmax_rows_reg<8>(x, y, r0, r1, n, scale);
    default: break;
  }
  // single rows of up to 16 vectors (256 floats: SD's 16x16 attention rows)
  if constexpr (W == 16) switch ((n + W - 1) / W) {
      case 9: return softmax_rows_reg<9>(x, y, r0, r1, n, scale);
      case 10: return softmax_rows_reg<10>(x, y, r0, r1, n, scale);
      case 11: return softmax_rows_reg<11>(x, y, r0, r1, n, scale);
      case 12: return softmax_rows_reg<12>(x, y, r0, r1, n, scale);
      case 13: return softmax_rows_reg<13>(x, y, r0, r1, n, scale);
      case 14: return softmax_rows_reg<14>(x, y, r0, r1, n, scale);
      case 15: return softmax_rows_reg<15>(x, y, r0, r1, n, scale);
      case 16: return softmax_rows_reg<16>(x, y, r0, r1, n, scale);
      default: break;
    }
  softmax_rows_long(x, y, r0, r1, n, scale);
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

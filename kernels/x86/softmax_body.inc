// Softmax row kernels over `Simd`, compiled per ISA by f32_softmax_<isa>.cpp.

namespace {

// A row of NV vectors (the last one partial: n - (NV-1) W lanes) kept in
// registers: one load, max, exp, sum, scale, one store. Short rows (CLIP's
// 77 tokens) spend most of their time in the two horizontal reductions, so
// rows are done in pairs to overlap one row's reductions with the other's.
// kExp2 (AVX-512): log2 e folded into the scale and exp taken as S::exp2,
// as in softmax_rows4_reg below.
template <bool kExp2, typename S = Simd>
inline typename S::V exp_or_exp2(typename S::V v) {
  if constexpr (kExp2) return S::exp2(v);
  else return S::exp(v);
}

template <int NV, bool kExp2 = false>
inline void softmax_rows_reg(const float* x, float* y, int64_t r0, int64_t r1, int64_t n, float scale) {
  constexpr int W = Simd::kW;
  const int64_t tail = n - (NV - 1) * W;  // 1..W lanes in the last vector
  const Simd::V sv =
      Simd::set1(kExp2 ? static_cast<float>(static_cast<double>(scale) * 1.4426950408889634) : scale);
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
      a[k] = exp_or_exp2<kExp2>(Simd::sub(a[k], mva));
      b[k] = exp_or_exp2<kExp2>(Simd::sub(b[k], mvb));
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
      a[k] = exp_or_exp2<kExp2>(Simd::sub(a[k], mva));
      sa = Simd::add(sa, a[k]);
    }
    const Simd::V ia = Simd::set1(1.0f / Simd::hsum(sa));
    float* ya = y + r * n;
#pragma GCC unroll 16
    for (int k = 0; k + 1 < NV; ++k) Simd::store(ya + k * W, Simd::mul(a[k], ia));
    Simd::store(ya + (NV - 1) * W, Simd::mul(a[NV - 1], ia), tail);
  }
}

// AVX-512 rows of up to 5 vectors (n <= 80: CLIP's 77 tokens), four at a
// time: the per-row horizontal max and sum, which dominated such short rows,
// become one 4-row reduction each (S::hmax4 / hsum4), and 1/sum one vector
// divide for the four. exp as 2^t: log2 e is folded into the scale, so
// t - max(t) goes straight into exp2 (no range reduction by ln 2). Rows past
// r1 in the last block repeat row r1 - 1 and are not stored, so every row
// sees the same operation order wherever it falls (S: dependent, so the
// AVX2 build never looks these members up).
template <int NV, typename S = Simd>
inline void softmax_rows4_reg(const float* x, float* y, int64_t r0, int64_t r1, int64_t n, float scale) {
  using V = typename S::V;
  constexpr int W = S::kW;
  const int64_t tail = n - (NV - 1) * W;  // 1..W lanes in the last vector
  const V sv = S::set1(static_cast<float>(static_cast<double>(scale) * 1.4426950408889634));
  const float ninf = -__builtin_inff();
  for (int64_t rb = r0; rb < r1; rb += 4) {
    V v[4][NV], mx[4], sm[4];
#pragma GCC unroll 4
    for (int j = 0; j < 4; ++j) {
      const float* xr = x + std::min<int64_t>(rb + j, r1 - 1) * n;
#pragma GCC unroll 16
      for (int k = 0; k + 1 < NV; ++k) v[j][k] = S::mul(S::load(xr + k * W), sv);
      // lanes past the end hold -inf (exp2 gives 0 there), whatever the sign of scale
      v[j][NV - 1] = S::mul_fill(S::load(xr + (NV - 1) * W, tail), sv, tail, ninf);
      mx[j] = v[j][0];
#pragma GCC unroll 16
      for (int k = 1; k < NV; ++k) mx[j] = S::max(mx[j], v[j][k]);
    }
    // A NaN input needs no scan: 2^(NaN - m) makes the sum, and so every
    // output of the row, NaN, whatever the max came out as.
    const V m4 = S::hmax4(mx[0], mx[1], mx[2], mx[3]);
    const V mb[4] = {S::template bcast4<0>(m4), S::template bcast4<1>(m4), S::template bcast4<2>(m4),
                     S::template bcast4<3>(m4)};
#pragma GCC unroll 4
    for (int j = 0; j < 4; ++j) {
      sm[j] = S::zero();
#pragma GCC unroll 16
      for (int k = 0; k < NV; ++k) {
        v[j][k] = S::exp2(S::sub(v[j][k], mb[j]));
        sm[j] = S::add(sm[j], v[j][k]);
      }
    }
    const V i4 = S::div(S::set1(1.0f), S::hsum4(sm[0], sm[1], sm[2], sm[3]));
    const V ib[4] = {S::template bcast4<0>(i4), S::template bcast4<1>(i4), S::template bcast4<2>(i4),
                     S::template bcast4<3>(i4)};
    const int64_t rows = std::min<int64_t>(4, r1 - rb);
#pragma GCC unroll 4
    for (int j = 0; j < 4; ++j) {
      if (j >= rows) break;
      float* yr = y + (rb + j) * n;
#pragma GCC unroll 16
      for (int k = 0; k + 1 < NV; ++k) S::store(yr + k * W, S::mul(v[j][k], ib[j]));
      S::store(yr + (NV - 1) * W, S::mul(v[j][NV - 1], ib[j]), tail);
    }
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
  if constexpr (W == 16) switch ((n + W - 1) / W) {
      case 1: return softmax_rows4_reg<1>(x, y, r0, r1, n, scale);
      case 2: return softmax_rows4_reg<2>(x, y, r0, r1, n, scale);
      case 3: return softmax_rows4_reg<3>(x, y, r0, r1, n, scale);
      case 4: return softmax_rows4_reg<4>(x, y, r0, r1, n, scale);
      case 5: return softmax_rows4_reg<5>(x, y, r0, r1, n, scale);
      default: break;
    }
  switch ((n + W - 1) / W) {
    case 1: return softmax_rows_reg<1, W == 16>(x, y, r0, r1, n, scale);
    case 2: return softmax_rows_reg<2, W == 16>(x, y, r0, r1, n, scale);
    case 3: return softmax_rows_reg<3, W == 16>(x, y, r0, r1, n, scale);
    case 4: return softmax_rows_reg<4, W == 16>(x, y, r0, r1, n, scale);
    case 5: return softmax_rows_reg<5, W == 16>(x, y, r0, r1, n, scale);
    case 6: return softmax_rows_reg<6, W == 16>(x, y, r0, r1, n, scale);
    case 7: return softmax_rows_reg<7, W == 16>(x, y, r0, r1, n, scale);
    case 8: return softmax_rows_reg<8, W == 16>(x, y, r0, r1, n, scale);
    default: break;
  }
  // single rows of up to 16 vectors (256 floats: SD's 16x16 attention rows)
  if constexpr (W == 16) switch ((n + W - 1) / W) {
      case 9: return softmax_rows_reg<9, W == 16>(x, y, r0, r1, n, scale);
      case 10: return softmax_rows_reg<10, W == 16>(x, y, r0, r1, n, scale);
      case 11: return softmax_rows_reg<11, W == 16>(x, y, r0, r1, n, scale);
      case 12: return softmax_rows_reg<12, W == 16>(x, y, r0, r1, n, scale);
      case 13: return softmax_rows_reg<13, W == 16>(x, y, r0, r1, n, scale);
      case 14: return softmax_rows_reg<14, W == 16>(x, y, r0, r1, n, scale);
      case 15: return softmax_rows_reg<15, W == 16>(x, y, r0, r1, n, scale);
      case 16: return softmax_rows_reg<16, W == 16>(x, y, r0, r1, n, scale);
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

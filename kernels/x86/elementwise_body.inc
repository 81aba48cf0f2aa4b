// Binary element-wise spans (add / mul with stride-0 broadcast), copy and
// sum, written once over `Simd` and compiled per ISA by
// f32_elementwise_<isa>.cpp. The tail is one masked vector.

namespace {

// kStream: non-temporal stores for full vectors at 64-byte-aligned
// addresses (no read for ownership of the output's lines), plain elsewhere.
template <bool kStream>
inline void put(float* p, Simd::V v) {
  if (kStream && reinterpret_cast<uintptr_t>(p) % 64 == 0)
    Simd::store_stream(p, v);
  else
    Simd::store(p, v);
}

// a is contiguous; b contiguous (kBVec) or one broadcast value.
template <bool kMul, bool kBVec, bool kStream>
void span(const float* a, const float* b, float* y, int64_t n) {
  constexpr int W = Simd::kW;
  const Simd::V bs = kBVec ? Simd::zero() : Simd::set1(b[0]);
  auto op = [](Simd::V x, Simd::V z) { return kMul ? Simd::mul(x, z) : Simd::add(x, z); };
  int64_t i = 0;
  for (; i + 2 * W <= n; i += 2 * W) {
    const Simd::V b0 = kBVec ? Simd::load(b + i) : bs, b1 = kBVec ? Simd::load(b + i + W) : bs;
    put<kStream>(y + i, op(Simd::load(a + i), b0));
    put<kStream>(y + i + W, op(Simd::load(a + i + W), b1));
  }
  for (; i < n; i += W) {
    const int64_t left = std::min<int64_t>(W, n - i);
    const Simd::V bv = kBVec ? Simd::load(b + i, left) : bs;
    const Simd::V v = op(Simd::load(a + i, left), bv);
    if (left == W) put<kStream>(y + i, v);
    else Simd::store(y + i, v, left);
  }
}

template <bool kStream>
void span_any(BinaryOp op, const float* a, int64_t sa, const float* b, int64_t sb, float* y,
              int64_t n) {
  // both operands commute, so a stride-0 a is swapped into b's place
  if (sa == 0 && sb == 1) {
    const float* t = a;
    a = b;
    b = t;
    sa = 1;
    sb = 0;
  }
  const bool mul = op == BinaryOp::kMul;
  if (sa == 1 && sb == 1) {
    if (mul) span<true, true, kStream>(a, b, y, n);
    else span<false, true, kStream>(a, b, y, n);
  } else if (sa == 1) {
    if (mul) span<true, false, kStream>(a, b, y, n);
    else span<false, false, kStream>(a, b, y, n);
  } else {  // both broadcast: one value
    const float v = mul ? a[0] * b[0] : a[0] + b[0];
    for (int64_t i = 0; i < n; ++i) y[i] = v;
  }
}

}  // namespace

void f32_binary_span(BinaryOp op, const float* a, int64_t sa, const float* b, int64_t sb, float* y,
                     int64_t n, bool stream) {
  if (stream) {
    span_any<true>(op, a, sa, b, sb, y, n);
    Simd::store_fence();
  } else {
    span_any<false>(op, a, sa, b, sb, y, n);
  }
}

void f32_copy(const float* src, float* dst, int64_t n, bool stream) {
  if (!stream) {
    std::memcpy(dst, src, sizeof(float) * static_cast<size_t>(n));
    return;
  }
  constexpr int W = Simd::kW;
  int64_t i = 0;
  for (; i + W <= n; i += W) put<true>(dst + i, Simd::load(src + i));
  if (i < n) Simd::store(dst + i, Simd::load(src + i, n - i), n - i);
  Simd::store_fence();
}

float f32_sum(const float* p, int64_t n) {
  constexpr int W = Simd::kW;
  Simd::V s0 = Simd::zero(), s1 = Simd::zero(), s2 = Simd::zero(), s3 = Simd::zero();
  int64_t i = 0;
  for (; i + 4 * W <= n; i += 4 * W) {
    s0 = Simd::add(s0, Simd::load(p + i));
    s1 = Simd::add(s1, Simd::load(p + i + W));
    s2 = Simd::add(s2, Simd::load(p + i + 2 * W));
    s3 = Simd::add(s3, Simd::load(p + i + 3 * W));
  }
  for (; i < n; i += W) s0 = Simd::add(s0, Simd::load(p + i, std::min<int64_t>(W, n - i)));
  return Simd::hsum(Simd::add(Simd::add(s0, s1), Simd::add(s2, s3)));
}

namespace {

template <bool kStream>
int64_t copy_sum_body(const float* src, float* dst, int64_t n, Simd::V* s) {
  constexpr int W = Simd::kW;
  int64_t i = 0;
  for (; i + 4 * W <= n; i += 4 * W) {
    const Simd::V v0 = Simd::load(src + i), v1 = Simd::load(src + i + W);
    const Simd::V v2 = Simd::load(src + i + 2 * W), v3 = Simd::load(src + i + 3 * W);
    s[0] = Simd::add(s[0], v0);
    s[1] = Simd::add(s[1], v1);
    s[2] = Simd::add(s[2], v2);
    s[3] = Simd::add(s[3], v3);
    put<kStream>(dst + i, v0);
    put<kStream>(dst + i + W, v1);
    put<kStream>(dst + i + 2 * W, v2);
    put<kStream>(dst + i + 3 * W, v3);
  }
  return i;
}

}  // namespace

// f32_copy and f32_sum in one pass: dst = src, returns f32_sum(src, n)'s
// bits (the same accumulators in the same order), so a copying VJP whose
// other operand's gradient is the sum of this span reads src once.
float f32_copy_sum(const float* src, float* dst, int64_t n, bool stream) {
  constexpr int W = Simd::kW;
  Simd::V s[4] = {Simd::zero(), Simd::zero(), Simd::zero(), Simd::zero()};
  int64_t i = stream ? copy_sum_body<true>(src, dst, n, s) : copy_sum_body<false>(src, dst, n, s);
  for (; i < n; i += W) {
    const int64_t left = std::min<int64_t>(W, n - i);
    const Simd::V v = Simd::load(src + i, left);
    s[0] = Simd::add(s[0], v);
    Simd::store(dst + i, v, left);
  }
  if (stream) Simd::store_fence();
  return Simd::hsum(Simd::add(Simd::add(s[0], s[1]), Simd::add(s[2], s[3])));
}

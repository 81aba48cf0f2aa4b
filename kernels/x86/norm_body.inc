// Group/layer-norm row kernels, written once over `Simd` (simd_avx512.hpp or
// simd_avx2.hpp) and compiled per ISA by f32_norm_<isa>.cpp. A row is Cg
// channels x S contiguous elements (group norm: S = H*W; layer norm: Cg = C,
// S = 1); row r uses affine parameters gamma/beta[(r % G) * Cg + c].

namespace {

// Sum of n floats with 4 independent accumulators.
inline float vsum(const float* p, int64_t n) {
  using V = Simd::V;
  constexpr int W = Simd::kW;
  V a0 = Simd::zero(), a1 = Simd::zero(), a2 = Simd::zero(), a3 = Simd::zero();
  int64_t i = 0;
  for (; i + 4 * W <= n; i += 4 * W) {
    a0 = Simd::add(a0, Simd::load(p + i));
    a1 = Simd::add(a1, Simd::load(p + i + W));
    a2 = Simd::add(a2, Simd::load(p + i + 2 * W));
    a3 = Simd::add(a3, Simd::load(p + i + 3 * W));
  }
  for (; i < n; i += W) a0 = Simd::add(a0, Simd::load(p + i, n - i));
  return Simd::hsum(Simd::add(Simd::add(a0, a1), Simd::add(a2, a3)));
}

// Sum of (p[i] - m)^2.
inline float vsumsq_dev(const float* p, int64_t n, float m) {
  using V = Simd::V;
  constexpr int W = Simd::kW;
  const V mv = Simd::set1(m);
  V a0 = Simd::zero(), a1 = Simd::zero();
  int64_t i = 0;
  for (; i + 2 * W <= n; i += 2 * W) {
    const V d0 = Simd::sub(Simd::load(p + i), mv), d1 = Simd::sub(Simd::load(p + i + W), mv);
    a0 = Simd::fmadd(d0, d0, a0);
    a1 = Simd::fmadd(d1, d1, a1);
  }
  for (; i < n; i += W) {
    const int64_t left = n - i;
    // lanes past the end load m, so they add (m - m)^2 = 0
    const V d = Simd::sub(left >= W ? Simd::load(p + i) : Simd::load_fill(p + i, left, m), mv);
    a0 = Simd::fmadd(d, d, a0);
  }
  return Simd::hsum(Simd::add(a0, a1));
}

// Mean and 1/sqrt(var + eps) of a row. Rows up to kStatChunk elements: two
// passes (sum, then squared deviations) over the L1/L2-resident row. Longer
// rows (a VAE group of 4 channels x 256^2 is 1 MiB) are done chunk by chunk,
// each chunk's two passes hitting L1, and the chunks' (mean, M2) merged in
// f64 (Chan et al.): the row is read from memory once instead of twice.
constexpr int64_t kStatChunk = 4096;

inline void row_stats(const float* x, int64_t m, float eps, float* mean, float* rstd) {
  if (m <= kStatChunk) {
    const float mu = vsum(x, m) / static_cast<float>(m);
    const float var = vsumsq_dev(x, m, mu) / static_cast<float>(m);
    *mean = mu;
    *rstd = static_cast<float>(1.0 / std::sqrt(static_cast<double>(var) + static_cast<double>(eps)));
    return;
  }
  double mu = 0, m2 = 0;
  int64_t seen = 0;
  for (int64_t c = 0; c < m; c += kStatChunk) {
    const int64_t len = std::min<int64_t>(kStatChunk, m - c);
    const float mc = vsum(x + c, len) / static_cast<float>(len);
    const double m2c = static_cast<double>(vsumsq_dev(x + c, len, mc));
    const double delta = static_cast<double>(mc) - mu;
    const double tot = static_cast<double>(seen + len);
    mu += delta * static_cast<double>(len) / tot;
    m2 += m2c + delta * delta * static_cast<double>(seen) * static_cast<double>(len) / tot;
    seen += len;
  }
  *mean = static_cast<float>(mu);
  *rstd = static_cast<float>(1.0 / std::sqrt(m2 / static_cast<double>(m) + static_cast<double>(eps)));
}

inline Simd::V silu_v(Simd::V z) { return Simd::mul(z, Simd::sigmoid(z)); }
inline Simd::V silu_grad_v(Simd::V z) {
  const Simd::V s = Simd::sigmoid(z), one = Simd::set1(1.0f);
  return Simd::mul(s, Simd::fmadd(z, Simd::sub(one, s), one));
}

// y = x * a + b over n elements with vector a, b (layer norm) or broadcast.
inline void affine_span(const float* x, float* y, int64_t n, Simd::V a, Simd::V b, bool silu) {
  constexpr int W = Simd::kW;
  for (int64_t i = 0; i < n; i += W) {
    const int64_t left = n - i;
    Simd::V z = Simd::fmadd(left >= W ? Simd::load(x + i) : Simd::load(x + i, left), a, b);
    if (silu) z = silu_v(z);
    if (left >= W) Simd::store(y + i, z);
    else Simd::store(y + i, z, left);
  }
}

}  // namespace

void norm_rows(const float* x, float* y, const float* gamma, const float* beta, int64_t r0, int64_t r1, int64_t groups, int64_t cg,
               int64_t s, float eps, bool silu) {
  constexpr int W = Simd::kW;
  const int64_t m = cg * s;
  for (int64_t r = r0; r < r1; ++r) {
    const float* xr = x + r * m;
    float* yr = y + r * m;
    const int64_t c0 = (r % groups) * cg;
    float mean, rstd;
    row_stats(xr, m, eps, &mean, &rstd);
    if (s == 1) {  // layer norm: vectorise across channels
      for (int64_t c = 0; c < cg; c += W) {
        const int64_t left = std::min<int64_t>(W, cg - c);
        const Simd::V g = gamma ? Simd::load(gamma + c0 + c, left) : Simd::set1(1.0f);
        const Simd::V bt = beta ? Simd::load(beta + c0 + c, left) : Simd::zero();
        const Simd::V a = Simd::mul(g, Simd::set1(rstd));
        const Simd::V b = Simd::sub(bt, Simd::mul(a, Simd::set1(mean)));
        Simd::V z = Simd::fmadd(Simd::load(xr + c, left), a, b);
        if (silu) z = silu_v(z);
        Simd::store(yr + c, z, left);
      }
    } else {
      for (int64_t c = 0; c < cg; ++c) {
        const float a = (gamma ? gamma[c0 + c] : 1.0f) * rstd;
        const float b = (beta ? beta[c0 + c] : 0.0f) - mean * a;
        affine_span(xr + c * s, yr + c * s, s, Simd::set1(a), Simd::set1(b), silu);
      }
    }
  }
}

// dx for rows [r0, r1): with xhat = (x - mean) rstd, z = gamma xhat + beta,
// g = dy * act'(z) * gamma: dx = rstd (g - mean(g) - xhat mean(g xhat)).
// Pass 1 writes g into dx and sums; pass 2 finishes dx in place.
void norm_rows_vjp(const float* x, const float* gamma, const float* beta, const float* dy, float* dx, int64_t r0, int64_t r1,
                   int64_t groups, int64_t cg, int64_t s, float eps, bool silu) {
  constexpr int W = Simd::kW;
  const int64_t m = cg * s;
  for (int64_t r = r0; r < r1; ++r) {
    const float* xr = x + r * m;
    const float* dyr = dy + r * m;
    float* dxr = dx + r * m;
    const int64_t c0 = (r % groups) * cg;
    float mean, rstd;
    row_stats(xr, m, eps, &mean, &rstd);
    const Simd::V mv = Simd::set1(mean), rv = Simd::set1(rstd);
    Simd::V sg = Simd::zero(), sgx = Simd::zero();
    const int64_t span = s == 1 ? cg : s;  // elements sharing one gamma (s > 1) or vector of gammas (s == 1)
    const int64_t spans = s == 1 ? 1 : cg;
    for (int64_t c = 0; c < spans; ++c) {
      const Simd::V gb = Simd::set1(s == 1 ? 1.0f : (gamma ? gamma[c0 + c] : 1.0f));
      const Simd::V bb = Simd::set1(s == 1 ? 0.0f : (beta ? beta[c0 + c] : 0.0f));
      for (int64_t i = 0; i < span; i += W) {
        const int64_t left = std::min<int64_t>(W, span - i);
        const int64_t off = c * s + i;
        const Simd::V g = s == 1 ? (gamma ? Simd::load(gamma + c0 + i, left) : Simd::set1(1.0f)) : gb;
        const Simd::V b = s == 1 ? (beta ? Simd::load(beta + c0 + i, left) : Simd::zero()) : bb;
        const Simd::V xh = Simd::mul(Simd::sub(Simd::load(xr + off, left), mv), rv);
        Simd::V d = Simd::load(dyr + off, left);
        if (silu) d = Simd::mul(d, silu_grad_v(Simd::fmadd(xh, g, b)));
        d = Simd::mul(d, g);  // lanes past `left` are 0 (masked loads)
        sg = Simd::add(sg, d);
        sgx = Simd::fmadd(d, xh, sgx);
        Simd::store(dxr + off, d, left);
      }
    }
    const float inv_m = 1.0f / static_cast<float>(m);
    const Simd::V mg = Simd::set1(Simd::hsum(sg) * inv_m), mgx = Simd::set1(Simd::hsum(sgx) * inv_m);
    for (int64_t i = 0; i < m; i += W) {
      const int64_t left = std::min<int64_t>(W, m - i);
      const Simd::V xh = Simd::mul(Simd::sub(Simd::load(xr + i, left), mv), rv);
      const Simd::V g = Simd::load(dxr + i, left);
      Simd::store(dxr + i, Simd::mul(rv, Simd::sub(Simd::sub(g, mg), Simd::mul(xh, mgx))), left);
    }
  }
}

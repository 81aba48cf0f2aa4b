// Group/layer-norm row kernels, written once over `Simd` (simd_avx512.hpp or
// simd_avx2.hpp) and compiled per ISA by f32_norm_<isa>.cpp. A row is Cg
// channels x S contiguous elements (group norm: S = H*W; layer norm: Cg = C,
// S = 1); row r uses affine parameters gamma/beta[(r % G) * Cg + c].

namespace {

// Software prefetch distance (floats: 2 KiB) for the passes that read a
// group from memory first (presumably the hardware prefetchers restart at
// every 4-KiB page): measured A/B at the VAE size, the GN+SiLU VJP's first
// pass with it took the VJP from ~5.0 to ~3.0 ms.
constexpr int64_t kPrefetchAhead = 512;

// Sum of n floats with 4 independent accumulators.
inline float vsum(const float* p, int64_t n) {
  using V = Simd::V;
  constexpr int W = Simd::kW;
  V a0 = Simd::zero(), a1 = Simd::zero(), a2 = Simd::zero(), a3 = Simd::zero();
  int64_t i = 0;
  for (; i + 4 * W <= n; i += 4 * W) {
#pragma GCC unroll 4
    for (int64_t k = 0; k < 4 * W; k += 16) __builtin_prefetch(p + i + k + kPrefetchAhead);
    a0 = Simd::add(a0, Simd::load(p + i));
    a1 = Simd::add(a1, Simd::load(p + i + W));
    a2 = Simd::add(a2, Simd::load(p + i + 2 * W));
    a3 = Simd::add(a3, Simd::load(p + i + 3 * W));
  }
  for (; i < n; i += W) a0 = Simd::add(a0, Simd::load(p + i, n - i));
  return Simd::hsum(Simd::add(Simd::add(a0, a1), Simd::add(a2, a3)));
}

// Sum of (p[i] - m)^2, 4 accumulators: with 2, the FMA latency (4 cycles)
// bounded the pass to 2 cycles per vector (measured ~0.6 ns of GN 1280@8^2's
// ~4 ns per vector on one core).
inline float vsumsq_dev(const float* p, int64_t n, float m) {
  using V = Simd::V;
  constexpr int W = Simd::kW;
  const V mv = Simd::set1(m);
  V a0 = Simd::zero(), a1 = Simd::zero(), a2 = Simd::zero(), a3 = Simd::zero();
  int64_t i = 0;
  for (; i + 4 * W <= n; i += 4 * W) {
    const V d0 = Simd::sub(Simd::load(p + i), mv), d1 = Simd::sub(Simd::load(p + i + W), mv);
    const V d2 = Simd::sub(Simd::load(p + i + 2 * W), mv),
            d3 = Simd::sub(Simd::load(p + i + 3 * W), mv);
    a0 = Simd::fmadd(d0, d0, a0);
    a1 = Simd::fmadd(d1, d1, a1);
    a2 = Simd::fmadd(d2, d2, a2);
    a3 = Simd::fmadd(d3, d3, a3);
  }
  a0 = Simd::add(a0, a2);
  a1 = Simd::add(a1, a3);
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
constexpr int64_t kStatChunk = kNormStatChunk;

}  // namespace

// Per-chunk statistics of a long row (chunks of kStatChunk, the last one
// shorter): the chunk mean (f32) and M2 = sum (x - mean_c)^2 (f64 of the f32
// sum), for chunks [c0, c1) of the row x[0, m).
void chunk_stats(const float* x, int64_t m, int64_t c0, int64_t c1, ChunkStat* out) {
  for (int64_t c = c0; c < c1; ++c) {
    const int64_t off = c * kStatChunk, len = std::min<int64_t>(kStatChunk, m - off);
    const float mc = vsum(x + off, len) / static_cast<float>(len);
    out[c - c0] = {mc, static_cast<double>(vsumsq_dev(x + off, len, mc)), len};
  }
}

// Chan et al.'s merge of chunk statistics, in chunk order (f64); one
// out-of-line copy so every caller (row_stats, the team schedule) gets the
// same bits.
__attribute__((noinline)) void merge_chunks(const ChunkStat* cs, int64_t n, ChanMerge* acc) {
  double mu = acc->mean, m2 = acc->m2;
  int64_t seen = acc->count;
  for (int64_t c = 0; c < n; ++c) {
    const int64_t len = cs[c].count;
    const double delta = static_cast<double>(cs[c].mean) - mu;
    const double tot = static_cast<double>(seen + len);
    mu += delta * static_cast<double>(len) / tot;
    m2 += cs[c].m2 + delta * delta * static_cast<double>(seen) * static_cast<double>(len) / tot;
    seen += len;
  }
  *acc = {mu, m2, seen};
}

void finish_stats(const ChanMerge& mg, int64_t m, float eps, float* mean, float* rstd) {
  *mean = static_cast<float>(mg.mean);
  *rstd = static_cast<float>(1.0 / std::sqrt(mg.m2 / static_cast<double>(m) + static_cast<double>(eps)));
}

namespace {

inline void row_stats(const float* x, int64_t m, float eps, float* mean, float* rstd) {
  if (m <= kStatChunk) {
    const float mu = vsum(x, m) / static_cast<float>(m);
    const float var = vsumsq_dev(x, m, mu) / static_cast<float>(m);
    *mean = mu;
    *rstd = static_cast<float>(1.0 / std::sqrt(static_cast<double>(var) + static_cast<double>(eps)));
    return;
  }
  ChunkStat cs[64];
  ChanMerge mg;
  for (int64_t c = 0; c < m; c += 64 * kStatChunk) {
    const int64_t n = std::min<int64_t>(64, (m - c + kStatChunk - 1) / kStatChunk);
    chunk_stats(x + c, m - c, 0, n, cs);
    merge_chunks(cs, n, &mg);
  }
  finish_stats(mg, m, eps, mean, rstd);
}

// SiLU's derivative sigmoid(z) (1 + z (1 - sigmoid(z))), as s + z (s - s^2):
// no 1 - s, and finite where 1 + 2^t overflows (s = 0 there).
inline Simd::V silu_grad_v(Simd::V z) {
  const Simd::V s = Simd::sigmoid_div(z);
  return Simd::fmadd(z, Simd::fnmadd(s, s, s), s);
}

// y = x * a + b over n elements with broadcast a, b; with `silu`, the caller
// passes a and b times -log2 e and y = silu_neg_log2e(x * a + b), i.e. SiLU
// of the affine map with the exp's scale folded in (one op less). `stream`:
// non-temporal stores for outputs far larger than the caches (no read for
// ownership of y's lines, which would otherwise cost a third memory pass);
// only for full vectors at 64-byte-aligned addresses, plain stores elsewhere.
// pf (elements, 0: none): each line of x + pf is prefetched into L2 (the
// team forward's next row, so its DRAM reads overlap this pass's SiLU).
template <bool kStream>
inline void affine_span(const float* x, float* y, int64_t n, Simd::V a, Simd::V b, bool silu,
                        int64_t pf = 0) {
  constexpr int W = Simd::kW;
  int64_t i = 0;
  if (kStream)
    for (; i < n && (reinterpret_cast<uintptr_t>(y + i) % 64) != 0; ++i) {
      Simd::V z = Simd::fmadd(Simd::load(x + i, 1), a, b);
      if (silu) z = Simd::silu_neg_log2e(z);
      Simd::store(y + i, z, 1);
    }
  // 4 vectors per step: short spans (U-Net 8x8: 4 vectors per channel)
  // otherwise leave the divides of one channel waiting on loop overhead
  for (; i + 4 * W <= n; i += 4 * W) {
    if (pf != 0)
      for (int64_t k = 0; k < 4 * W; k += 16) __builtin_prefetch(x + pf + i + k, 0, 2);
    Simd::V z[4];
    for (int k = 0; k < 4; ++k) z[k] = Simd::fmadd(Simd::load(x + i + k * W), a, b);
    if (silu)
      for (int k = 0; k < 4; ++k) z[k] = Simd::silu_neg_log2e(z[k]);
    for (int k = 0; k < 4; ++k)
      if (kStream) Simd::store_stream(y + i + k * W, z[k]);
      else Simd::store(y + i + k * W, z[k]);
  }
  for (; i + W <= n; i += W) {
    Simd::V z = Simd::fmadd(Simd::load(x + i), a, b);
    if (silu) z = Simd::silu_neg_log2e(z);
    if (kStream) Simd::store_stream(y + i, z);
    else Simd::store(y + i, z);
  }
  if (i < n) {
    Simd::V z = Simd::fmadd(Simd::load(x + i, n - i), a, b);
    if (silu) z = Simd::silu_neg_log2e(z);
    Simd::store(y + i, z, n - i);
  }
}

// Layer-norm row (s == 1): per-channel gamma/beta vectors.
inline void affine_channels(const float* x, float* y, const float* gamma, const float* beta, int64_t cg,
                            float mean, float rstd, bool silu) {
  constexpr int W = Simd::kW;
  const Simd::V mv = Simd::set1(mean), rv = Simd::set1(rstd);
  for (int64_t c = 0; c < cg; c += W) {
    const int64_t left = std::min<int64_t>(W, cg - c);
    Simd::V z = Simd::mul(Simd::sub(Simd::load(x + c, left), mv), rv);
    if (gamma) z = Simd::mul(z, Simd::load(gamma + c, left));
    if (beta) z = Simd::add(z, Simd::load(beta + c, left));
    if (silu) z = Simd::silu_neg_log2e(Simd::mul(z, Simd::set1(Simd::kNegLog2e)));
    Simd::store(y + c, z, left);
  }
}

}  // namespace

// Elements [e0, e1) of one group-norm row (s > 1) given its statistics;
// gamma/beta: this row's cg values or null. Channels last to first, as
// norm_rows; the same per-element arithmetic, so the same bits.
// pf: see affine_span.
void affine_range(const float* xr, float* yr, const float* gamma, const float* beta, int64_t cg,
                  int64_t s, int64_t e0, int64_t e1, float mean, float rstd, bool silu,
                  bool stream, int64_t pf) {
  (void)cg;
  if (e0 >= e1) return;
  for (int64_t c = (e1 - 1) / s; c >= e0 / s; --c) {
    const int64_t lo = std::max(e0, c * s), hi = std::min(e1, (c + 1) * s);
    float a = (gamma ? gamma[c] : 1.0f) * rstd;
    float b = (beta ? beta[c] : 0.0f) - mean * a;
    if (silu) {
      a *= Simd::kNegLog2e;
      b *= Simd::kNegLog2e;
    }
    if (stream)
      affine_span<true>(xr + lo, yr + lo, hi - lo, Simd::set1(a), Simd::set1(b), silu, pf);
    else
      affine_span<false>(xr + lo, yr + lo, hi - lo, Simd::set1(a), Simd::set1(b), silu, pf);
  }
  if (stream) Simd::store_fence();
}

// Rows are done in blocks: the statistics of up to kBlock short rows first
// (independent reductions the core overlaps, where one row's sum -> mean ->
// squared deviations -> rstd chain alone would leave it waiting), then their
// outputs. Long rows (> kBlockElems) one at a time, so the second read of a
// row still hits L2.
void norm_rows(const float* x, float* y, const float* gamma, const float* beta, int64_t r0, int64_t r1, int64_t groups, int64_t cg,
               int64_t s, float eps, bool silu, bool stream, float* stats) {
  constexpr int64_t kBlock = 4, kBlockElems = 8192;
  const int64_t m = cg * s;
  const int64_t block = m <= kBlockElems ? kBlock : 1;
  for (int64_t rb = r0; rb < r1; rb += block) {
    const int64_t nb = std::min(block, r1 - rb);
    float mean[kBlock], rstd[kBlock];
    for (int64_t j = 0; j < nb; ++j) row_stats(x + (rb + j) * m, m, eps, &mean[j], &rstd[j]);
    if (stats)
      for (int64_t j = 0; j < nb; ++j) {
        stats[2 * (rb + j)] = mean[j];
        stats[2 * (rb + j) + 1] = rstd[j];
      }
    for (int64_t j = 0; j < nb; ++j) {
      const int64_t r = rb + j;
      const float* xr = x + r * m;
      float* yr = y + r * m;
      const int64_t c0 = (r % groups) * cg;
      if (s == 1) {  // layer norm: vectorise across channels
        affine_channels(xr, yr, gamma ? gamma + c0 : nullptr, beta ? beta + c0 : nullptr, cg, mean[j],
                        rstd[j], silu);
        continue;
      }
      // channels last to first: the statistics pass just read them first to
      // last, so the last ones are still in L2 when a group outgrows it (the
      // VAE's 1-MiB groups); in order, LRU would have evicted each one just
      // before it is needed
      for (int64_t cr = 0; cr < cg; ++cr) {
        const int64_t c = cg - 1 - cr;
        float a = (gamma ? gamma[c0 + c] : 1.0f) * rstd[j];
        float b = (beta ? beta[c0 + c] : 0.0f) - mean[j] * a;
        if (silu) {
          a *= Simd::kNegLog2e;
          b *= Simd::kNegLog2e;
        }
        if (stream)
          affine_span<true>(xr + c * s, yr + c * s, s, Simd::set1(a), Simd::set1(b), silu);
        else
          affine_span<false>(xr + c * s, yr + c * s, s, Simd::set1(a), Simd::set1(b), silu);
      }
    }
  }
  if (stream) Simd::store_fence();  // streamed lines visible before the threads join
}

namespace {

// Per-row sums of the plain (no SiLU) VJP, fused with the statistics so
// x and dy are each read from memory once before the final pass: chunk by
// chunk (one channel's span, at most kStatChunk elements, L1-resident), the
// chunk mean mc, M2 = sum (x - mc)^2, A = sum gamma dy and
// B = sum gamma dy (x - mc); merged in f64 (Chan et al. for the variance,
// sum gamma dy x = B + mc A for the cross term).
struct VjpSums {
  double mean, m2, a, bx;  // bx = sum gamma dy x
};

inline VjpSums plain_vjp_sums(const float* xr, const float* dyr, const float* gamma, int64_t c0,
                              int64_t cg, int64_t s) {
  constexpr int W = Simd::kW;
  double mu = 0, m2 = 0, a = 0, bx = 0;
  int64_t seen = 0;
  const int64_t span = s == 1 ? cg : s, spans = s == 1 ? 1 : cg;
  // short channels (U-Net 8x8: 64 elements) share a chunk, so the per-chunk
  // reductions and f64 merge are not paid per channel
  const int64_t per = s > 1 && s <= kStatChunk ? std::max<int64_t>(1, kStatChunk / s) : 1;
  for (int64_t c = 0; c < spans; c += per) {
    const int64_t nc = std::min(per, spans - c);
    for (int64_t k0 = 0; k0 < span; k0 += kStatChunk) {
      const int64_t clen = std::min<int64_t>(kStatChunk, span - k0);  // per channel
      const int64_t len = nc == 1 ? clen : nc * s;                    // nc > 1: whole channels
      const int64_t off = c * s + k0;
      const float mc = vsum(xr + off, len) / static_cast<float>(len);
      const Simd::V mv = Simd::set1(mc);
      Simd::V q0 = Simd::zero(), q1 = Simd::zero(), sa = Simd::zero(), sb = Simd::zero();
      for (int64_t j = 0; j < nc; ++j) {
        const float* xc = xr + off + j * s;
        const float* dc = dyr + off + j * s;
        const Simd::V gb = Simd::set1(s == 1 || !gamma ? 1.0f : gamma[c0 + c + j]);
        for (int64_t i = 0; i < clen; i += W) {
          const int64_t left = std::min<int64_t>(W, clen - i);
          __builtin_prefetch(dc + i + kPrefetchAhead);  // x: prefetched by vsum
          // masked lanes: x loads mc (deviation 0), dy loads 0
          const Simd::V dv = Simd::sub(Simd::load_fill(xc + i, left, mc), mv);
          Simd::V g = gb;
          if (s == 1 && gamma) g = Simd::load(gamma + c0 + k0 + i, left);
          const Simd::V gd = Simd::mul(g, Simd::load(dc + i, left));
          if (i & W) q1 = Simd::fmadd(dv, dv, q1);
          else q0 = Simd::fmadd(dv, dv, q0);
          sa = Simd::add(sa, gd);
          sb = Simd::fmadd(gd, dv, sb);
        }
      }
      const double m2c = static_cast<double>(Simd::hsum(Simd::add(q0, q1)));
      const double ac = static_cast<double>(Simd::hsum(sa));
      const double delta = static_cast<double>(mc) - mu;
      const double tot = static_cast<double>(seen + len);
      mu += delta * static_cast<double>(len) / tot;
      m2 += m2c + delta * delta * static_cast<double>(seen) * static_cast<double>(len) / tot;
      seen += len;
      a += ac;
      bx += static_cast<double>(Simd::hsum(sb)) + static_cast<double>(mc) * ac;
    }
  }
  return {mu, m2, a, bx};
}

// The plain VJP's sums when the forward's mean is given: A = sum gamma dy
// and B = sum gamma dy (x - mean) in one pass over x and dy (no chunk mean,
// no M2), f32 vector accumulators per chunk of kStatChunk merged in f64.
struct GivenSums {
  double a, bc;  // bc = sum gamma dy (x - mean)
};

inline GivenSums plain_vjp_sums_given(const float* xr, const float* dyr, const float* gamma, int64_t c0,
                                      int64_t cg, int64_t s, float mean) {
  constexpr int W = Simd::kW;
  const int64_t span = s == 1 ? cg : s, spans = s == 1 ? 1 : cg;
  const Simd::V mv = Simd::set1(mean);
  double a = 0, bc = 0;
  Simd::V sa = Simd::zero(), sb0 = Simd::zero(), sb1 = Simd::zero();
  int64_t pending = 0;  // elements in the f32 accumulators
  for (int64_t c = 0; c < spans; ++c) {
    const float* xc = xr + c * s;
    const float* dc = dyr + c * s;
    const Simd::V gb = Simd::set1(s == 1 || !gamma ? 1.0f : gamma[c0 + c]);
    for (int64_t i = 0; i < span; i += W) {
      const int64_t left = std::min<int64_t>(W, span - i);
      __builtin_prefetch(xc + i + kPrefetchAhead);
      __builtin_prefetch(dc + i + kPrefetchAhead);
      // masked lanes: x loads the mean (deviation 0), dy loads 0
      const Simd::V dv = Simd::sub(Simd::load_fill(xc + i, left, mean), mv);
      const Simd::V g = s == 1 && gamma ? Simd::load(gamma + c0 + i, left) : gb;
      const Simd::V gd = Simd::mul(g, Simd::load(dc + i, left));
      sa = Simd::add(sa, gd);
      if (i & W) sb1 = Simd::fmadd(gd, dv, sb1);
      else sb0 = Simd::fmadd(gd, dv, sb0);
      if ((pending += W) >= kStatChunk || (c + 1 == spans && i + W >= span)) {
        a += static_cast<double>(Simd::hsum(sa));
        bc += static_cast<double>(Simd::hsum(Simd::add(sb0, sb1)));
        sa = sb0 = sb1 = Simd::zero();
        pending = 0;
      }
    }
  }
  return {a, bc};
}

// Pass 1 of the SiLU VJP over one row: h = dy silu'(z), z = gamma rstd
// (x - mean) + beta, is stored into dx; returns sum gamma h and sum gamma h
// (x - mean) (xhat's rstd is applied once by the caller). kPerElem: rows of
// s == 1 (gamma/beta per element; h includes gamma, the final pass then
// scales by rstd only); otherwise gamma per channel multiplies the channel's
// sums, not each element. gamma/beta: this row's cg values or null.
struct SiluSums {
  double sg, sgx;
};

template <bool kPerElem>
inline SiluSums silu_vjp_pass1(const float* xr, const float* dyr, float* dxr, const float* gamma,
                               const float* beta, int64_t cg, int64_t s, float mean, float rstd) {
  constexpr int W = Simd::kW;
  const int64_t span = kPerElem ? cg : s, spans = kPerElem ? 1 : cg;
  const Simd::V mv = Simd::set1(mean), rv = Simd::set1(rstd);
  Simd::V sg = Simd::zero(), sgx = Simd::zero();
  for (int64_t c = 0; c < spans; ++c) {
    const float gc = kPerElem || !gamma ? 1.0f : gamma[c];
    const Simd::V grb = Simd::set1(gc * rstd);
    const Simd::V bb = Simd::set1(kPerElem || !beta ? 0.0f : beta[c]);
    Simd::V ah = Simd::zero(), bh = Simd::zero();
    const float* xc = xr + c * s;
    const float* dc = dyr + c * s;
    float* hc = dxr + c * s;
    for (int64_t i = 0; i < span; i += W) {
      const int64_t left = std::min<int64_t>(W, span - i);
      __builtin_prefetch(xc + i + kPrefetchAhead);
      __builtin_prefetch(dc + i + kPrefetchAhead);
      Simd::V gr = grb, b = bb, gv = Simd::zero();
      if (kPerElem && gamma) {
        gv = Simd::load(gamma + i, left);
        gr = Simd::mul(gv, rv);
      }
      if (kPerElem && beta) b = Simd::load(beta + i, left);
      // lanes past `left` load 0, so dy = 0 gives h = 0 there
      const Simd::V dev = Simd::sub(Simd::load(xc + i, left), mv);
      Simd::V h = Simd::mul(Simd::load(dc + i, left), silu_grad_v(Simd::fmadd(dev, gr, b)));
      if (kPerElem && gamma) h = Simd::mul(h, gv);
      ah = Simd::add(ah, h);
      bh = Simd::fmadd(h, dev, bh);
      if (left == W) Simd::store(hc + i, h);
      else Simd::store(hc + i, h, left);
    }
    sg = Simd::fmadd(Simd::set1(gc), ah, sg);
    sgx = Simd::fmadd(Simd::set1(gc), bh, sgx);
  }
  return {static_cast<double>(Simd::hsum(sg)), static_cast<double>(Simd::hsum(sgx))};
}

// plain_vjp_sums_given and norm_rows_vjp's final pass for rows of s > 1
// with s % (2 W) == 0 (every U-Net / 3-D U-Net group), without masks: the
// same operations on the same operands in the same order (per row: one
// f32 accumulator for A, two alternating ones for B, flushed to f64 every
// kStatChunk elements and at the row's end), so the same bits. R rows are
// summed side by side: each row's A is one serial chain of adds, which
// bounded the one-row loop at the add latency (3-4 cycles per vector);
// R independent chains keep the loads busy instead.
template <int R>
inline void given_sums_rows(const float* x, const float* dy, const float* gamma, int64_t r,
                            int64_t groups, int64_t cg, int64_t s, const float* stats,
                            GivenSums* out) {
  constexpr int W = Simd::kW;
  const int64_t m = cg * s;
  Simd::V mv[R], sa[R], sb0[R], sb1[R];
  double a[R], bc[R];
  const float* g[R];
#pragma GCC unroll 4
  for (int j = 0; j < R; ++j) {
    mv[j] = Simd::set1(stats[2 * (r + j)]);
    sa[j] = sb0[j] = sb1[j] = Simd::zero();
    a[j] = bc[j] = 0;
    g[j] = gamma ? gamma + ((r + j) % groups) * cg : nullptr;
  }
  int64_t pending = 0;
  for (int64_t c = 0; c < cg; ++c) {
    Simd::V gb[R];
#pragma GCC unroll 4
    for (int j = 0; j < R; ++j) gb[j] = Simd::set1(g[j] ? g[j][c] : 1.0f);
    const int64_t base = r * m + c * s;
    for (int64_t i = 0; i < s; i += 2 * W) {
#pragma GCC unroll 4
      for (int j = 0; j < R; ++j) {
        const float* xc = x + base + j * m + i;
        const float* dc = dy + base + j * m + i;
        for (int k = 0; k < 2 * W; k += 16) {
          __builtin_prefetch(xc + k + kPrefetchAhead);
          __builtin_prefetch(dc + k + kPrefetchAhead);
        }
        const Simd::V dv0 = Simd::sub(Simd::load(xc), mv[j]);
        const Simd::V gd0 = Simd::mul(gb[j], Simd::load(dc));
        const Simd::V dv1 = Simd::sub(Simd::load(xc + W), mv[j]);
        const Simd::V gd1 = Simd::mul(gb[j], Simd::load(dc + W));
        sa[j] = Simd::add(sa[j], gd0);
        sb0[j] = Simd::fmadd(gd0, dv0, sb0[j]);
        sa[j] = Simd::add(sa[j], gd1);
        sb1[j] = Simd::fmadd(gd1, dv1, sb1[j]);
      }
      if ((pending += 2 * W) >= kStatChunk) {
#pragma GCC unroll 4
        for (int j = 0; j < R; ++j) {
          a[j] += static_cast<double>(Simd::hsum(sa[j]));
          bc[j] += static_cast<double>(Simd::hsum(Simd::add(sb0[j], sb1[j])));
          sa[j] = sb0[j] = sb1[j] = Simd::zero();
        }
        pending = 0;
      }
    }
  }
  if (pending > 0)
#pragma GCC unroll 4
    for (int j = 0; j < R; ++j) {
      a[j] += static_cast<double>(Simd::hsum(sa[j]));
      bc[j] += static_cast<double>(Simd::hsum(Simd::add(sb0[j], sb1[j])));
    }
  for (int j = 0; j < R; ++j) out[j] = {a[j], bc[j]};
}

// dx = rstd gamma dy + kx (x - mean) + k0 over one channel span of n
// elements (n % (2 W) == 0): norm_rows_vjp's per-element arithmetic.
template <bool kStream>
inline void plain_final_span(const float* xc, const float* dc, float* oc, int64_t n, Simd::V ab,
                             Simd::V mv, Simd::V kx, Simd::V k0) {
  constexpr int W = Simd::kW;
  for (int64_t i = 0; i < n; i += 2 * W) {
    const Simd::V t0 = Simd::fmadd(Simd::sub(Simd::load(xc + i), mv), kx, k0);
    const Simd::V t1 = Simd::fmadd(Simd::sub(Simd::load(xc + i + W), mv), kx, k0);
    const Simd::V v0 = Simd::fmadd(Simd::load(dc + i), ab, t0);
    const Simd::V v1 = Simd::fmadd(Simd::load(dc + i + W), ab, t1);
    if (kStream && reinterpret_cast<uintptr_t>(oc + i) % 64 == 0) Simd::store_stream(oc + i, v0);
    else Simd::store(oc + i, v0);
    if (kStream && reinterpret_cast<uintptr_t>(oc + i + W) % 64 == 0)
      Simd::store_stream(oc + i + W, v1);
    else Simd::store(oc + i + W, v1);
  }
}

inline void plain_final_row(const float* xr, const float* dyr, float* dxr, const float* gamma,
                            int64_t cg, int64_t s, float mean, float rstd_f, const GivenSums& t,
                            bool stream) {
  const double inv_m = 1.0 / static_cast<double>(cg * s);
  const double rstd_d = rstd_f;
  const double mg = t.a * inv_m, mgxh = t.bc * rstd_d * inv_m;
  const Simd::V kx = Simd::set1(static_cast<float>(-rstd_d * rstd_d * mgxh));
  const Simd::V k0 = Simd::set1(static_cast<float>(-rstd_d * mg));
  const Simd::V mv = Simd::set1(mean);
  const float rstd = static_cast<float>(rstd_d);
  for (int64_t c = cg - 1; c >= 0; --c) {  // last to first, as norm_rows_vjp
    const Simd::V ab = Simd::set1(rstd * (gamma ? gamma[c] : 1.0f));
    const int64_t off = c * s;
    if (stream)
      plain_final_span<true>(xr + off, dyr + off, dxr + off, s, ab, mv, kx, k0);
    else
      plain_final_span<false>(xr + off, dyr + off, dxr + off, s, ab, mv, kx, k0);
  }
}

// The plain VJP with saved statistics over rows [r0, r1), s % (2 W) == 0:
// sums of R rows together, then their final passes (the rows' x and dy are
// still in L1/L2).
template <int R>
inline int64_t plain_vjp_given_block(const float* x, const float* gamma, const float* dy, float* dx,
                                     int64_t r, int64_t groups, int64_t cg, int64_t s, bool stream,
                                     const float* stats) {
  const int64_t m = cg * s;
  GivenSums t[R];
  given_sums_rows<R>(x, dy, gamma, r, groups, cg, s, stats, t);
  for (int j = 0; j < R; ++j) {
    const int64_t rr = r + j;
    plain_final_row(x + rr * m, dy + rr * m, dx + rr * m,
                    gamma ? gamma + (rr % groups) * cg : nullptr, cg, s, stats[2 * rr],
                    stats[2 * rr + 1], t[j], stream);
  }
  return R;
}

// noinline: kept out of norm_rows_vjp, whose other paths (layer norm)
// measured slower with these bodies inlined into it
__attribute__((noinline)) void plain_vjp_given_rows(const float* x, const float* gamma,
                                                    const float* dy, float* dx,
                                 int64_t r0, int64_t r1, int64_t groups, int64_t cg, int64_t s,
                                 bool stream, const float* stats) {
  // 4 rows' accumulators (12 vectors + 4 gamma) need AVX-512's 32
  // registers; rows side by side only while their x and dy stay in L2 for
  // the final passes
  constexpr int kRows = Simd::kW == 16 ? 4 : 2;
  constexpr int64_t kSideBytes = int64_t{320} << 10;
  const int64_t row_bytes = 2 * cg * s * static_cast<int64_t>(sizeof(float));
  int64_t r = r0;
  if (kRows * row_bytes <= kSideBytes)
    while (r + kRows <= r1)
      r += plain_vjp_given_block<kRows>(x, gamma, dy, dx, r, groups, cg, s, stream, stats);
  if (2 * row_bytes <= kSideBytes)
    while (r + 2 <= r1)
      r += plain_vjp_given_block<2>(x, gamma, dy, dx, r, groups, cg, s, stream, stats);
  while (r < r1) r += plain_vjp_given_block<1>(x, gamma, dy, dx, r, groups, cg, s, stream, stats);
}

// silu_vjp_pass1<false> for s % (2 W) == 0, without masks: the same
// operations in the same order (so the same bits), two vectors a step.
inline SiluSums silu_vjp_pass1_pairs(const float* xr, const float* dyr, float* dxr,
                                     const float* gamma, const float* beta, int64_t cg, int64_t s,
                                     float mean, float rstd) {
  constexpr int W = Simd::kW;
  const Simd::V mv = Simd::set1(mean);
  Simd::V sg = Simd::zero(), sgx = Simd::zero();
  for (int64_t c = 0; c < cg; ++c) {
    const float gc = gamma ? gamma[c] : 1.0f;
    const Simd::V gr = Simd::set1(gc * rstd);
    const Simd::V b = Simd::set1(beta ? beta[c] : 0.0f);
    Simd::V ah = Simd::zero(), bh = Simd::zero();
    const float* xc = xr + c * s;
    const float* dc = dyr + c * s;
    float* hc = dxr + c * s;
    for (int64_t i = 0; i < s; i += 2 * W) {
      for (int k = 0; k < 2 * W; k += 16) {
        __builtin_prefetch(xc + i + k + kPrefetchAhead);
        __builtin_prefetch(dc + i + k + kPrefetchAhead);
      }
      const Simd::V dev0 = Simd::sub(Simd::load(xc + i), mv);
      const Simd::V dev1 = Simd::sub(Simd::load(xc + i + W), mv);
      const Simd::V h0 = Simd::mul(Simd::load(dc + i), silu_grad_v(Simd::fmadd(dev0, gr, b)));
      const Simd::V h1 = Simd::mul(Simd::load(dc + i + W), silu_grad_v(Simd::fmadd(dev1, gr, b)));
      ah = Simd::add(ah, h0);
      bh = Simd::fmadd(h0, dev0, bh);
      ah = Simd::add(ah, h1);
      bh = Simd::fmadd(h1, dev1, bh);
      Simd::store(hc + i, h0);
      Simd::store(hc + i + W, h1);
    }
    sg = Simd::fmadd(Simd::set1(gc), ah, sg);
    sgx = Simd::fmadd(Simd::set1(gc), bh, sgx);
  }
  return {static_cast<double>(Simd::hsum(sg)), static_cast<double>(Simd::hsum(sgx))};
}

// The SiLU VJP's final pass over one channel span (n % (2 W) == 0): dx
// (holding h) = rv h + kx (x - mean) + k0, norm_rows_vjp's arithmetic.
template <bool kStream>
inline void silu_final_span(const float* xc, float* hc, int64_t n, Simd::V rv, Simd::V mv,
                            Simd::V kx, Simd::V k0) {
  constexpr int W = Simd::kW;
  for (int64_t i = 0; i < n; i += 2 * W) {
    const Simd::V t0 = Simd::fmadd(Simd::sub(Simd::load(xc + i), mv), kx, k0);
    const Simd::V t1 = Simd::fmadd(Simd::sub(Simd::load(xc + i + W), mv), kx, k0);
    const Simd::V v0 = Simd::fmadd(Simd::load(hc + i), rv, t0);
    const Simd::V v1 = Simd::fmadd(Simd::load(hc + i + W), rv, t1);
    if (kStream && reinterpret_cast<uintptr_t>(hc + i) % 64 == 0) Simd::store_stream(hc + i, v0);
    else Simd::store(hc + i, v0);
    if (kStream && reinterpret_cast<uintptr_t>(hc + i + W) % 64 == 0)
      Simd::store_stream(hc + i + W, v1);
    else Simd::store(hc + i + W, v1);
  }
}

// One GN + SiLU VJP row with given statistics, s % (2 W) == 0: pass 1 and
// the final pass with norm_rows_vjp's coefficients (same bits); noinline
// for the reason above.
__attribute__((noinline)) void silu_vjp_row_pairs(const float* xr, const float* dyr, float* dxr,
                                                  const float* gamma, const float* beta,
                                                  int64_t cg, int64_t s, float mean, float rstd_f,
                                                  bool stream) {
  const double inv_m = 1.0 / static_cast<double>(cg * s);
  const SiluSums t = silu_vjp_pass1_pairs(xr, dyr, dxr, gamma, beta, cg, s, mean, rstd_f);
  const double mg = t.sg * inv_m, mgxh = t.sgx * rstd_f * inv_m;
  const double rstd_d = rstd_f;
  const Simd::V kx = Simd::set1(static_cast<float>(-rstd_d * rstd_d * mgxh));
  const Simd::V k0 = Simd::set1(static_cast<float>(-rstd_d * mg));
  const Simd::V mv = Simd::set1(static_cast<float>(static_cast<double>(mean)));
  const float rstd = static_cast<float>(rstd_d);
  for (int64_t c = cg - 1; c >= 0; --c) {
    const Simd::V rv = Simd::set1(rstd * (gamma ? gamma[c] : 1.0f));
    if (stream)
      silu_final_span<true>(xr + c * s, dxr + c * s, s, rv, mv, kx, k0);
    else
      silu_final_span<false>(xr + c * s, dxr + c * s, s, rv, mv, kx, k0);
  }
}

}  // namespace

// dx for rows [r0, r1): with xhat = (x - mean) rstd, z = gamma xhat + beta,
// g = dy * act'(z) * gamma: dx = rstd (g - mean(g) - xhat mean(g xhat)),
// applied as dx = rstd g + kx x + k0 (kx, k0 per row).
// Plain: one fused statistics + sums pass (plain_vjp_sums; with saved
// stats, plain_vjp_sums_given), then the final pass reads x and dy again
// (2 reads, then 2 reads + 1 write of the row).
// SiLU: g needs the statistics first, so: statistics (skipped with saved
// stats); pass 1 writes h = dy silu'(z) (g = gamma h) into dx and sums; the
// final pass turns dx into the result in place. Recomputing h in the final
// pass instead of storing it was measured slower (sessions 4 and 5).
void norm_rows_vjp(const float* x, const float* gamma, const float* beta, const float* dy, float* dx, int64_t r0, int64_t r1,
                   int64_t groups, int64_t cg, int64_t s, float eps, bool silu, bool stream, const float* stats) {
  constexpr int W = Simd::kW;
  const int64_t m = cg * s;
  const double inv_m = 1.0 / static_cast<double>(m);
  const int64_t span = s == 1 ? cg : s;  // elements sharing one gamma (s > 1) or vector of gammas (s == 1)
  const int64_t spans = s == 1 ? 1 : cg;
  if (!silu && stats && s > 1 && s % (2 * W) == 0) {
    plain_vjp_given_rows(x, gamma, dy, dx, r0, r1, groups, cg, s, stream, stats);
    if (stream) Simd::store_fence();
    return;
  }
  for (int64_t r = r0; r < r1; ++r) {
    const float* xr = x + r * m;
    const float* dyr = dy + r * m;
    float* dxr = dx + r * m;
    const int64_t c0 = (r % groups) * cg;
    double mean_d, rstd_d, mg, mgxh;  // mean(g), mean(g xhat)
    if (!silu && stats) {
      const GivenSums t = plain_vjp_sums_given(xr, dyr, gamma, c0, cg, s, stats[2 * r]);
      mean_d = stats[2 * r];
      rstd_d = stats[2 * r + 1];
      mg = t.a * inv_m;
      mgxh = t.bc * rstd_d * inv_m;
    } else if (!silu) {
      const VjpSums t = plain_vjp_sums(xr, dyr, gamma, c0, cg, s);
      mean_d = t.mean;
      rstd_d = 1.0 / std::sqrt(t.m2 * inv_m + static_cast<double>(eps));
      mg = t.a * inv_m;
      mgxh = (t.bx - t.mean * t.a) * rstd_d * inv_m;
    } else {
      float mean, rstd;
      if (stats) {
        mean = stats[2 * r];
        rstd = stats[2 * r + 1];
      } else {
        row_stats(xr, m, eps, &mean, &rstd);
      }
      const float* gr = gamma ? gamma + c0 : nullptr;
      const float* br = beta ? beta + c0 : nullptr;
      if (s > 1 && s % (2 * W) == 0) {
        silu_vjp_row_pairs(xr, dyr, dxr, gr, br, cg, s, mean, rstd, stream);
        continue;
      }
      const SiluSums t = s == 1 ? silu_vjp_pass1<true>(xr, dyr, dxr, gr, br, cg, 1, mean, rstd)
                                : silu_vjp_pass1<false>(xr, dyr, dxr, gr, br, cg, s, mean, rstd);
      mg = t.sg * inv_m;
      mgxh = t.sgx * rstd * inv_m;
      mean_d = mean;
      rstd_d = rstd;
    }
    // dx = rstd g + kx (x - mean) + k0; x is centred first: folding the mean
    // into k0 cancels badly when |mean| >> std (tiny groups, offset inputs).
    const Simd::V kx = Simd::set1(static_cast<float>(-rstd_d * rstd_d * mgxh));
    const Simd::V k0 = Simd::set1(static_cast<float>(-rstd_d * mg));
    const Simd::V mv = Simd::set1(static_cast<float>(mean_d));
    const float rstd = static_cast<float>(rstd_d);
    // the final pass goes over the spans last to first (see norm_rows)
    if (silu) {  // dx holds h (gamma applied already when s == 1)
      for (int64_t cr = 0; cr < spans; ++cr) {
        const int64_t c = spans - 1 - cr;
        const Simd::V rv = Simd::set1(rstd * (s == 1 || !gamma ? 1.0f : gamma[c0 + c]));
        for (int64_t i = c * span; i < (c + 1) * span; i += W) {
          const int64_t left = std::min<int64_t>(W, (c + 1) * span - i);
          const Simd::V t = Simd::fmadd(Simd::sub(Simd::load(xr + i, left), mv), kx, k0);
          const Simd::V v = Simd::fmadd(Simd::load(dxr + i, left), rv, t);
          if (stream && left == W && reinterpret_cast<uintptr_t>(dxr + i) % 64 == 0)
            Simd::store_stream(dxr + i, v);
          else
            Simd::store(dxr + i, v, left);
        }
      }
      continue;
    }
    for (int64_t cr = 0; cr < spans; ++cr) {
      const int64_t c = spans - 1 - cr;
      const Simd::V ab = Simd::set1(rstd * (s == 1 || !gamma ? 1.0f : gamma[c0 + c]));
      const Simd::V rv = Simd::set1(rstd);
      for (int64_t i = 0; i < span; i += W) {
        const int64_t left = std::min<int64_t>(W, span - i);
        const int64_t off = c * s + i;
        const Simd::V a = s == 1 && gamma ? Simd::mul(rv, Simd::load(gamma + c0 + i, left)) : ab;
        const Simd::V t = Simd::fmadd(Simd::sub(Simd::load(xr + off, left), mv), kx, k0);
        const Simd::V v = Simd::fmadd(Simd::load(dyr + off, left), a, t);
        if (stream && left == W && reinterpret_cast<uintptr_t>(dxr + off) % 64 == 0)
          Simd::store_stream(dxr + off, v);
        else
          Simd::store(dxr + off, v, left);
      }
    }
  }
  if (stream) Simd::store_fence();
}

// The plain VJP's sums with the forward's mean, per chunk of kStatChunk
// (rows with s % kStatChunk == 0, so chunks never straddle channels): A_k =
// sum gamma dy, B_k = sum gamma dy (x - mean), exactly the f32 partial sums
// plain_vjp_sums_given flushes to f64 at the same boundaries (same bits).
void vjp_given_chunk_sums(const float* xr, const float* dyr, const float* gamma, int64_t s,
                          float mean, int64_t k0, int64_t k1, VjpChunkSums* out) {
  constexpr int W = Simd::kW;
  const Simd::V mv = Simd::set1(mean);
  for (int64_t k = k0; k < k1; ++k) {
    const int64_t off = k * kStatChunk, c = off / s;
    const Simd::V gb = Simd::set1(gamma ? gamma[c] : 1.0f);
    Simd::V sa = Simd::zero(), sb0 = Simd::zero(), sb1 = Simd::zero();
    for (int64_t i = 0; i < kStatChunk; i += W) {
      __builtin_prefetch(xr + off + i + kPrefetchAhead);
      __builtin_prefetch(dyr + off + i + kPrefetchAhead);
      const Simd::V dv = Simd::sub(Simd::load(xr + off + i), mv);
      const Simd::V gd = Simd::mul(gb, Simd::load(dyr + off + i));
      sa = Simd::add(sa, gd);
      if (i & W) sb1 = Simd::fmadd(gd, dv, sb1);
      else sb0 = Simd::fmadd(gd, dv, sb0);
    }
    out[k - k0] = {static_cast<double>(Simd::hsum(sa)),
                   static_cast<double>(Simd::hsum(Simd::add(sb0, sb1)))};
  }
}

// The plain VJP's final pass over elements [e0, e1) of one row (s > 1),
// from the row's total sums: the coefficients and per-element arithmetic of
// norm_rows_vjp, so the same bits.
void vjp_final_range(const float* xr, const float* dyr, float* dxr, const float* gamma,
                     int64_t cg, int64_t s, int64_t e0, int64_t e1, float mean, float rstd_f,
                     double a, double bc, bool stream) {
  constexpr int W = Simd::kW;
  if (e0 >= e1) return;
  const double inv_m = 1.0 / static_cast<double>(cg * s);
  const double rstd_d = rstd_f;
  const double mg = a * inv_m, mgxh = bc * rstd_d * inv_m;
  const Simd::V kx = Simd::set1(static_cast<float>(-rstd_d * rstd_d * mgxh));
  const Simd::V k0 = Simd::set1(static_cast<float>(-rstd_d * mg));
  const Simd::V mv = Simd::set1(mean);
  const float rstd = static_cast<float>(rstd_d);
  for (int64_t c = (e1 - 1) / s; c >= e0 / s; --c) {
    const int64_t lo = std::max(e0, c * s), hi = std::min(e1, (c + 1) * s);
    const Simd::V ab = Simd::set1(rstd * (gamma ? gamma[c] : 1.0f));
    for (int64_t off = lo; off < hi; off += W) {
      const int64_t left = std::min<int64_t>(W, hi - off);
      const Simd::V t = Simd::fmadd(Simd::sub(Simd::load(xr + off, left), mv), kx, k0);
      const Simd::V v = Simd::fmadd(Simd::load(dyr + off, left), ab, t);
      if (stream && left == W && reinterpret_cast<uintptr_t>(dxr + off) % 64 == 0)
        Simd::store_stream(dxr + off, v);
      else
        Simd::store(dxr + off, v, left);
    }
  }
  if (stream) Simd::store_fence();
}

// The GN + SiLU VJP's pass 1 per chunk (s % kStatChunk == 0): h = dy
// silu'(z) into dx, as silu_vjp_pass1, and the chunk's sum gamma h and
// sum gamma h (x - mean) (f32 vectors per chunk, then f64 in chunk order:
// deterministic for a team size, not the one-thread schedule's bits).
void silu_vjp_chunk_pass1(const float* xr, const float* dyr, float* dxr, const float* gamma,
                          const float* beta, int64_t s, float mean, float rstd, int64_t k0,
                          int64_t k1, VjpChunkSums* out) {
  constexpr int W = Simd::kW;
  const Simd::V mv = Simd::set1(mean);
  for (int64_t k = k0; k < k1; ++k) {
    const int64_t off = k * kStatChunk, c = off / s;
    const float gc = gamma ? gamma[c] : 1.0f;
    const Simd::V gr = Simd::set1(gc * rstd), bb = Simd::set1(beta ? beta[c] : 0.0f);
    Simd::V ah = Simd::zero(), bh = Simd::zero();
    for (int64_t i = off; i < off + kStatChunk; i += W) {
      __builtin_prefetch(xr + i + kPrefetchAhead);
      __builtin_prefetch(dyr + i + kPrefetchAhead);
      const Simd::V dev = Simd::sub(Simd::load(xr + i), mv);
      const Simd::V h = Simd::mul(Simd::load(dyr + i), silu_grad_v(Simd::fmadd(dev, gr, bb)));
      ah = Simd::add(ah, h);
      bh = Simd::fmadd(h, dev, bh);
      Simd::store(dxr + i, h);
    }
    out[k - k0] = {static_cast<double>(gc) * static_cast<double>(Simd::hsum(ah)),
                   static_cast<double>(gc) * static_cast<double>(Simd::hsum(bh))};
  }
}

// Its final pass over elements [e0, e1): dx (holding h) = rstd gamma h +
// kx (x - mean) + k0, the coefficients of norm_rows_vjp from the row's sums.
void silu_vjp_final_range(const float* xr, float* dxr, const float* gamma, int64_t cg, int64_t s,
                          int64_t e0, int64_t e1, float mean, float rstd, double sg, double sgx,
                          bool stream) {
  constexpr int W = Simd::kW;
  if (e0 >= e1) return;
  const double inv_m = 1.0 / static_cast<double>(cg * s);
  const double rstd_d = rstd;
  const double mg = sg * inv_m, mgxh = sgx * rstd * inv_m;
  const Simd::V kx = Simd::set1(static_cast<float>(-rstd_d * rstd_d * mgxh));
  const Simd::V k0 = Simd::set1(static_cast<float>(-rstd_d * mg));
  const Simd::V mv = Simd::set1(mean);
  for (int64_t c = (e1 - 1) / s; c >= e0 / s; --c) {
    const int64_t lo = std::max(e0, c * s), hi = std::min(e1, (c + 1) * s);
    const Simd::V rv = Simd::set1(rstd * (gamma ? gamma[c] : 1.0f));
    for (int64_t off = lo; off < hi; off += W) {
      const int64_t left = std::min<int64_t>(W, hi - off);
      const Simd::V t = Simd::fmadd(Simd::sub(Simd::load(xr + off, left), mv), kx, k0);
      const Simd::V v = Simd::fmadd(Simd::load(dxr + off, left), rv, t);
      if (stream && left == W && reinterpret_cast<uintptr_t>(dxr + off) % 64 == 0)
        Simd::store_stream(dxr + off, v);
      else
        Simd::store(dxr + off, v, left);
    }
  }
  if (stream) Simd::store_fence();
}

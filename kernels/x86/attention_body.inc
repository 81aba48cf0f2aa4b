// Tiled attention kernels over `Simd`, compiled per ISA by
// f32_attention_<isa>.cpp. A tile is 4 query rows x BK = 4 vectors of keys.

namespace {

constexpr int W = Simd::kW;
constexpr int64_t BK = 4 * W;
constexpr int64_t kMaxD = 1024;
constexpr float kNegInf = -__builtin_inff();

// S[r][c] = sum_d qp[r][d] * kt[d][c] for the first NV vectors (NV * W keys)
// of one packed key block (d x BK); the rest of s is left as it was.
// Pins a loaded vector in a register: without it GCC folds the load into
// every FMA that reads it (4 loads per vector instead of 1), and the tiles
// become load-port bound (perf annotate: 20 loads per 16 FMAs).
inline Simd::V in_register(Simd::V v) {
  __asm__("" : "+v"(v));
  return v;
}

// The whole-row softmax and the VJP work in base 2: log2(e) is folded into
// the scaled q rows (forward) or the packed K (VJP), so p = 2^(s2 - m2) takes
// Simd::exp2 (AVX-512: vreduceps + degree 5 + vscalefps, 8 ops with the
// subtraction) instead of exp's clamps and two-part ln 2 reduction (16).
// The rounding of the folded factor costs ~|s| * 6e-8 relative on p.
constexpr float kLog2e = 1.44269504088896341f;
constexpr double kLn2 = 0.693147180559945309;
template <typename S = Simd>
inline typename S::V exp2_v(typename S::V x) {
  if constexpr (requires { S::exp2(x); })
    return S::exp2(x);
  else  // AVX2 has no vreduceps / vscalefps: exp of x ln 2
    return S::exp(S::mul(x, S::set1(static_cast<float>(kLn2))));
}

// With one vector of keys (a partial last block) 4 accumulators cannot hide
// the FMA latency: even and odd channels then go to two sets, added at the
// end (NC chains per row).
template <int NV>
[[gnu::always_inline]] inline void dot_tile_nv(const float* qp, int64_t d, const float* kt,
                                               float* s) {
  constexpr int NC = NV == 1 ? 2 : 1;
  Simd::V acc[NC][4][NV];
  for (int x = 0; x < NC; ++x)
    for (int r = 0; r < 4; ++r)
      for (int u = 0; u < NV; ++u) acc[x][r][u] = Simd::zero();
  int64_t c = 0;
  for (; c + NC <= d; c += NC)
    for (int x = 0; x < NC; ++x) {
      const float* kr = kt + (c + x) * BK;
      Simd::V k[NV];
      for (int u = 0; u < NV; ++u) {
        k[u] = in_register(Simd::load(kr + u * W));
      }
      for (int r = 0; r < 4; ++r) {
        const Simd::V b = Simd::set1(qp[r * d + c + x]);
        for (int u = 0; u < NV; ++u) acc[x][r][u] = Simd::fmadd(b, k[u], acc[x][r][u]);
      }
    }
  for (; c < d; ++c) {
    const float* kr = kt + c * BK;
    for (int r = 0; r < 4; ++r) {
      const Simd::V b = Simd::set1(qp[r * d + c]);
      for (int u = 0; u < NV; ++u)
        acc[0][r][u] = Simd::fmadd(b, Simd::load(kr + u * W), acc[0][r][u]);
    }
  }
  for (int r = 0; r < 4; ++r)
    for (int u = 0; u < NV; ++u) {
      Simd::V t = acc[0][r][u];
      for (int x = 1; x < NC; ++x) t = Simd::add(t, acc[x][r][u]);
      Simd::store(s + r * BK + u * W, t);
    }
}

// The horizontal max / sum of 4 rows' vectors into out[0..3]: the four
// reductions at once where the ISA has Simd::hmax4 / hsum4 (shorter
// latency than four chains of shuffles), else one by one.
template <typename S = Simd>
inline void hmax_rows(const typename S::V* v, float* out) {
  if constexpr (requires { S::hmax4(v[0], v[1], v[2], v[3]); }) {
    const typename S::V m = S::hmax4(v[0], v[1], v[2], v[3]);
    alignas(64) float t[S::kW];
    S::store(t, m);
    for (int r = 0; r < 4; ++r) out[r] = t[r * S::kW / 4];
  } else {
    for (int r = 0; r < 4; ++r) out[r] = S::hmax(v[r]);
  }
}
template <typename S = Simd>
inline void hsum_rows(const typename S::V* v, float* out) {
  if constexpr (requires { S::hsum4(v[0], v[1], v[2], v[3]); }) {
    const typename S::V m = S::hsum4(v[0], v[1], v[2], v[3]);
    alignas(64) float t[S::kW];
    S::store(t, m);
    for (int r = 0; r < 4; ++r) out[r] = t[r * S::kW / 4];
  } else {
    for (int r = 0; r < 4; ++r) out[r] = S::hsum(v[r]);
  }
}

// Vectors of a block that hold live keys: a partial last block (the 77
// text tokens of cross-attention) computes only those.
inline int live_vectors(int64_t n) {
  return static_cast<int>((n + W - 1) / W);
}

inline void dot_tile(const float* qp, int64_t d, const float* kt, float* s, int nv = 4) {
  switch (nv) {
    case 1:
      return dot_tile_nv<1>(qp, d, kt, s);
    case 2:
      return dot_tile_nv<2>(qp, d, kt, s);
    case 3:
      return dot_tile_nv<3>(qp, d, kt, s);
    default:
      return dot_tile_nv<4>(qp, d, kt, s);
  }
}

// -inf for keys past the end and (causal) keys after the query.
inline void mask_tile(const AttnDims& a, int64_t i0, int64_t j0, float* s, int nv = 4) {
  const bool tail = j0 + BK > a.lk;
  const bool diag = a.causal && j0 + BK - 1 > i0;
  if (!tail && !diag) return;
  for (int r = 0; r < 4; ++r)
    for (int64_t c = 0; c < nv * W; ++c) {
      const int64_t j = j0 + c;
      if (j >= a.lk || (a.causal && j > i0 + r)) s[r * BK + c] = kNegInf;
    }
}

// Scaled query rows i0..i0+3 of head h (zeros past Lq) into qp (4 x d).
inline int64_t load_rows(const float* src, int64_t ld, int64_t len, int64_t d, int64_t i0,
                         float mul, float* dst) {
  const int64_t rows = std::min<int64_t>(4, len - i0);
  const Simd::V m = Simd::set1(mul);
  for (int r = 0; r < 4; ++r) {
    if (r >= rows) {
      std::fill(dst + r * d, dst + (r + 1) * d, 0.0f);
      continue;
    }
    const float* sr = src + (i0 + r) * ld;
    for (int64_t c = 0; c < d; c += W)
      Simd::store(dst + r * d + c, Simd::mul(Simd::load(sr + c, d - c), m), d - c);
  }
  return rows;
}

inline int64_t key_end(const AttnDims& a, int64_t i0, int64_t rows) {
  return a.causal ? std::min(a.lk, i0 + rows) : a.lk;
}

// One key's FMAs of accumulate_rows_nv into the accumulator set o.
template <int NV, bool Pin>
[[gnu::always_inline]] inline void rows_step(const float* p, int64_t j, const float* vr,
                                             int64_t last, Simd::V (&o)[4][NV]) {
  Simd::V vv[NV];
  for (int u = 0; u < NV; ++u) {
    vv[u] = Simd::load(vr + u * W, u == NV - 1 ? last : W);
    if constexpr (Pin) vv[u] = in_register(vv[u]);
  }
  for (int r = 0; r < 4; ++r) {
    const Simd::V pb = Simd::set1(p[r * BK + j]);
    for (int u = 0; u < NV; ++u) o[r][u] = Simd::fmadd(pb, vv[u], o[r][u]);
  }
}

// acc[r][c0..c0+left) += sum_{j < n} p[r][j] * rows_[j][c0..c0+left), NV = ceil(left / W)
// vectors: only live vectors are computed (head dim 40 = 2.5 vectors).
template <int NV>
[[gnu::always_inline]] inline void accumulate_rows_nv(const float* p, int64_t n, const float* rows_,
                                                      int64_t ld, int64_t c0, int64_t left,
                                                      float* acc, int64_t acc_ld,
                                                      bool init = false) {
  const int64_t last = left - (NV - 1) * W;  // lanes of the last vector
  // One vector of channels (head dims <= W: the small diffusion config's 8 /
  // 12 / 16; the last 16 channels of d 80) would leave 4 dependency chains:
  // odd keys then go to a second accumulator set e, added at the end. Two
  // named sets: as one array indexed by a loop over the sets, GCC kept the
  // second set on the stack (a store and reload per FMA; perf annotate at
  // 256x77 d 80: that pass's hottest instructions).
  constexpr bool two = NV == 1;
  Simd::V o[4][NV], e[4][NV];
  for (int r = 0; r < 4; ++r)
    for (int u = 0; u < NV; ++u) {
      o[r][u] =
          init ? Simd::zero() : Simd::load(acc + r * acc_ld + c0 + u * W, u == NV - 1 ? last : W);
      e[r][u] = Simd::zero();
    }
  int64_t j = 0;
  if constexpr (two) {
    for (; j + 2 <= n; j += 2) {
      rows_step<NV, true>(p, j, rows_ + j * ld + c0, last, o);
      rows_step<NV, true>(p, j + 1, rows_ + (j + 1) * ld + c0, last, e);
    }
  } else {
    for (; j + 1 <= n; ++j) rows_step<NV, true>(p, j, rows_ + j * ld + c0, last, o);
  }
  for (; j < n; ++j) rows_step<NV, false>(p, j, rows_ + j * ld + c0, last, o);
  for (int r = 0; r < 4; ++r)
    for (int u = 0; u < NV; ++u) {
      const Simd::V t = two ? Simd::add(o[r][u], e[r][u]) : o[r][u];
      Simd::store(acc + r * acc_ld + c0 + u * W, t, u == NV - 1 ? last : W);
    }
}

// acc[r][0..d) += sum_{j < n} p[r][j] * rows_[j][0..d)  (rows_ with stride ld).
// init: acc starts from zero (its old contents are not read).
inline void accumulate_rows(const float* p, int64_t n, const float* rows_, int64_t ld, int64_t d,
                            float* acc, int64_t acc_ld, bool init = false) {
  for (int64_t c0 = 0; c0 < d; c0 += 4 * W) {
    const int64_t left = std::min<int64_t>(4 * W, d - c0);
    switch ((left + W - 1) / W) {
      case 1:
        accumulate_rows_nv<1>(p, n, rows_, ld, c0, left, acc, acc_ld, init);
        break;
      case 2:
        accumulate_rows_nv<2>(p, n, rows_, ld, c0, left, acc, acc_ld, init);
        break;
      case 3:
        accumulate_rows_nv<3>(p, n, rows_, ld, c0, left, acc, acc_ld, init);
        break;
      default:
        accumulate_rows_nv<4>(p, n, rows_, ld, c0, left, acc, acc_ld, init);
        break;
    }
  }
}

// accumulate_rows over V in panels (attn_pack_panels; len rows per panel),
// keys j0 .. j0 + n - 1: each pass reads one panel's rows contiguously.
inline void accumulate_panels(const float* p, int64_t n, const float* pan, int64_t len, int64_t j0,
                              int64_t d, float* acc, int64_t acc_ld) {
  for (int64_t c0 = 0; c0 < d; c0 += 4 * W) {
    const int64_t w = std::min<int64_t>(4 * W, d - c0);
    // row j of the panel at rows + j * w + c0 (accumulate_rows_nv adds c0)
    const float* rows = pan + c0 * len + j0 * w - c0;
    switch ((w + W - 1) / W) {
      case 1:
        accumulate_rows_nv<1>(p, n, rows, w, c0, w, acc, acc_ld);
        break;
      case 2:
        accumulate_rows_nv<2>(p, n, rows, w, c0, w, acc, acc_ld);
        break;
      case 3:
        accumulate_rows_nv<3>(p, n, rows, w, c0, w, acc, acc_ld);
        break;
      default:
        accumulate_rows_nv<4>(p, n, rows, w, c0, w, acc, acc_ld);
        break;
    }
  }
}

// dst[j][0..d) += sum_{i < nr} w[i][j] * rows_[i][0..d) for keys
// j0..j0+KJ-1 and NV vectors of channels from e: KJ x NV accumulators stay
// in registers across the nr rows (w rows of BK, rows_ of stride d).
template <int KJ, int NV>
[[gnu::always_inline]] inline void rank_block(const float* w, int64_t nr, const float* rows_,
                                              int64_t d, int64_t j0, int64_t e, float* dst,
                                              int64_t ld, bool init) {
  const int64_t last = std::min<int64_t>(W, d - e - (NV - 1) * W);  // lanes of the last vector
  Simd::V acc[KJ][NV];
  for (int kk = 0; kk < KJ; ++kk)
    for (int u = 0; u < NV; ++u)
      acc[kk][u] = init ? Simd::zero()
                        : Simd::load(dst + (j0 + kk) * ld + e + u * W, u == NV - 1 ? last : W);
  for (int64_t i = 0; i < nr; ++i) {
    Simd::V rv[NV];
    for (int u = 0; u < NV; ++u) {
      rv[u] = in_register(Simd::load(rows_ + i * d + e + u * W, u == NV - 1 ? last : W));
    }
    for (int kk = 0; kk < KJ; ++kk) {
      const Simd::V b = Simd::set1(w[i * BK + j0 + kk]);
      for (int u = 0; u < NV; ++u) acc[kk][u] = Simd::fmadd(b, rv[u], acc[kk][u]);
    }
  }
  for (int kk = 0; kk < KJ; ++kk)
    for (int u = 0; u < NV; ++u)
      Simd::store(dst + (j0 + kk) * ld + e + u * W, acc[kk][u], u == NV - 1 ? last : W);
}

template <int KJ>
inline void rank_keys(const float* w, int64_t nr, const float* rows_, int64_t d, int64_t j0,
                      float* dst, int64_t ld, bool init) {
  for (int64_t e = 0; e < d; e += 4 * W) {
    switch (std::min<int64_t>(4, (d - e + W - 1) / W)) {
      case 1:
        rank_block<KJ, 1>(w, nr, rows_, d, j0, e, dst, ld, init);
        break;
      case 2:
        rank_block<KJ, 2>(w, nr, rows_, d, j0, e, dst, ld, init);
        break;
      case 3:
        rank_block<KJ, 3>(w, nr, rows_, d, j0, e, dst, ld, init);
        break;
      default:
        rank_block<KJ, 4>(w, nr, rows_, d, j0, e, dst, ld, init);
        break;
    }
  }
}

// dst[j][0..d) += sum_{i < nr} w[i][j] * rows_[i][0..d) for the block's n
// keys, rows i in order (the same summation order as one row at a time).
// init: dst starts from zero (its old contents are not read).
inline void rank_update(const float* w, int64_t nr, int64_t n, const float* rows_, int64_t d,
                        float* dst, int64_t ld, bool init = false) {
  int64_t j = 0;
  for (; j + 4 <= n; j += 4) rank_keys<4>(w, nr, rows_, d, j, dst, ld, init);
  for (; j < n; ++j) rank_keys<1>(w, nr, rows_, d, j, dst, ld, init);
}

// Small head dims (attn_small_head): dst^T[c][j] += sum_{i < nr} w[i][j] *
// rows_[i][c] with keys in the lanes; dst is one packed key block (d x BK,
// like attn_pack's), w rows of BK (lanes past the block's keys are zero),
// rows_ of stride d. CH channels x NV key vectors from vector u0 stay in
// registers across the nr rows; each element sums the rows in order with
// the same products as rank_update, so the results are identical.
constexpr int kRankCh = W == 16 ? 8 : 4;  // CH x 2 accumulators: 16 of 32 / 8 of 16 registers

template <int NV, int CH>
[[gnu::always_inline]] inline void rank_t_block(const float* w, int64_t nr, int u0,
                                                const float* rows_, int64_t d, int64_t c0,
                                                float* dst) {
  Simd::V acc[CH][NV];
  for (int c = 0; c < CH; ++c)
    for (int u = 0; u < NV; ++u) acc[c][u] = Simd::load(dst + (c0 + c) * BK + (u0 + u) * W);
  for (int64_t i = 0; i < nr; ++i) {
    Simd::V wv[NV];
    for (int u = 0; u < NV; ++u) wv[u] = in_register(Simd::load(w + i * BK + (u0 + u) * W));
    const float* rr = rows_ + i * d + c0;
    for (int c = 0; c < CH; ++c) {
      const Simd::V b = Simd::set1(rr[c]);
      for (int u = 0; u < NV; ++u) acc[c][u] = Simd::fmadd(b, wv[u], acc[c][u]);
    }
  }
  for (int c = 0; c < CH; ++c)
    for (int u = 0; u < NV; ++u) Simd::store(dst + (c0 + c) * BK + (u0 + u) * W, acc[c][u]);
}

template <int NV, int CH = kRankCh>
inline void rank_t_channels(int64_t ch, const float* w, int64_t nr, int u0, const float* rows_,
                            int64_t d, int64_t c0, float* dst) {
  if constexpr (CH > 0) {
    if (ch == CH) return rank_t_block<NV, CH>(w, nr, u0, rows_, d, c0, dst);
    return rank_t_channels<NV, CH - 1>(ch, w, nr, u0, rows_, d, c0, dst);
  }
}

// The block's live key vectors (nb keys), for all d channels.
inline void rank_update_t(const float* w, int64_t nr, int64_t nb, const float* rows_, int64_t d,
                          float* dst) {
  const int nv = live_vectors(nb);
  for (int64_t c0 = 0; c0 < d; c0 += kRankCh) {
    const int64_t ch = std::min<int64_t>(kRankCh, d - c0);
    int u = 0;
    for (; u + 2 <= nv; u += 2) rank_t_channels<2>(ch, w, nr, u, rows_, d, c0, dst);
    if (u < nv) rank_t_channels<1>(ch, w, nr, u, rows_, d, c0, dst);
  }
}

// dQ for head dims <= W / 2 (AVX-512: the small config's 8): one row of
// d channels would fill half a vector, so each vector holds two keys' rows
// (kc: the head's K rows, W / 2 channels each, zero past d and past Lk) and
// each FMA takes two keys' weights (lanes 2q, 2q + 1 of a dS vector spread
// over the halves); even and odd pairs in two accumulator sets. acc rows
// (the first `rows`, d channels, stride acc_ld) += sum_{j < n} p[r][j] K[j];
// p lanes from n to the vector's end are zero.
constexpr int kPairD = W / 2;

template <int Q>
[[gnu::always_inline]] inline void pair_step(const Simd::V* sv, const float* kr, Simd::V (*o)[4]) {
  const Simd::V kv = in_register(Simd::load(kr + 2 * Q * kPairD));
  for (int r = 0; r < 4; ++r) o[Q & 1][r] = Simd::fmadd(Simd::dup_pair<Q>(sv[r]), kv, o[Q & 1][r]);
}
template <int... Q>
[[gnu::always_inline]] inline void pair_steps(std::integer_sequence<int, Q...>, const Simd::V* sv,
                                              const float* kr, Simd::V (*o)[4]) {
  (pair_step<Q>(sv, kr, o), ...);
}

inline void accumulate_pairs(const float* p, int64_t n, const float* kc, int64_t d, float* acc,
                             int64_t acc_ld, int64_t rows) {
  Simd::V o[2][4];
  for (int x = 0; x < 2; ++x)
    for (int r = 0; r < 4; ++r) o[x][r] = Simd::zero();
  const int nv = live_vectors(n);
  for (int u = 0; u < nv; ++u) {
    Simd::V sv[4];
    for (int r = 0; r < 4; ++r) sv[r] = in_register(Simd::load(p + r * BK + u * W));
    pair_steps(std::make_integer_sequence<int, kPairD>{}, sv, kc + u * W * kPairD, o);
  }
  if (d == kPairD && acc_ld == kPairD && rows == 4) {
    // Two rows per vector, unmasked: a masked load does not forward from the
    // masked store of the previous key block (perf annotate: the VJP's dQ
    // add was its hottest instruction); same sums, bit for bit.
    for (int r = 0; r < 4; r += 2) {
      float* dr = acc + r * kPairD;
      Simd::store(dr, Simd::add(Simd::load(dr), fold_halves2(Simd::add(o[0][r], o[1][r]),
                                                             Simd::add(o[0][r + 1], o[1][r + 1]))));
    }
    return;
  }
  for (int64_t r = 0; r < rows; ++r) {
    const Simd::V f = Simd::fold_halves(Simd::add(o[0][r], o[1][r]));
    float* dr = acc + r * acc_ld;
    Simd::store(dr, Simd::add(Simd::load(dr, d), f), d);
  }
}

// Forward P V for head dims <= kPairD: every key block of a whole-row tile
// (s: blocks of 4 x BK probabilities, kend keys; vc as kc above) with the
// accumulators in registers throughout; f[r] lanes [0, d) = row r's sum.
// (Per block, the rows' masked store and reload stalled the tile.)
inline void accumulate_pairs_whole(const float* s, int64_t kend, const float* vc, Simd::V* f) {
  Simd::V o[2][4];
  for (int x = 0; x < 2; ++x)
    for (int r = 0; r < 4; ++r) o[x][r] = Simd::zero();
  for (int64_t j0 = 0; j0 < kend; j0 += BK) {
    const float* p = s + (j0 / BK) * 4 * BK;
    const int nv = live_vectors(std::min<int64_t>(BK, kend - j0));
    for (int u = 0; u < nv; ++u) {
      Simd::V sv[4];
      for (int r = 0; r < 4; ++r) sv[r] = in_register(Simd::load(p + r * BK + u * W));
      pair_steps(std::make_integer_sequence<int, kPairD>{}, sv, vc + (j0 + u * W) * kPairD, o);
    }
  }
  for (int r = 0; r < 4; ++r) f[r] = Simd::fold_halves(Simd::add(o[0][r], o[1][r]));
}

// Inverse of attn_pack for the transposed small-head accumulators: src
// blocks of d x BK (keys in lanes) -> dst rows j (stride ld) for j < len,
// W keys x W channels at a time through transpose_tile (a scalar strided
// gather was ~12 % of the small-config VJP).
inline void unpack_rows(const float* src, int64_t len, int64_t d, float* dst, int64_t ld) {
  const int64_t blocks = (len + BK - 1) / BK;
  for (int64_t jb = 0; jb < blocks; ++jb) {
    const float* blk = src + jb * d * BK;
    for (int64_t kv = 0; kv < BK / W; ++kv) {
      const int64_t j0 = jb * BK + kv * W;
      const int64_t n = std::clamp<int64_t>(len - j0, 0, W);
      if (n == 0) break;
      for (int64_t e0 = 0; e0 < d; e0 += W) {
        const int64_t ne = std::min<int64_t>(W, d - e0);
        Simd::V r[W];
        for (int64_t i = 0; i < W; ++i)
          r[i] = i < ne ? Simd::load(blk + (e0 + i) * BK + kv * W) : Simd::zero();
        transpose_tile(r);
        for (int64_t i = 0; i < n; ++i) Simd::store(dst + (j0 + i) * ld + e0, r[i], ne);
      }
    }
  }
}

}  // namespace

int64_t attn_block_keys() {
  return BK;
}

int64_t attn_pair_dim() {
  return kPairD;
}

void attn_pack_panels(const float* src, int64_t ld, int64_t len, int64_t d, float* dst) {
  for (int64_t c0 = 0; c0 < d; c0 += 4 * W) {
    const int64_t w = std::min<int64_t>(4 * W, d - c0);
    float* pan = dst + c0 * len;
    for (int64_t j = 0; j < len; ++j)
      for (int64_t c = 0; c < w; c += W)
        Simd::store(pan + j * w + c, Simd::load(src + j * ld + c0 + c, w - c), w - c);
  }
}

void attn_pack_pairs(const float* src, int64_t ld, int64_t len, int64_t d, float* dst) {
  const int64_t padded = (len + BK - 1) / BK * BK;
  for (int64_t j = 0; j < padded; ++j)  // one masked load / store per key
    Simd::store(dst + j * kPairD, j < len ? Simd::load(src + j * ld, d) : Simd::zero(), kPairD);
}

// W keys x W channels at a time, transposed in registers (transpose_tile,
// defined per ISA); keys past len are zero.
void attn_pack(const float* src, int64_t ld, int64_t len, int64_t d, float* dst, float mul) {
  const int64_t blocks = (len + BK - 1) / BK;
  const Simd::V mv = Simd::set1(mul);
  for (int64_t jb = 0; jb < blocks; ++jb) {
    float* blk = dst + jb * d * BK;
    for (int64_t kv = 0; kv < BK / W; ++kv) {
      const int64_t j0 = jb * BK + kv * W;
      const int64_t n = std::clamp<int64_t>(len - j0, 0, W);  // live keys of this vector
      if (n == 0) {  // padding past the last key (77 = 64 + 13: 3 of the block's 4 vectors)
        for (int64_t c = 0; c < d; ++c) Simd::store(blk + c * BK + kv * W, Simd::zero());
        continue;
      }
      for (int64_t e0 = 0; e0 < d; e0 += W) {
        const int64_t ne = std::min<int64_t>(W, d - e0);
        Simd::V r[W];
        for (int64_t i = 0; i < W; ++i)
          r[i] = i < n ? Simd::mul(Simd::load(src + (j0 + i) * ld + e0, ne), mv) : Simd::zero();
        transpose_tile(r);
        for (int64_t c = 0; c < ne; ++c) Simd::store(blk + (e0 + c) * BK + kv * W, r[c]);
      }
    }
  }
}

// Key sequences up to kWholeRowKeys (every U-Net / VAE / 3-D U-Net shape:
// 77 text tokens, 8x8 .. 32x32 self-attention): all scores of the 4-row tile
// fit in L1 (16 KiB), so the softmax is done once per row over the whole
// row (two passes, exact), without the online rescaling and the per-block
// max / sum reductions. Longer sequences take the online path (O(d) state).
constexpr int64_t kWholeRowKeys = attn_whole_row_keys;

namespace {
// probs (or nullptr): the (Lq x Lk) map of this batch; head h adds P / H
// to the tile's rows (head 0 stores), so heads must run in order.
// hp (or nullptr): this head's probabilities saved for the VJP (64-key
// blocks, attn_saved_at; BK divides 64).
void fwd_tile_whole_row(const AttnDims& a, const float* qp, const float* kt, const float* vb,
                        int64_t ldv, int64_t rows, int64_t i0, int64_t h, float* acc, float* ob,
                        float* lse_row, float* probs, float* hp, const float* vc,
                        const float* vpan) {
  alignas(64) float s[(kWholeRowKeys / BK + 1) * 4 * BK];
  const int64_t kend = key_end(a, i0, rows);
  const int64_t blocks = (kend + BK - 1) / BK;
  for (int64_t jb = 0; jb < blocks; ++jb) {
    const int64_t j0 = jb * BK;
    const int nv = live_vectors(std::min<int64_t>(BK, kend - j0));
    dot_tile(qp, a.dk, kt + jb * a.dk * BK, s + jb * 4 * BK, nv);
    mask_tile(a, i0, j0, s + jb * 4 * BK, nv);
  }
  // The four rows interleaved: four independent max / sum chains.
  Simd::V mx[4], sum[4], bv[4];
  for (int r = 0; r < 4; ++r) mx[r] = Simd::set1(kNegInf);
  for (int64_t jb = 0; jb < blocks; ++jb) {
    const int nv = live_vectors(std::min<int64_t>(BK, kend - jb * BK));
    for (int u = 0; u < nv; ++u)
      for (int r = 0; r < 4; ++r)
        mx[r] = Simd::max(mx[r], Simd::load(s + jb * 4 * BK + r * BK + u * W));
  }
  float l[4];
  float m[4];
  hmax_rows(mx, m);
  for (int r = 0; r < 4; ++r) {
    // A NaN score may or may not win the max; either way exp(NaN - m) makes
    // l and the whole row NaN, as in the reference.
    bv[r] = Simd::set1(m[r] == kNegInf ? 0.0f : m[r]);
    sum[r] = Simd::zero();
  }
  for (int64_t jb = 0; jb < blocks; ++jb) {
    const int nv = live_vectors(std::min<int64_t>(BK, kend - jb * BK));
    for (int u = 0; u < nv; ++u)
      for (int r = 0; r < 4; ++r) {
        float* sr = s + jb * 4 * BK + r * BK + u * W;
        const Simd::V p = exp2_v(Simd::sub(Simd::load(sr), bv[r]));  // base 2: qp holds log2 e
        sum[r] = Simd::add(sum[r], p);
        Simd::store(sr, p);
      }
  }
  hsum_rows(sum, l);
  // vc: V's channels [dvr, dv) two keys per vector (head dims <= kPairD:
  // all of them; attn_pair_tail: the last kPairD), pv their rows of P V;
  // channels [0, dvr) row-wise into acc.
  Simd::V pv[4];
  const int64_t dvr = !vc ? a.dv : a.dv <= kPairD ? 0 : a.dv - kPairD;
  if (vc) accumulate_pairs_whole(s, kend, vc, pv);
  if (dvr > 0) {
    std::fill(acc, acc + 4 * a.dv, 0.0f);
    for (int64_t jb = 0; jb < blocks; ++jb) {
      const int64_t j0 = jb * BK;
      if (vpan)
        accumulate_panels(s + jb * 4 * BK, std::min<int64_t>(BK, kend - j0), vpan, a.lk, j0, dvr,
                          acc, a.dv);
      else
        accumulate_rows(s + jb * 4 * BK, std::min<int64_t>(BK, kend - j0), vb + j0 * ldv, ldv, dvr,
                        acc, a.dv);
    }
  }
  for (int64_t r = 0; r < rows; ++r) {
    const Simd::V inv = Simd::set1(1.0f / l[r]);
    if (vc) Simd::store(ob + (i0 + r) * ldv + dvr, Simd::mul(inv, pv[r]), a.dv - dvr);
    for (int64_t c = 0; c < dvr; c += W)
      Simd::store(ob + (i0 + r) * ldv + c, Simd::mul(inv, Simd::load(acc + r * a.dv + c, dvr - c)),
                  dvr - c);
    // scores in base 2: lse = m2 ln 2 + ln l
    lse_row[r] = m[r] == __builtin_inff()
                     ? m[r]
                     : static_cast<float>(static_cast<double>(m[r]) * kLn2 + std::log(l[r]));
  }
  if (hp)
    for (int64_t r = 0; r < rows; ++r) {
      const Simd::V sc = Simd::set1(1.0f / l[r]);
      for (int64_t jb = 0; jb < blocks; ++jb) {
        const int64_t j0 = jb * BK, n = std::min<int64_t>(BK, kend - j0);
        const float* sr = s + jb * 4 * BK + r * BK;
        float* pr = hp + attn_saved_at(a.lq, i0 + r, j0);
        for (int64_t c = 0; c < n; c += W)
          Simd::store(pr + c, Simd::mul(sc, Simd::load(sr + c)), n - c);
      }
      // causal keys after the tile, and the padding of the last block: 0
      const int64_t pad = (a.lk + attn_saved_block - 1) / attn_saved_block * attn_saved_block;
      for (int64_t j = kend; j < pad;) {
        const int64_t len = std::min(attn_saved_block - j % attn_saved_block, pad - j);
        std::fill_n(hp + attn_saved_at(a.lq, i0 + r, j), len, 0.0f);
        j += len;
      }
    }
  if (!probs) return;
  const float inv_h = 1.0f / static_cast<float>(a.h);
  for (int64_t r = 0; r < rows; ++r) {
    float* pr = probs + (i0 + r) * a.lk;
    if (!std::isfinite(lse_row[r])) {  // NaN or +Inf scores: the whole row is NaN (as torch)
      std::fill(pr, pr + a.lk, __builtin_nanf(""));
      continue;
    }
    const Simd::V sc = Simd::set1(inv_h / l[r]);
    for (int64_t jb = 0; jb < blocks; ++jb) {
      const int64_t j0 = jb * BK, n = std::min<int64_t>(BK, kend - j0);
      const float* sr = s + jb * 4 * BK + r * BK;
      for (int64_t c = 0; c < n; c += W) {
        const Simd::V p = Simd::mul(sc, Simd::load(sr + c));
        Simd::store(pr + j0 + c, h == 0 ? p : Simd::add(Simd::load(pr + j0 + c, n - c), p), n - c);
      }
    }
    if (h == 0) std::fill(pr + kend, pr + a.lk, 0.0f);  // causal: keys after the tile
  }
}
}  // namespace

namespace {
// Lk > kWholeRowKeys: the online (FlashAttention) recurrence over key
// blocks, O(d) state per row (qp: the tile's rows scaled by `scale`).
void fwd_tile_online(const AttnDims& a, const float* qp, const float* kt, const float* v, int64_t b,
                     int64_t h, int64_t i0, int64_t rows, float* acc, float* out, float* lse) {
  alignas(64) float s[4 * BK];
  const int64_t ldv = a.h * a.dv;
  std::fill(acc, acc + 4 * a.dv, 0.0f);
  float m[4] = {kNegInf, kNegInf, kNegInf, kNegInf}, l[4] = {0, 0, 0, 0};
  const int64_t kend = key_end(a, i0, rows);
  const float* vb = v + b * a.lk * ldv + h * a.dv;
  for (int64_t j0 = 0; j0 < kend; j0 += BK) {
    const int nv = live_vectors(std::min<int64_t>(BK, kend - j0));
    dot_tile(qp, a.dk, kt + (j0 / BK) * a.dk * BK, s, nv);
    mask_tile(a, i0, j0, s, nv);
    for (int r = 0; r < 4; ++r) {
      float* sr = s + r * BK;
      Simd::V mx = Simd::load(sr);
      for (int u = 1; u < nv; ++u) mx = Simd::max(mx, Simd::load(sr + u * W));
      // A NaN score may or may not win the max; either way exp(NaN - m) makes
      // l and the whole row NaN, as in the reference.
      const float mt = Simd::hmax(mx);
      const float mn = std::max(m[r], mt);
      // a row with every key so far masked keeps m = -inf and p = 0
      const float base = mn == kNegInf ? 0.0f : mn;
      const float corr = m[r] == kNegInf ? 0.0f : std::exp(m[r] - base);
      Simd::V sum = Simd::zero();
      const Simd::V bv = Simd::set1(base);
      for (int u = 0; u < nv; ++u) {
        const Simd::V p = Simd::exp(Simd::sub(Simd::load(sr + u * W), bv));
        sum = Simd::add(sum, p);
        Simd::store(sr + u * W, p);
      }
      l[r] = l[r] * corr + Simd::hsum(sum);
      m[r] = mn;
      if (corr != 1.0f) {
        const Simd::V cv = Simd::set1(corr);
        for (int64_t c = 0; c < a.dv; c += W)
          Simd::store(acc + r * a.dv + c, Simd::mul(cv, Simd::load(acc + r * a.dv + c, a.dv - c)),
                      a.dv - c);
      }
    }
    accumulate_rows(s, std::min<int64_t>(BK, kend - j0), vb + j0 * ldv, ldv, a.dv, acc, a.dv);
  }
  float* ob = out + b * a.lq * ldv + h * a.dv;
  for (int64_t r = 0; r < rows; ++r) {
    const Simd::V inv = Simd::set1(1.0f / l[r]);
    for (int64_t c = 0; c < a.dv; c += W)
      Simd::store(ob + (i0 + r) * ldv + c, Simd::mul(inv, Simd::load(acc + r * a.dv + c, a.dv - c)),
                  a.dv - c);
    lse[(b * a.h + h) * a.lq + i0 + r] = m[r] == __builtin_inff() ? m[r] : m[r] + std::log(l[r]);
  }
}
}  // namespace

namespace {
// Touches every cache line of rows [i0, i1) x channels [0, d) (stride ld),
// for reading (RW 0) or writing (RW 1).
template <int RW = 0>
inline void prefetch_rows(const float* src, int64_t ld, int64_t i0, int64_t i1, int64_t d) {
  for (int64_t i = i0; i < i1; ++i) {
    const float* r = src + i * ld;
    for (int64_t c = 0; c < d; c += 16) __builtin_prefetch(r + c, RW);
    __builtin_prefetch(r + d - 1, RW);
  }
}
}  // namespace

void attn_fwd_tiles(const AttnDims& a, const float* q, const float* kt, const float* v, int64_t b,
                    int64_t h, int64_t i_begin, int64_t i_end, float* out, float* lse, float* probs,
                    float* head_probs, const float* vc, const float* vpan) {
  alignas(64) float qp[4 * kMaxD];
  alignas(64) float acc[4 * kMaxD];
  const int64_t ldq = a.h * a.dk, ldv = a.h * a.dv;
  const bool whole = a.lk <= kWholeRowKeys;
  // whole rows: scores in base 2 (exp2_v), log2 e folded into the q rows
  const float qmul = whole ? a.scale * kLog2e : a.scale;
  const float* qb = q + b * a.lq * ldq + h * a.dk;
  float* ob = out + b * a.lq * ldv + h * a.dv;
  for (int64_t i0 = i_begin; i0 < i_end; i0 += 4) {
    // The next tile's q rows, one tile ahead: a head's d channels are a
    // few cache lines of each H*d-channel row, read from L2 / L3 (perf
    // annotate at 1024x77 d 40: the scaled copy's loads were ~20 % of this
    // function). After the last tile, the next head's first rows (a task of
    // query-tile groups runs the heads in order over the same rows).
    // The tile's output rows likewise, for writing, before the tile's work.
    if (i0 + 4 < i_end)
      prefetch_rows(qb, ldq, i0 + 4, std::min(i_end, i0 + 8), a.dk);
    else if (h + 1 < a.h)
      prefetch_rows(qb + a.dk, ldq, i_begin, std::min(i_end, i_begin + 4), a.dk);
    if (whole) prefetch_rows<1>(ob, ldv, i0, std::min(i_end, i0 + 4), a.dv);
    const int64_t rows = load_rows(qb, ldq, a.lq, a.dk, i0, qmul, qp);
    if (whole)
      fwd_tile_whole_row(
          a, qp, kt, v + b * a.lk * ldv + h * a.dv, ldv, rows, i0, h, acc, ob,
          lse + (b * a.h + h) * a.lq + i0, probs ? probs + b * a.lq * a.lk : nullptr,
          head_probs ? head_probs + (b * a.h + h) * attn_saved_head_floats(a.lq, a.lk) : nullptr,
          vc, vpan);
    else
      fwd_tile_online(a, qp, kt, v, b, h, i0, rows, acc, out, lse);
  }
}
void attn_probs_tile(const AttnDims& a, const float* q, const float* kt, const float* lse,
                     int64_t b, int64_t h, int64_t i0, float* probs) {
  alignas(64) float qp[4 * kMaxD];
  alignas(64) float s[4 * BK];
  const int64_t ldq = a.h * a.dk;
  const int64_t rows = load_rows(q + b * a.lq * ldq + h * a.dk, ldq, a.lq, a.dk, i0, a.scale, qp);
  const float inv_h = 1.0f / static_cast<float>(a.h);
  for (int64_t j0 = 0; j0 < a.lk; j0 += BK) {
    dot_tile(qp, a.dk, kt + (j0 / BK) * a.dk * BK, s);
    mask_tile(a, i0, j0, s);
    const int64_t n = std::min<int64_t>(BK, a.lk - j0);
    for (int64_t r = 0; r < rows; ++r) {
      const float lr = lse[(b * a.h + h) * a.lq + i0 + r];
      // non-finite lse (NaN or +Inf scores): the whole row is NaN, as in the reference
      const Simd::V lv = Simd::set1(std::isfinite(lr) ? lr : __builtin_nanf("")),
                    hv = Simd::set1(inv_h);
      float* pr = probs + (b * a.lq + i0 + r) * a.lk + j0;
      for (int64_t c = 0; c < n; c += W) {
        const Simd::V p = Simd::mul(hv, Simd::exp(Simd::sub(Simd::load(s + r * BK + c), lv)));
        Simd::store(pr + c, h == 0 ? p : Simd::add(Simd::load(pr + c, n - c), p), n - c);
      }
    }
  }
}

void attn_bwd_head(const AttnDims& a, const float* q, const float* k, const float* v,
                   const float* out, const float* lse, const float* dout, const float* dlse,
                   const float* dprobs, int64_t b, int64_t h, float* kt, float* vt, float* dq,
                   float* dk, float* dv, int64_t i_begin, int64_t i_end, float* dk_part,
                   float* dv_part, float* rows_buf, const float* head_probs, float* dkv_t) {
  // kRows query rows per rank update of dK/dV (P and dS of the group are
  // kept), so the dK/dV block accumulators are loaded and stored once per
  // kRows queries.
  constexpr int64_t kRows = 64;
  alignas(64) float pc[kRows * BK];
  alignas(64) float dsc[kRows * BK];
  alignas(64) float dqt[4 * kMaxD];  // dQ rows of a partial tile
  alignas(64) float s[4 * BK];
  const int64_t ldk = a.h * a.dk, ldv = a.h * a.dv;
  const float* qb = q + b * a.lq * ldk + h * a.dk;
  const float* kb = k + b * a.lk * ldk + h * a.dk;
  const float* vb = v + b * a.lk * ldv + h * a.dv;
  const float* ob = out + b * a.lq * ldv + h * a.dv;
  const float* gb = dout ? dout + b * a.lq * ldv + h * a.dv : nullptr;
  // only S = q k^T reads kt: packed times log2 e, so that P = 2^(S2 - lse2)
  if (!head_probs) attn_pack(kb, ldk, a.lk, a.dk, kt, kLog2e);
  attn_pack(vb, ldv, a.lk, a.dv, vt, 1.0f);
  // dK/dV go to the output rows of this head, or to a private partial sum
  // (lk x d, packed) when the head's queries are split over threads.
  float* dkb = dk ? (dk_part ? dk_part : dk + b * a.lk * ldk + h * a.dk) : nullptr;
  float* dvb = dv ? (dv_part ? dv_part : dv + b * a.lk * ldv + h * a.dv) : nullptr;
  const int64_t ldk_out = dk_part ? a.dk : ldk, ldv_out = dv_part ? a.dv : ldv;
  // Small head dims: dK^T / dV^T accumulate in dkv_t (keys in lanes) and are
  // written to dkb / dvb at the end.
  const int64_t lkp = (a.lk + BK - 1) / BK * BK;
  float* dkt = dkv_t && dkb ? dkv_t : nullptr;
  float* dvt = dkv_t && dvb ? dkv_t + a.dk * lkp : nullptr;
  // head dims <= kPairD: K rows of kPairD channels for the paired dQ
  float* kc = dkv_t && dq && a.dk <= kPairD ? dkv_t + (a.dk + a.dv) * lkp : nullptr;
  if (kc) attn_pack_pairs(kb, ldk, a.lk, a.dk, kc);
  // Without a causal mask every key block's first rank update (the head's
  // first query group) and every query tile's first dQ update (key block 0)
  // write all their rows: they start from zero instead of reading rows
  // zeroed here (the zeroing stalled on the rows' cache misses: perf, 64^2
  // d 160 saved-P VJP, memset 15 % of the samples).
  const bool fresh = !a.causal && !dkv_t;
  if (dkv_t) {
    std::fill(dkv_t, dkv_t + (a.dk + a.dv) * lkp, 0.0f);
  } else if (!fresh) {
    for (int64_t j = 0; j < a.lk; ++j) {
      if (dkb) std::fill(dkb + j * ldk_out, dkb + j * ldk_out + a.dk, 0.0f);
      if (dvb) std::fill(dvb + j * ldv_out, dvb + j * ldv_out + a.dv, 0.0f);
    }
  }
  const float inv_h = 1.0f / static_cast<float>(a.h);
  float* dqb = dq ? dq + b * a.lq * ldk + h * a.dk : nullptr;
  // Saved probabilities of this head: P is read, not recomputed from q k^T.
  const float* hpb =
      head_probs ? head_probs + (b * a.h + h) * attn_saved_head_floats(a.lq, a.lk) : nullptr;
  // Key blocks outermost, query tiles inside: a block's K, V, dK and dV stay
  // in cache while the queries stream past, instead of the whole K, V, dK
  // and dV streaming once per 4 queries (which made large heads memory
  // bound). The sums keep their order: dK/dV over query rows, dQ over key
  // blocks. kChunk query rows per pass bound the row statistics.
  constexpr int64_t kChunk = attn_bwd_chunk_rows;
  const bool small = attn_small_head(a.dk, a.dv);
  alignas(64) float lrs[kChunk], dds[kChunk];
  for (int64_t c0 = i_begin; c0 < i_end; c0 += kChunk) {
    const int64_t c1 = std::min(i_end, c0 + kChunk);
    // The chunk's scaled q rows and dO rows, row-major and zero-padded to
    // whole tiles: copied once, not once per key block.
    const int64_t cn = (c1 - c0 + 3) / 4 * 4;
    float* qpc = rows_buf;
    float* gpc = rows_buf + cn * a.dk;
    for (int64_t i0 = c0; i0 < c1; i0 += 4) {
      // q, dO and O rows stream from L3 / DRAM (a head's few cache lines of
      // each row; perf annotate at 1024x77 d 40: their loads were ~20 % of
      // this function): prefetched two tiles ahead.
      // (Not for small heads, whose rows are in cache and whose tiles are so
      // short that the prefetches cost: 256² d 8 saved-P VJP 0.92x.)
      const int64_t p0 = std::min(c1, i0 + 8), p1 = small ? p0 : std::min(c1, i0 + 12);
      prefetch_rows(qb, ldk, p0, p1, a.dk);
      if (gb) {
        prefetch_rows(gb, ldv, p0, p1, a.dv);
        prefetch_rows(ob, ldv, p0, p1, a.dv);
      }
      load_rows(qb, ldk, c1, a.dk, i0, a.scale, qpc + (i0 - c0) * a.dk);
      if (gb)
        load_rows(gb, ldv, c1, a.dv, i0, 1.0f, gpc + (i0 - c0) * a.dv);
      else
        std::fill(gpc + (i0 - c0) * a.dv, gpc + (i0 - c0 + 4) * a.dv, 0.0f);
    }
    for (int64_t i0 = c0; i0 < c1; i0 += 4) {
      const int64_t rows = std::min<int64_t>(4, c1 - i0);
      for (int r = 0; r < rows; ++r) {
        // lse in base 2, rounded once (the scores S2 carry log2 e through kt)
        lrs[i0 - c0 + r] =
            static_cast<float>(static_cast<double>(lse[(b * a.h + h) * a.lq + i0 + r]) / kLn2);
        float d0 = 0;  // <dO_i, O_i>: lanes in f32, one reduction per row
        if (gb) {
          Simd::V acc = Simd::zero();
          for (int64_t c = 0; c < a.dv; c += W)
            acc = Simd::fmadd(Simd::load(gb + (i0 + r) * ldv + c, a.dv - c),
                              Simd::load(ob + (i0 + r) * ldv + c, a.dv - c), acc);
          d0 = Simd::hsum(acc);
        }
        if (dlse) d0 -= dlse[(b * a.h + h) * a.lq + i0 + r];
        dds[i0 - c0 + r] = d0;
      }
      const int64_t kend = key_end(a, i0, rows);
      if (dprobs) {  // D_i += (1/H) sum_j P_ij dA_ij
        Simd::V pda[4] = {Simd::zero(), Simd::zero(), Simd::zero(), Simd::zero()};
        for (int64_t j0 = 0; j0 < kend; j0 += BK) {
          const int64_t n = std::min<int64_t>(BK, kend - j0);
          const int nv = live_vectors(n);
          if (!hpb) {
            dot_tile(qpc + (i0 - c0) * a.dk, a.dk, kt + (j0 / BK) * a.dk * BK, s, nv);
            mask_tile(a, i0, j0, s, nv);
          }
          for (int64_t r = 0; r < rows; ++r) {
            const float* da = dprobs + (b * a.lq + i0 + r) * a.lk + j0;
            const float* pr = hpb ? hpb + attn_saved_at(a.lq, i0 + r, j0) : nullptr;
            const Simd::V lv = Simd::set1(lrs[i0 - c0 + r]);
            for (int64_t c = 0; c < n; c += W) {  // masked keys: exp(-inf) = 0
              const Simd::V p = pr ? Simd::load(pr + c, n - c)
                                   : exp2_v(Simd::sub(Simd::load(s + r * BK + c), lv));
              pda[r] = Simd::fmadd(p, Simd::load(da + c, n - c), pda[r]);
            }
          }
        }
        for (int64_t r = 0; r < rows; ++r) dds[i0 - c0 + r] += Simd::hsum(pda[r]) * inv_h;
      }
    }
    // dQ rows of the chunk: private (small heads, whole tiles) or dq's
    float* dqp = dkv_t && dqb ? gpc + cn * a.dv : nullptr;
    const int64_t ldq = dqp ? a.dk : ldk;
    float* dqc = dqp ? dqp - c0 * a.dk : dqb;  // row i at dqc + i * ldq
    if (dqp)
      std::fill(dqp, dqp + cn * a.dk, 0.0f);
    else if (dqb && !fresh)
      for (int64_t i = c0; i < c1; ++i) std::fill(dqb + i * ldk, dqb + i * ldk + a.dk, 0.0f);
    for (int64_t j0 = 0; j0 < a.lk; j0 += BK) {
      const int64_t nb = std::min<int64_t>(BK, a.lk - j0);
      for (int64_t h0 = c0; h0 < c1; h0 += kRows) {
        const int64_t h1 = std::min(c1, h0 + kRows);
        const int64_t nr = (h1 - h0 + 3) / 4 * 4;  // whole tiles, dead rows zero
        // causal: the tiles whose queries all precede the block form a
        // prefix of the group; they are left out of the rank updates
        int64_t first = nr;
        for (int64_t i0 = h0; i0 < h1; i0 += 4) {
          const int64_t t = i0 - h0;
          const int64_t rows = std::min<int64_t>(4, c1 - i0);
          const int64_t kend = key_end(a, i0, rows);
          if (j0 >= kend) continue;  // causal: the block is after every query of the tile
          first = std::min(first, t);
          const float* qp = qpc + (i0 - c0) * a.dk;
          const float* gp = gpc + (i0 - c0) * a.dv;
          float* ps = pc + t * BK;
          float* dps = dsc + t * BK;
          const int64_t n = std::min<int64_t>(BK, kend - j0);
          const int nv = live_vectors(n);
          if (!hpb) {
            dot_tile(qp, a.dk, kt + (j0 / BK) * a.dk * BK, ps, nv);
            mask_tile(a, i0, j0, ps, nv);
          } else if (!small && i0 + 8 < c1) {
            // saved P streams from DRAM (4 MiB at 1024x77 x 8 heads; its
            // masked loads were ~28 % of this function): two tiles ahead
            const float* pn = hpb + attn_saved_at(a.lq, i0 + 8, j0);
            for (int r = 0; r < 4; ++r)
              for (int u = 0; u < nv; ++u) __builtin_prefetch(pn + r * attn_saved_block + u * W);
          }
          dot_tile(gp, a.dv, vt + (j0 / BK) * a.dv * BK, dps, nv);
          for (int r = 0; r < 4; ++r) {
            const bool live = r < rows;
            const Simd::V lv = Simd::set1(live ? lrs[i0 - c0 + r] : 0.0f),
                          dv_ = Simd::set1(live ? dds[i0 - c0 + r] : 0.0f);
            const float* pr = hpb && live ? hpb + attn_saved_at(a.lq, i0 + r, j0) : nullptr;
            for (int u = 0; u < nv; ++u) {
              const Simd::V p = !live ? Simd::zero()
                                : pr  ? Simd::load(pr + u * W, n - u * W)
                                      : exp2_v(Simd::sub(Simd::load(ps + r * BK + u * W), lv));
              Simd::V g = Simd::load(dps + r * BK + u * W);
              if (dprobs && live) {
                const int64_t cc = u * W;
                const Simd::V da =
                    cc < n ? Simd::load(dprobs + (b * a.lq + i0 + r) * a.lk + j0 + cc, n - cc)
                           : Simd::zero();
                g = Simd::fmadd(da, Simd::set1(inv_h), g);
              }
              Simd::store(ps + r * BK + u * W, p);                                 // P
              Simd::store(dps + r * BK + u * W, Simd::mul(p, Simd::sub(g, dv_)));  // dS
            }
            // keys past kend (causal tail of this tile) contribute nothing;
            // nor do the lanes past the block's keys (read by rank_update_t)
            for (int64_t c = n; c < live_vectors(nb) * W; ++c)
              ps[r * BK + c] = dps[r * BK + c] = 0.0f;
          }
          if (kc) {  // dQ rows += dS K, two keys per vector (private rows: whole tiles)
            accumulate_pairs(dps, n, kc + j0 * kPairD, a.dk, dqc + i0 * ldq, ldq, 4);
          } else if (dqb) {  // dQ rows += dS K (unscaled; scaled once at the end)
            const bool q_first = fresh && j0 == 0;
            if (rows == 4 || dqp) {  // (the private rows are whole tiles)
              accumulate_rows(dps, n, kb + j0 * ldk, ldk, a.dk, dqc + i0 * ldq, ldq, q_first);
            } else {  // partial tile: the rows past it belong to others
              for (int r = 0; r < 4; ++r)
                for (int64_t e = 0; e < a.dk; ++e)
                  dqt[r * a.dk + e] = r < rows && !q_first ? dqb[(i0 + r) * ldk + e] : 0.0f;
              accumulate_rows(dps, n, kb + j0 * ldk, ldk, a.dk, dqt, a.dk);
              for (int64_t r = 0; r < rows; ++r)
                std::copy(dqt + r * a.dk, dqt + (r + 1) * a.dk, dqb + (i0 + r) * ldk);
            }
          }
        }
        // dV[j] += sum_i P[i][j] dO[i];  dK[j] += sum_i dS[i][j] qp[i] (qp holds scale * q),
        // over the group's live queries at once: the accumulators stay in registers.
        if (first < nr) {
          const int64_t g0 = h0 - c0 + first;
          const bool init = fresh && c0 == i_begin && h0 == c0;  // the block's first update
          if (dvt)
            rank_update_t(pc + first * BK, nr - first, nb, gpc + g0 * a.dv, a.dv,
                          dvt + (j0 / BK) * a.dv * BK);
          else if (dvb)
            rank_update(pc + first * BK, nr - first, nb, gpc + g0 * a.dv, a.dv, dvb + j0 * ldv_out,
                        ldv_out, init);
          if (dkt)
            rank_update_t(dsc + first * BK, nr - first, nb, qpc + g0 * a.dk, a.dk,
                          dkt + (j0 / BK) * a.dk * BK);
          else if (dkb)
            rank_update(dsc + first * BK, nr - first, nb, qpc + g0 * a.dk, a.dk, dkb + j0 * ldk_out,
                        ldk_out, init);
        }
      }
    }
    if (dqb) {
      const Simd::V sv = Simd::set1(a.scale);
      for (int64_t i = c0; i < c1; ++i)
        for (int64_t e = 0; e < a.dk; e += W)
          Simd::store(dqb + i * ldk + e, Simd::mul(sv, Simd::load(dqc + i * ldq + e, a.dk - e)),
                      a.dk - e);
    }
  }
  // transposed small-head accumulators -> key rows
  if (dkt) unpack_rows(dkt, a.lk, a.dk, dkb, ldk_out);
  if (dvt) unpack_rows(dvt, a.lk, a.dv, dvb, ldv_out);
}

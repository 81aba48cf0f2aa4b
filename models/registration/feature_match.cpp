// GCC 12 reports a false -Wmaybe-uninitialized inside its AVX-512 reduce
// intrinsics (a deliberately undefined operand).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include "models/registration/feature_match.hpp"

#include <algorithm>
#include <cstdint>
#include <limits>

#include "engine/cpu_features.hpp"
#include "engine/threads.hpp"

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace grasprt::registration {
namespace {

struct Best {
  float d2 = std::numeric_limits<float>::infinity();
  int idx = -1;
  void offer(float d, int i) {
    if (d < d2 || (d == d2 && i < idx)) {
      d2 = d;
      idx = i;
    }
  }
};

// Features in f32 as column panels of `width` points, panels[p][k][c] (zero
// padded), with their squared norms; padding columns get an infinite norm so
// they never win a minimum.
void to_column_panels(const FpfhFeatures& f, int64_t width, std::vector<float>* panels,
                      std::vector<float>* norms) {
  constexpr int K = kFpfhBins;
  const int64_t n = f.num_points, count = (n + width - 1) / width;
  panels->assign(static_cast<size_t>(count * K * width), 0.0f);
  norms->assign(static_cast<size_t>(count * width), std::numeric_limits<float>::infinity());
  for (int64_t j = 0; j < n; ++j) {
    float n2 = 0;
    for (int k = 0; k < K; ++k) {
      const float v = static_cast<float>(f.values[static_cast<size_t>(j * K + k)]);
      (*panels)[static_cast<size_t>((j / width) * K * width + k * width + j % width)] = v;
      n2 += v * v;
    }
    (*norms)[static_cast<size_t>(j)] = n2;
  }
}

// The matched index of each row (-1 where nothing matched).
void best_indices(const std::vector<Best>& best, std::vector<int>* out) {
  out->resize(best.size());
  for (size_t i = 0; i < best.size(); ++i) (*out)[i] = best[i].idx;
}

// Features in f32, one row a point, with their squared norms.
void to_rows(const FpfhFeatures& f, std::vector<float>* rows, std::vector<float>* norms) {
  constexpr int K = kFpfhBins;
  const int64_t n = f.num_points;
  rows->resize(static_cast<size_t>(n * K));
  norms->resize(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    float n2 = 0;
    for (int k = 0; k < K; ++k) {
      const float v = static_cast<float>(f.values[static_cast<size_t>(i * K + k)]);
      (*rows)[static_cast<size_t>(i * K + k)] = v;
      n2 += v * v;
    }
    (*norms)[static_cast<size_t>(i)] = n2;
  }
}

}  // namespace

// Tiles of 256 source rows x 1024 target columns, four rows sharing each
// load of the target tile.
void nearest_features_portable(const FpfhFeatures& src, const FpfhFeatures& tgt,
                               std::vector<int>* s2t, std::vector<int>* t2s) {
  constexpr int64_t kRows = 256, kCols = 1024;
  constexpr int K = kFpfhBins;
  const int64_t ns = src.num_points, nt = tgt.num_points;
  const int64_t col_tiles = (nt + kCols - 1) / kCols;
  // Target features transposed per column tile: tt[tile][k][c] (zero padded).
  std::vector<float> tt, tn, sf, sn;
  to_column_panels(tgt, kCols, &tt, &tn);
  to_rows(src, &sf, &sn);
  const int64_t row_blocks = (ns + kRows - 1) / kRows;
  std::vector<Best> row_best(static_cast<size_t>(ns));
  // Column minima per row block, merged afterwards (order-independent).
  std::vector<Best> col_best(static_cast<size_t>(row_blocks * nt));
  parallel_for(row_blocks, [&](int64_t b, int64_t e) {
    std::vector<float> acc(static_cast<size_t>(4 * kCols)), cbd(static_cast<size_t>(nt));
    std::vector<int> cbi(static_cast<size_t>(nt));
    for (int64_t rb = b; rb < e; ++rb) {
      const int64_t r0 = rb * kRows, r1 = std::min(ns, r0 + kRows);
      Best* cb = &col_best[static_cast<size_t>(rb * nt)];
      std::fill(cbd.begin(), cbd.end(), std::numeric_limits<float>::infinity());
      std::fill(cbi.begin(), cbi.end(), -1);
      for (int64_t tile = 0; tile < col_tiles; ++tile) {
        const int64_t c0 = tile * kCols, cn = std::min(kCols, nt - c0);
        const float* tk = &tt[static_cast<size_t>(tile * K * kCols)];
        for (int64_t rq = r0; rq < r1; rq += 4) {
          // Four rows share each load of the target tile (register blocking);
          // every element still sums k = 0..32 in order, as a single row would.
          const int64_t rows = std::min<int64_t>(4, r1 - rq);
          float* a0 = acc.data();
          float* a1 = a0 + kCols;
          float* a2 = a1 + kCols;
          float* a3 = a2 + kCols;
          std::fill(acc.begin(), acc.end(), 0.0f);
          const float* s0 = &sf[static_cast<size_t>(rq * K)];
          const float* s1 = rows > 1 ? s0 + K : s0;
          const float* s2 = rows > 2 ? s0 + 2 * K : s0;
          const float* s3 = rows > 3 ? s0 + 3 * K : s0;
          for (int k = 0; k < K; ++k) {
            const float v0 = s0[k], v1 = s1[k], v2 = s2[k], v3 = s3[k];
            const float* t = tk + k * kCols;
#pragma omp simd
            for (int64_t c = 0; c < kCols; ++c) {
              a0[c] += v0 * t[c];
              a1[c] += v1 * t[c];
              a2[c] += v2 * t[c];
              a3[c] += v3 * t[c];
            }
          }
          for (int64_t q = 0; q < rows; ++q) {
            const int64_t r = rq + q;
            float* a = acc.data() + q * kCols;
            // Squared distances, then the row minimum (first index on ties)
            // and the running column minima (rows ascend, so strict < keeps
            // the lowest row on ties); all three loops vectorise.
            const float snr = sn[static_cast<size_t>(r)];
            const float* tnc = &tn[static_cast<size_t>(c0)];
            float m = std::numeric_limits<float>::infinity();
#pragma omp simd reduction(min : m)
            for (int64_t c = 0; c < cn; ++c) {
              a[c] = std::max(0.0f, snr + tnc[c] - 2.0f * a[c]);
              m = std::min(m, a[c]);
            }
            int64_t arg = 0;
            while (a[arg] != m) ++arg;
            row_best[static_cast<size_t>(r)].offer(m, static_cast<int>(c0 + arg));
            float* cd = &cbd[static_cast<size_t>(c0)];
            int* ci = &cbi[static_cast<size_t>(c0)];
            const int ri = static_cast<int>(r);
#pragma omp simd
            for (int64_t c = 0; c < cn; ++c) {
              const bool better = a[c] < cd[c];
              cd[c] = better ? a[c] : cd[c];
              ci[c] = better ? ri : ci[c];
            }
          }
        }
      }
      for (int64_t c = 0; c < nt; ++c)
        cb[c] = Best{cbd[static_cast<size_t>(c)], cbi[static_cast<size_t>(c)]};
    }
  });
  best_indices(row_best, s2t);
  if (!t2s) return;
  t2s->resize(static_cast<size_t>(nt));
  for (int64_t j = 0; j < nt; ++j) {
    Best m;
    for (int64_t rb = 0; rb < row_blocks; ++rb) {
      const Best& c = col_best[static_cast<size_t>(rb * nt + j)];
      m.offer(c.d2, c.idx);
    }
    (*t2s)[static_cast<size_t>(j)] = m.idx;
  }
}

#if defined(__AVX512F__)
namespace {

constexpr int kK = kFpfhBins;
constexpr int kLanes = 16;           // target columns per panel (one zmm)
constexpr int kRowsPerGroup = 8;     // source rows sharing each panel load
constexpr int64_t kBlockRows = 256;  // source rows per block
constexpr int64_t kTilePanels = 64;  // 1024 target columns per tile (~135 KB, L2)

// One chunk of source rows [r0, r1) against all target panels. Row minima go
// to row_best, column minima (lowest row on ties, rows ascend) to col_d/col_i.
void nearest_chunk(const float* sf, const float* sn, const float* tp, const float* tn,
                   int64_t panels, int64_t r0, int64_t r1, Best* row_best, float* col_d,
                   int* col_i) {
  // Per-row, per-lane running minimum over the panels visited so far.
  alignas(64) float st_d[kBlockRows * kLanes];
  alignas(64) int st_i[kBlockRows * kLanes];
  const __m512i lane = _mm512_set_epi32(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0);
  const __m512 zero = _mm512_setzero_ps(), two = _mm512_set1_ps(2.0f);
  for (int64_t b0 = r0; b0 < r1; b0 += kBlockRows) {
    const int64_t b1 = std::min(r1, b0 + kBlockRows);
    for (int64_t i = 0; i < (b1 - b0) * kLanes; ++i) {
      st_d[i] = std::numeric_limits<float>::infinity();
      st_i[i] = -1;
    }
    for (int64_t t0 = 0; t0 < panels; t0 += kTilePanels) {
      const int64_t t1 = std::min(panels, t0 + kTilePanels);
      for (int64_t g = b0; g < b1; g += kRowsPerGroup) {
        // Rows past the end repeat the last row (same distances, never written back).
        const float* s[kRowsPerGroup];
        int row[kRowsPerGroup];
        for (int r = 0; r < kRowsPerGroup; ++r) {
          row[r] = static_cast<int>(std::min(g + r, b1 - 1));
          s[r] = sf + static_cast<int64_t>(row[r]) * kK;
        }
        __m512 rm[kRowsPerGroup];
        __m512i ri[kRowsPerGroup];
        for (int r = 0; r < kRowsPerGroup; ++r) {
          rm[r] = _mm512_load_ps(&st_d[(row[r] - b0) * kLanes]);
          ri[r] = _mm512_load_si512(&st_i[(row[r] - b0) * kLanes]);
        }
        for (int64_t p = t0; p < t1; ++p) {
          const float* tk = tp + p * kK * kLanes;
          __m512 acc[kRowsPerGroup];
          for (int r = 0; r < kRowsPerGroup; ++r) acc[r] = zero;
          for (int k = 0; k < kK; ++k) {
            const __m512 t = _mm512_loadu_ps(tk + k * kLanes);
            for (int r = 0; r < kRowsPerGroup; ++r)
              acc[r] = _mm512_fmadd_ps(_mm512_set1_ps(s[r][k]), t, acc[r]);
          }
          const __m512 tnv = _mm512_loadu_ps(tn + p * kLanes);
          const __m512i col =
              _mm512_add_epi32(_mm512_set1_epi32(static_cast<int>(p * kLanes)), lane);
          __m512 cm = _mm512_set1_ps(std::numeric_limits<float>::infinity());
          __m512i cr = _mm512_set1_epi32(-1);
          for (int r = 0; r < kRowsPerGroup; ++r) {
            const __m512 d =
                _mm512_max_ps(zero, _mm512_sub_ps(_mm512_add_ps(_mm512_set1_ps(sn[row[r]]), tnv),
                                                  _mm512_mul_ps(two, acc[r])));
            // Strict <: earlier panels (lower columns) and earlier rows win ties.
            const __mmask16 mr = _mm512_cmp_ps_mask(d, rm[r], _CMP_LT_OQ);
            rm[r] = _mm512_mask_mov_ps(rm[r], mr, d);
            ri[r] = _mm512_mask_mov_epi32(ri[r], mr, col);
            const __mmask16 mc = _mm512_cmp_ps_mask(d, cm, _CMP_LT_OQ);
            cm = _mm512_mask_mov_ps(cm, mc, d);
            cr = _mm512_mask_mov_epi32(cr, mc, _mm512_set1_epi32(row[r]));
          }
          float* cd = col_d + p * kLanes;
          int* ci = col_i + p * kLanes;
          const __m512 od = _mm512_loadu_ps(cd);
          const __mmask16 mc = _mm512_cmp_ps_mask(cm, od, _CMP_LT_OQ);
          _mm512_mask_storeu_ps(cd, mc, cm);
          _mm512_mask_storeu_epi32(ci, mc, cr);
        }
        for (int r = 0; r < kRowsPerGroup; ++r) {
          _mm512_store_ps(&st_d[(row[r] - b0) * kLanes], rm[r]);
          _mm512_store_si512(&st_i[(row[r] - b0) * kLanes], ri[r]);
        }
      }
    }
    // Lane reduction: the smallest distance, then the lowest column among equals.
    for (int64_t r = b0; r < b1; ++r) {
      const __m512 d = _mm512_load_ps(&st_d[(r - b0) * kLanes]);
      const __m512i i = _mm512_load_si512(&st_i[(r - b0) * kLanes]);
      const float m = _mm512_reduce_min_ps(d);
      const __mmask16 eq = _mm512_cmp_ps_mask(d, _mm512_set1_ps(m), _CMP_EQ_OQ);
      const int idx = _mm512_mask_reduce_min_epi32(eq, i);
      row_best[r] = Best{m, eq ? idx : -1};
    }
  }
}

void nearest_features_avx512(const FpfhFeatures& src, const FpfhFeatures& tgt,
                             std::vector<int>* s2t, std::vector<int>* t2s) {
  const int64_t ns = src.num_points, nt = tgt.num_points;
  const int64_t panels = (nt + kLanes - 1) / kLanes;
  std::vector<float> tp, tn, sf, sn;
  to_column_panels(tgt, kLanes, &tp, &tn);
  to_rows(src, &sf, &sn);
  std::vector<Best> row_best(static_cast<size_t>(ns));
  // One column-minimum buffer per chunk; chunks merge by (distance, index),
  // which does not depend on how the rows were split.
  const int64_t chunks = std::max<int64_t>(1, std::min<int64_t>(num_threads(), (ns + 7) / 8));
  const size_t cols = static_cast<size_t>(panels * kLanes);
  std::vector<float> col_d(static_cast<size_t>(chunks) * cols,
                           std::numeric_limits<float>::infinity());
  std::vector<int> col_i(static_cast<size_t>(chunks) * cols, -1);
  parallel_for(chunks, [&](int64_t cb, int64_t ce) {
    for (int64_t c = cb; c < ce; ++c) {
      const Range r = static_chunk(ns, static_cast<int>(c), static_cast<int>(chunks));
      if (r.begin < r.end)
        nearest_chunk(sf.data(), sn.data(), tp.data(), tn.data(), panels, r.begin, r.end,
                      row_best.data(), &col_d[static_cast<size_t>(c) * cols],
                      &col_i[static_cast<size_t>(c) * cols]);
    }
  });
  best_indices(row_best, s2t);
  if (!t2s) return;
  t2s->resize(static_cast<size_t>(nt));
  for (int64_t j = 0; j < nt; ++j) {
    Best m;
    for (int64_t c = 0; c < chunks; ++c)
      m.offer(col_d[static_cast<size_t>(c) * cols + static_cast<size_t>(j)],
              col_i[static_cast<size_t>(c) * cols + static_cast<size_t>(j)]);
    (*t2s)[static_cast<size_t>(j)] = m.idx;
  }
}

}  // namespace
#endif

void nearest_features(const FpfhFeatures& source, const FpfhFeatures& target, std::vector<int>* s2t,
                      std::vector<int>* t2s) {
#if defined(__AVX512F__)
  if (cpu_features().best >= Isa::kAvx512 && source.num_points > 0 && target.num_points > 0) {
    nearest_features_avx512(source, target, s2t, t2s);
    return;
  }
#endif
  nearest_features_portable(source, target, s2t, t2s);
}

}  // namespace grasprt::registration

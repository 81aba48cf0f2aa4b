// ISA entry points of the group/layer-norm kernels (kernels/norm.hpp).
// Rows [r0, r1) of Cg channels x S elements; gamma/beta may be null.
// stream: write y with non-temporal stores (outputs much larger than L2).
// stats: per-row [mean, rstd] at stats + 2 r, written by norm_rows and, when
// not null, read by norm_rows_vjp instead of recomputing them.
#pragma once

#include <cstdint>

namespace grasprt::kernels::x86 {

// Long rows split over a team (kernels/norm.cpp's team schedule): per-chunk
// statistics (chunks of kNormStatChunk elements), merged in chunk order.
inline constexpr int64_t kNormStatChunk = 4096;
struct ChunkStat {
  float mean;  // of the chunk
  double m2;   // sum of squared deviations from it
  int64_t count;
};
struct ChanMerge {
  double mean = 0, m2 = 0;
  int64_t count = 0;
};
struct VjpChunkSums {
  double a, bc;  // sum gamma dy, sum gamma dy (x - mean)
};

// Team phases (rows of s > 1, i.e. group norm):
// chunk_stats: chunks [c0, c1) of row x[0, m) into out[0, c1 - c0);
// merge_chunks: folds n chunk statistics into acc, in order; finish_stats:
// mean and rstd of a row of m from the merged statistics (row_stats's bits).
// affine_range: y over elements [e0, e1) of a row (gamma/beta: the row's cg
// values or null; pf != 0: prefetch x + pf's lines into L2 on the way). vjp_given_chunk_sums /
// vjp_final_range: the plain VJP with saved statistics, chunked (needs s % kNormStatChunk == 0);
// silu_vjp_chunk_pass1 / silu_vjp_final_range: the same for GN + SiLU.
#define GRASPRT_NORM_DECLS                                                                         \
  void norm_rows(const float* x, float* y, const float* gamma, const float* beta, int64_t r0,      \
                 int64_t r1, int64_t groups, int64_t cg, int64_t s, float eps, bool silu,          \
                 bool stream, float* stats);                                                       \
  void norm_rows_vjp(const float* x, const float* gamma, const float* beta, const float* dy,       \
                     float* dx, int64_t r0, int64_t r1, int64_t groups, int64_t cg, int64_t s,     \
                     float eps, bool silu, bool stream, const float* stats);                       \
  void chunk_stats(const float* x, int64_t m, int64_t c0, int64_t c1, ChunkStat* out);             \
  void merge_chunks(const ChunkStat* cs, int64_t n, ChanMerge* acc);                               \
  void finish_stats(const ChanMerge& mg, int64_t m, float eps, float* mean, float* rstd);          \
  void affine_range(const float* xr, float* yr, const float* gamma, const float* beta, int64_t cg, \
                    int64_t s, int64_t e0, int64_t e1, float mean, float rstd, bool silu,          \
                    bool stream, int64_t pf);                                                      \
  void vjp_given_chunk_sums(const float* xr, const float* dyr, const float* gamma, int64_t s,      \
                            float mean, int64_t k0, int64_t k1, VjpChunkSums* out);                \
  void vjp_final_range(const float* xr, const float* dyr, float* dxr, const float* gamma,          \
                       int64_t cg, int64_t s, int64_t e0, int64_t e1, float mean, float rstd,      \
                       double a, double bc, bool stream);                                          \
  void silu_vjp_chunk_pass1(const float* xr, const float* dyr, float* dxr, const float* gamma,     \
                            const float* beta, int64_t s, float mean, float rstd, int64_t k0,      \
                            int64_t k1, VjpChunkSums* out);                                        \
  void silu_vjp_final_range(const float* xr, float* dxr, const float* gamma, int64_t cg,           \
                            int64_t s, int64_t e0, int64_t e1, float mean, float rstd, double sg,  \
                            double sgx, bool stream);
namespace avx512 {
GRASPRT_NORM_DECLS
}
namespace avx2 {
GRASPRT_NORM_DECLS
}
#undef GRASPRT_NORM_DECLS
}  // namespace grasprt::kernels::x86

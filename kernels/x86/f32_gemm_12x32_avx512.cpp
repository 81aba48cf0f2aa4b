// AVX-512 12x32 f32 microkernel: 24 zmm accumulators (12 rows x 2 vectors),
// 2 B loads and 12 broadcasts per k step, so the FMA pipes never wait on a
// single accumulator's latency. Compiled with a target attribute so the
// portable (x86-64-v2) build still contains it.
//
// Two entry points over one body: A from a packed panel, or A read in
// place from k-contiguous rows (a[i * lda + k]) so an operand whose rows
// already run along K needs no per-call transpose into panels (the linear
// VJP's dy). Same loads in the same order, so the same bits.
#include <immintrin.h>

#include "kernels/gemm_ukernel.hpp"
#include "kernels/gemm_ukernel_rows.hpp"
#include "kernels/x86/gemm_tile_12x32_avx512.hpp"

namespace grasprt::kernels {
namespace {

#define GRASPRT_AVX512 __attribute__((target("avx512f,avx512bw,avx512vl,fma")))

constexpr int MR = 12;

struct PanelA {  // a[k * MR + i]
  const float* a;
  float at(int i) const { return a[i]; }
  void next() { a += MR; }
};

struct RowsA {  // a[i * lda + k]
  const float* a;
  int64_t lda;
  float at(int i) const { return a[i * lda]; }
  void next() { ++a; }
};

// R rows of the tile are computed (R = MR for the packed panel, whose
// rows past mr are zeros; R = mr in place, so a partial tile neither reads
// past A's last row nor spends FMAs on padding). Rows are independent, so
// either way row i gets the same bits.
template <int R, class A>
GRASPRT_AVX512 inline __attribute__((always_inline)) void tile_12x32(int64_t kc, A a,
                                                                     const float* b, float* c,
                                                                     int64_t ldc, int mr, int nr,
                                                                     const TileInit& init) {
  // The C tile is read (K blocks after the first) or written at the end,
  // 3000+ cycles from now: fetch its lines meanwhile instead of stalling
  // on 24 misses then (C of a big product does not stay in L2).
  for (int i = 0; i < mr; ++i) {
    _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc + 31), _MM_HINT_T0);
  }
  __m512 acc[MR][2];
#pragma GCC unroll 12
  for (int i = 0; i < MR; ++i) {
    acc[i][0] = _mm512_setzero_ps();
    acc[i][1] = _mm512_setzero_ps();
  }
  for (int64_t k = 0; k < kc; ++k) {
    const __m512 b0 = _mm512_load_ps(b);
    const __m512 b1 = _mm512_load_ps(b + 16);
#pragma GCC unroll 12
    for (int i = 0; i < R; ++i) {
      const __m512 ai = _mm512_set1_ps(a.at(i));
      acc[i][0] = _mm512_fmadd_ps(ai, b0, acc[i][0]);
      acc[i][1] = _mm512_fmadd_ps(ai, b1, acc[i][1]);
    }
    a.next();
    b += 32;
  }

  x86::store_c_tile(acc, c, ldc, mr, nr, init);
}

}  // namespace

GRASPRT_AVX512 void f32_gemm_12x32_avx512(int64_t kc, const float* a, const float* b, float* c,
                                          int64_t ldc, int mr, int nr, const TileInit& init) {
  tile_12x32<MR>(kc, PanelA{a}, b, c, ldc, mr, nr, init);
}

GRASPRT_AVX512 void f32_gemm_12x32_avx512_rows(int64_t kc, const float* a, int64_t lda,
                                               const float* b, float* c, int64_t ldc, int mr,
                                               int nr, const TileInit& init) {
  const RowsA ra{a, lda};
  switch (mr) {
#define GRASPRT_ROWS_CASE(r) \
  case r:                    \
    return tile_12x32<r>(kc, ra, b, c, ldc, mr, nr, init);
    GRASPRT_ROWS_CASE(1)
    GRASPRT_ROWS_CASE(2)
    GRASPRT_ROWS_CASE(3)
    GRASPRT_ROWS_CASE(4)
    GRASPRT_ROWS_CASE(5)
    GRASPRT_ROWS_CASE(6)
    GRASPRT_ROWS_CASE(7)
    GRASPRT_ROWS_CASE(8)
    GRASPRT_ROWS_CASE(9)
    GRASPRT_ROWS_CASE(10)
    GRASPRT_ROWS_CASE(11)
#undef GRASPRT_ROWS_CASE
    default:
      return tile_12x32<MR>(kc, ra, b, c, ldc, mr, nr, init);
  }
}

}  // namespace grasprt::kernels

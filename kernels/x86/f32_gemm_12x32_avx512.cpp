// AVX-512 12x32 f32 microkernel: 24 zmm accumulators (12 rows x 2 vectors),
// 2 B loads and 12 broadcasts per k step, so the FMA pipes never wait on a
// single accumulator's latency. Compiled with a target attribute so the
// portable (x86-64-v2) build still contains it.
#include <immintrin.h>

#include "kernels/gemm_ukernel.hpp"
#include "kernels/x86/gemm_tile_12x32_avx512.hpp"

namespace grasprt::kernels {

#define GRASPRT_AVX512 __attribute__((target("avx512f,avx512bw,avx512vl,fma")))

GRASPRT_AVX512 void f32_gemm_12x32_avx512(int64_t kc, const float* a, const float* b, float* c,
                                          int64_t ldc, int mr, int nr, const TileInit& init) {
  constexpr int MR = 12;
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
    for (int i = 0; i < MR; ++i) {
      const __m512 ai = _mm512_set1_ps(a[i]);
      acc[i][0] = _mm512_fmadd_ps(ai, b0, acc[i][0]);
      acc[i][1] = _mm512_fmadd_ps(ai, b1, acc[i][1]);
    }
    a += MR;
    b += 32;
  }

  x86::store_c_tile(acc, c, ldc, mr, nr, init);
}

}  // namespace grasprt::kernels

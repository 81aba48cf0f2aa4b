// AVX-512 BF16 12x32 microkernel: vdpbf16ps multiplies bf16 pairs along K
// and accumulates into f32 lanes, so one instruction does the work of two
// f32 FMAs. Same register tiling as f32_gemm_12x32_avx512 (24 accumulators).
#include <immintrin.h>

#include "kernels/gemm_bf16.hpp"
#include "kernels/x86/gemm_tile_12x32_avx512.hpp"

namespace grasprt::kernels {

#define GRASPRT_AVX512BF16 __attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16,fma")))

GRASPRT_AVX512BF16 void bf16_gemm_12x32_avx512bf16(int64_t kp, const uint16_t* a, const uint16_t* b,
                                                   float* c, int64_t ldc, int mr, int nr,
                                                   const TileInit& init) {
  constexpr int MR = 12;
  // As in f32_gemm_12x32_avx512: fetch the C tile's lines now, so the final
  // read-modify-write does not stall on misses (when C is not in L2).
  if (init.prefetch_c) {
    for (int i = 0; i < mr; ++i) {
      _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc), _MM_HINT_T0);
      _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc + 31), _MM_HINT_T0);
    }
  }
  __m512 acc[MR][2];
#pragma GCC unroll 12
  for (int i = 0; i < MR; ++i) {
    acc[i][0] = _mm512_setzero_ps();
    acc[i][1] = _mm512_setzero_ps();
  }
  for (int64_t k = 0; k < kp; ++k) {
    const __m512bh b0 = (__m512bh)_mm512_load_si512(b);
    const __m512bh b1 = (__m512bh)_mm512_load_si512(b + 32);
#pragma GCC unroll 12
    for (int i = 0; i < MR; ++i) {
      int32_t pair;
      __builtin_memcpy(&pair, a + 2 * i, sizeof(pair));
      const __m512bh ai = (__m512bh)_mm512_set1_epi32(pair);
      acc[i][0] = _mm512_dpbf16_ps(acc[i][0], ai, b0);
      acc[i][1] = _mm512_dpbf16_ps(acc[i][1], ai, b1);
    }
    a += 2 * MR;
    b += 64;
  }
  x86::store_c_tile(acc, c, ldc, mr, nr, init);
}

}  // namespace grasprt::kernels

// Two f32 vectors as 16 bf16 channel pairs: lane l holds bf16(a[l]) in its
// low half and bf16(b[l]) in its high half (round to nearest even), the
// operand layout vdpbf16ps multiplies. Shared by the bf16 direct conv's
// packs (kernels/x86/bf16_conv3d_direct_avx512bf16.cpp,
// f32_conv2d_lane_rows_avx512.cpp); include only from AVX-512 BF16 code.
#pragma once

#include <immintrin.h>

#include <cstdint>

namespace grasprt::kernels::x86 {

#define GRASPRT_BF16_PAIRS_TARGET __attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16")))

// The 16-bit lane order a0 b0 a1 b1 ... from [a0..a15, b0..b15]: load once
// per pack, outside its loops.
GRASPRT_BF16_PAIRS_TARGET inline __m512i bf16_pair_interleave() {
  alignas(64) static constexpr uint16_t kIdx[32] = {0,  16, 1,  17, 2,  18, 3,  19, 4,  20, 5,
                                                    21, 6,  22, 7,  23, 8,  24, 9,  25, 10, 26,
                                                    11, 27, 12, 28, 13, 29, 14, 30, 15, 31};
  return _mm512_load_si512(kIdx);
}

GRASPRT_BF16_PAIRS_TARGET inline __m512i bf16_pairs(__m512 a, __m512 b, __m512i interleave) {
  return _mm512_permutexvar_epi16(interleave, (__m512i)_mm512_cvtne2ps_pbh(b, a));
}

#undef GRASPRT_BF16_PAIRS_TARGET

}  // namespace grasprt::kernels::x86

// AVX-512 rounding of f32 panels into bf16 pair panels (see gemm_bf16.hpp):
// the conv/linear operand packed on the fly goes through this every call,
// and the scalar loop (stride-2 stores, NaN branch) cost as much as a fifth
// of a bf16 conv. Integer round-to-nearest-even, bit-identical to
// f32_to_bf16 (vcvtneps2bf16 would flush denormals).
#include <immintrin.h>

#include "kernels/gemm_bf16.hpp"

namespace grasprt::kernels {

#define GRASPRT_AVX512 __attribute__((target("avx512f,avx512bw,avx512vl")))

namespace {

// _mm512_srli_epi32 starts from _mm512_undefined_epi32, which GCC 12 flags
// as maybe-uninitialized under -Werror; the zero-masked form does not.
GRASPRT_AVX512 inline __m512i srli16(__m512i v) {
  return _mm512_maskz_srli_epi32(__mmask16{0xffff}, v, 16);
}

// bf16(x) in the upper 16 bits of each lane (lower bits garbage).
GRASPRT_AVX512 inline __m512i round_bf16_high(__m512i u) {
  const __m512i abs = _mm512_and_si512(u, _mm512_set1_epi32(0x7fffffff));
  const __mmask16 nan = _mm512_cmpgt_epu32_mask(abs, _mm512_set1_epi32(0x7f800000));
  const __m512i lsb = _mm512_and_si512(srli16(u), _mm512_set1_epi32(1));
  const __m512i rounded = _mm512_add_epi32(u, _mm512_add_epi32(lsb, _mm512_set1_epi32(0x7fff)));
  return _mm512_mask_or_epi32(rounded, nan, u, _mm512_set1_epi32(0x00400000));
}

}  // namespace

GRASPRT_AVX512 void bf16_pack_pairs_avx512(const float* src, int64_t panels, int64_t kc, int w,
                                           uint16_t* dst) {
  const int64_t kp = (kc + 1) / 2;
  const __m512i hi_mask = _mm512_set1_epi32(static_cast<int>(0xffff0000u));
  for (int64_t p = 0; p < panels; ++p) {
    const float* s = src + p * kc * w;
    uint32_t* d = reinterpret_cast<uint32_t*>(dst + p * kp * w * 2);
    for (int64_t j = 0; j < kp; ++j) {
      const float* r0 = s + 2 * j * w;
      const bool has_r1 = 2 * j + 1 < kc;
      for (int i = 0; i < w; i += 16) {
        const __mmask16 m =
            w - i >= 16 ? __mmask16{0xffff} : static_cast<__mmask16>((1u << (w - i)) - 1u);
        const __m512i lo = round_bf16_high(_mm512_maskz_loadu_epi32(m, r0 + i));
        const __m512i hi = has_r1 ? round_bf16_high(_mm512_maskz_loadu_epi32(m, r0 + w + i))
                                  : _mm512_setzero_si512();
        const __m512i pair = _mm512_or_si512(srli16(lo), _mm512_and_si512(hi, hi_mask));
        _mm512_mask_storeu_epi32(d + j * w + i, m, pair);
      }
    }
  }
}

}  // namespace grasprt::kernels

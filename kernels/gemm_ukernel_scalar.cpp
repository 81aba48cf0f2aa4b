// Plain C++ 4x8 microkernel: the fallback for CPUs without AVX2+FMA.
#include "kernels/gemm_ukernel.hpp"

namespace grasprt::kernels {

void f32_gemm_4x8_scalar(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int mr,
                         int nr, const TileInit& init) {
  constexpr int MR = 4, NR = 8;
  float acc[MR][NR] = {};
  for (int64_t k = 0; k < kc; ++k) {
    for (int i = 0; i < MR; ++i) {
      const float ai = a[k * MR + i];
      for (int j = 0; j < NR; ++j) acc[i][j] += ai * b[k * NR + j];
    }
  }
  for (int i = 0; i < mr; ++i) {
    float* ci = c + i * ldc;
    for (int j = 0; j < nr; ++j) {
      float v = acc[i][j];
      if (init.accumulate) {
        v += ci[j];
      } else {
        if (init.row_bias) v += init.row_bias[i];
        if (init.col_bias) v += init.col_bias[j];
      }
      ci[j] = v;
    }
  }
}

}  // namespace grasprt::kernels

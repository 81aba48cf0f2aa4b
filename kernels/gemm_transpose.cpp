#include "kernels/gemm_transpose.hpp"

#include <algorithm>

namespace grasprt::kernels {
const TransposeKernel kTransposeAvx512{16, f32_transpose_16x16_avx512,
                                       "f32_transpose_16x16_avx512"};
const TransposeKernel kTransposeAvx2{8, f32_transpose_8x8_avx2, "f32_transpose_8x8_avx2"};
const TransposeKernel kTransposeScalar{64, f32_transpose_block_scalar,
                                       "f32_transpose_block_scalar"};

void f32_transpose_block_scalar(const float* src, int64_t ss, int rows, int cols, float* dst,
                                int64_t ds, int dst_cols) {
  for (int j = 0; j < cols; ++j) {
    float* d = dst + j * ds;
    for (int i = 0; i < rows; ++i) d[i] = src[i * ss + j];
    for (int i = rows; i < dst_cols; ++i) d[i] = 0.0f;
  }
}

void transpose_region(const TransposeKernel& tk, const float* src, int64_t ss, int64_t rows,
                      int64_t cols, float* dst, int64_t ds, int64_t dst_cols) {
  const int64_t b = tk.block;
  for (int64_t i0 = 0; i0 < dst_cols; i0 += b) {
    const int r = static_cast<int>(std::clamp<int64_t>(rows - i0, 0, b));
    const int dc = static_cast<int>(std::min(b, dst_cols - i0));
    for (int64_t j0 = 0; j0 < cols; j0 += b) {
      const int c = static_cast<int>(std::min(b, cols - j0));
      tk.fn(src + (r > 0 ? i0 * ss + j0 : 0), ss, r, c, dst + j0 * ds + i0, ds, dc);
    }
  }
}

}  // namespace grasprt::kernels

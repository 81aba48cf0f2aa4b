// Blocked f32 transposes for the GEMM packers (internal to kernels/): the
// linear VJP's per-call transpose of the forward's W^T tiles into B panels
// (kernels/linear.cpp) and the A/B panels gathered from k-contiguous rows.
//
// A TransposeFn transposes one block of at most `block` x `block` floats:
// reads src[i * ss + j] for i < rows, j < cols (nothing else), and writes
// dst[j * ds + i] for j < cols, i < dst_cols, with zeros for i >= rows.
// So rows beyond the matrix edge become zero-padded panel columns, and no
// dst row j >= cols is touched. 0 <= rows <= dst_cols <= block, cols <= block.
// Pure data movement: every ISA writes the same bits.
#pragma once

#include <cstdint>

namespace grasprt::kernels {

using TransposeFn = void (*)(const float* src, int64_t ss, int rows, int cols, float* dst,
                             int64_t ds, int dst_cols);

struct TransposeKernel {
  int block;  // largest rows / cols / dst_cols one call takes
  TransposeFn fn;
  const char* name;
};

// The blocks of each ISA (kAvx512: 16 x 16 zmm, kAvx2: 8 x 8 ymm, scalar:
// plain loops); each GemmUkernel points at its own ISA's (::transpose).
extern const TransposeKernel kTransposeAvx512, kTransposeAvx2, kTransposeScalar;

// dst[j * ds + i] = src[i * ss + j] for i < rows, j < cols, zeros for
// rows <= i < dst_cols (rows <= dst_cols), in blocks of tk.block.
void transpose_region(const TransposeKernel& tk, const float* src, int64_t ss, int64_t rows,
                      int64_t cols, float* dst, int64_t ds, int64_t dst_cols);

// Per-ISA blocks (kernels/x86/f32_transpose_*.cpp, gemm_transpose.cpp).
void f32_transpose_16x16_avx512(const float* src, int64_t ss, int rows, int cols, float* dst,
                                int64_t ds, int dst_cols);
void f32_transpose_8x8_avx2(const float* src, int64_t ss, int rows, int cols, float* dst,
                            int64_t ds, int dst_cols);
void f32_transpose_block_scalar(const float* src, int64_t ss, int rows, int cols, float* dst,
                                int64_t ds, int dst_cols);

}  // namespace grasprt::kernels

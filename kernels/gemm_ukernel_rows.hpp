// GEMM with the A operand read in place from k-contiguous rows (internal to
// kernels/): the linear VJP's dy [rows, out] is already A(x, k) = dy[x, k]
// with K = out contiguous, so a microkernel that broadcasts straight from
// those rows needs no per-call transpose of dy into 12-wide panels.
//
// A rows microkernel computes the same tile as its ISA's GemmUkernelFn on
// the packed panel of the same rows, with the same loads in the same order:
// the same bits (tested), so a caller may mix both freely.
#pragma once

#include <cstddef>
#include <cstdint>

#include "kernels/gemm_driver.hpp"
#include "kernels/gemm_ukernel.hpp"

namespace grasprt::kernels {

// A(row i, k) = a[i * lda + k] for i < mr (nothing past row mr - 1 is
// read); B, C and init as GemmUkernelFn.
using GemmUkernelRowsFn = void (*)(int64_t kc, const float* a, int64_t lda, const float* b,
                                   float* c, int64_t ldc, int mr, int nr, const TileInit& init);

// uk's rows variant, or null where its ISA has none (AVX2, scalar).
GemmUkernelRowsFn gemm_ukernel_rows(const GemmUkernel& uk);

// Whether gemm_drive_rows should be used for rows `ld` floats apart: uk has
// a rows variant and its MR row starts do not crowd one L1 set (at most
// MR / 2 per set: ld a multiple of 1024 floats puts all 12 in one 8-way set,
// which made 1024^3 20 % slower than packing).
bool gemm_rows_in_place(const GemmUkernel& uk, int64_t ld);

// gemm_drive (same blocking, K order, threads and scratch) with A = the
// row-major m x k matrix at `a` (row stride lda >= k); requires
// gemm_ukernel_rows(uk) != null.
void gemm_drive_rows(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k, const float* a,
                     int64_t lda, const OperandSource& b, const GemmOutput& c, std::byte* scratch,
                     const GemmThreadSplit& split);

// Per-ISA entry point (kernels/x86/f32_gemm_12x32_avx512.cpp).
void f32_gemm_12x32_avx512_rows(int64_t kc, const float* a, int64_t lda, const float* b, float* c,
                                int64_t ldc, int mr, int nr, const TileInit& init);

}  // namespace grasprt::kernels

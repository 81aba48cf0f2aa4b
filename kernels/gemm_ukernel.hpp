// GEMM microkernels: the innermost register-tiled loop of the packed GEMM
// (internal to kernels/). One variant per ISA, each in its own file, chosen
// once at start-up from cpu_features().best.
//
// Packed panel layouts (what every microkernel reads):
//   A panel: kc x MR floats, k-major: a[k * MR + i] = A(row i of tile, k).
//   B panel: kc x NR floats, k-major: b[k * NR + j] = B(k, column j of tile).
// Rows/columns beyond the matrix edge are zero in the panel, so the kernel
// always computes a full MR x NR tile and only stores the valid mr x nr part.
#pragma once

#include <cstdint>

#include "engine/cpu_features.hpp"
#include "engine/status.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

// How a microkernel combines its result with C.
struct TileInit {
  bool accumulate = false;          // true: C += A*B; false: C = A*B (+ biases)
  const float* row_bias = nullptr;  // mr values added per row (only when !accumulate)
  const float* col_bias = nullptr;  // nr values added per column (only when !accumulate)
  // bf16 kernel only: prefetch the C tile's lines at the start (the f32
  // kernels always do). Pays off when C is too big for L2 (linear
  // 1024 x 2560: 10 MB, 1.2x), costs ~5 % when it fits (conv 1280 @ 8^2).
  bool prefetch_c = false;
};

// c[i * ldc + j] for i < mr <= MR, j < nr <= NR.
using GemmUkernelFn = void (*)(int64_t kc, const float* a, const float* b, float* c, int64_t ldc,
                               int mr, int nr, const TileInit& init);

struct TransposeKernel;  // kernels/gemm_transpose.hpp

struct GemmUkernel {
  int mr;
  int nr;
  GemmUkernelFn fn;
  const char* name;
  // The same ISA's transpose, for packing panels from k-contiguous rows.
  const TransposeKernel* transpose;
};

// The microkernel for a concrete fast path (kScalar, kAvx2, kAvx512); kBest
// resolves through resolve_path(). kReference has no microkernel
// (kInvalidArgument); an ISA the CPU lacks gives kUnsupported.
Result<const GemmUkernel*> gemm_ukernel_for(KernelPath path);
// The one chosen at start-up from cpu_features().best.
const GemmUkernel& gemm_ukernel();

// Per-ISA entry points (defined in kernels/x86/*.cpp and gemm_ukernel_scalar.cpp).
void f32_gemm_12x32_avx512(int64_t kc, const float* a, const float* b, float* c, int64_t ldc,
                           int mr, int nr, const TileInit& init);
void f32_gemm_6x16_avx2(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int mr,
                        int nr, const TileInit& init);
void f32_gemm_4x8_scalar(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int mr,
                         int nr, const TileInit& init);

}  // namespace grasprt::kernels

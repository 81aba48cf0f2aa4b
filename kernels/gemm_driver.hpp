// The blocked GEMM loop nest shared by gemm(), linear, matmul and conv
// (internal to kernels/). An operand is either pre-packed (whole matrix, in
// K blocks of kGemmKc) or packed block by block by a PackFn, which lets conv
// gather its implicit im2col matrix straight into panels.
//
// Operand "X" convention: for A, X(x, k) = A(x, k) with x in [0, M); for B,
// X(x, k) = B(k, x) with x in [0, N). A PackFn writes X rows [x0, x0 + xc)
// and depths [k0, k0 + kc) as ceil(xc / w) panels of kc x w floats
// (dst[p * kc * w + k * w + i] = X(x0 + p * w + i, k0 + k)), zero beyond xc.
#pragma once

#include <cstddef>
#include <cstdint>

#include <algorithm>

#include "engine/threads.hpp"
#include "kernels/gemm.hpp"

namespace grasprt::kernels {

using PackFn = void (*)(const void* ctx, int64_t x0, int64_t xc, int64_t k0, int64_t kc, int w,
                        float* dst);

struct OperandSource {
  const float* prepacked = nullptr;  // whole packed operand, or null to pack with `pack`
  int64_t padded_outer = 0;          // rows of the prepacked operand rounded up to the panel width
  PackFn pack = nullptr;
  const void* ctx = nullptr;
  // B only: with a single A block, pack each NR micropanel right before its
  // tiles (it stays in L1) instead of the whole nc x kc block first. For
  // packers whose cost is per element (no per-call set-up).
  bool per_panel = false;
};

// X(x, k) = data[x * x_stride + k * k_stride]. With k_stride == 1 the
// panels are transposed blocks of X, moved by `transpose` when given (the
// microkernel's ISA's, set by strided_a/strided_b) or by scalar loops.
struct StridedX {
  const float* data;
  int64_t x_stride;
  int64_t k_stride;
  const TransposeKernel* transpose = nullptr;
};
void pack_strided(const void* ctx, int64_t x0, int64_t xc, int64_t k0, int64_t kc, int w,
                  float* dst);
inline OperandSource strided_a(const MatrixView& a, StridedX* holder,
                               const TransposeKernel* transpose = nullptr) {
  *holder = {a.data, a.row_stride, a.col_stride, transpose};
  return {nullptr, 0, pack_strided, holder};
}
inline OperandSource strided_b(const MatrixView& b, StridedX* holder,
                               const TransposeKernel* transpose = nullptr) {
  *holder = {b.data, b.col_stride, b.row_stride, transpose};
  return {nullptr, 0, pack_strided, holder};
}
inline OperandSource prepacked(const PackedOperand& p) {
  return {p.data(), p.padded_outer(), nullptr, nullptr};
}

// Blocking for an mr x nr microkernel tile (f32 and bf16 drivers alike).
struct GemmBlocking {
  int64_t mc, nc, kc;
};
GemmBlocking gemm_blocking(int mr, int nr);
inline GemmBlocking gemm_blocking(const GemmUkernel& uk) {
  return gemm_blocking(uk.mr, uk.nr);
}

// Splits `total` into equal blocks of at most `max_block` (multiples of
// `unit`) and returns the block size, so the last block is not a sliver.
int64_t balanced_block(int64_t total, int64_t max_block, int64_t unit);

// How one M x N x K problem with mr x nr tiles is spread over the current
// threads: `threads` workers each take a static chunk of `tiles` tiles
// along N (over_n) or M.
struct GemmThreadSplit {
  int threads;
  bool over_n;
  int64_t tiles;
};
GemmThreadSplit gemm_thread_split(int mr, int nr, int64_t m, int64_t n, int64_t k, bool a_prepacked,
                                  bool b_prepacked);

// C = bias (row and/or column) over rows [m0, m1), columns [n0, n1); no-op
// when c.accumulate. The K == 0 case of every driver.
void gemm_fill_bias(int64_t m0, int64_t m1, int64_t n0, int64_t n1, const GemmOutput& c);

// Runs body(t, m0, m1, n0, n1) for each worker t of `split` (in parallel
// when split.threads > 1) over its C rows [m0, m1) and columns [n0, n1).
template <class Body>
void gemm_for_each_thread(const GemmThreadSplit& split, int mr, int nr, int64_t m, int64_t n,
                          const Body& body) {
  auto work = [&](int64_t t0, int64_t t1) {
    for (int64_t t = t0; t < t1; ++t) {
      const Range r = static_chunk(split.tiles, static_cast<int>(t), split.threads);
      if (split.over_n) {
        body(t, int64_t{0}, m, r.begin * nr, std::min(n, r.end * nr));
      } else {
        body(t, r.begin * mr, std::min(m, r.end * mr), int64_t{0}, n);
      }
    }
  };
  if (split.threads <= 1) {
    work(0, 1);
  } else {
    parallel_for(split.threads, work);
  }
}

// Scratch bytes for the driver with `threads` workers.
size_t gemm_driver_scratch_bytes(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k,
                                 bool a_packed, bool b_packed, int threads);

// Runs C = A * B over the whole M x N x K problem, splitting tiles over the
// current thread count. `scratch` must hold gemm_driver_scratch_bytes(...,
// num_threads()) bytes, 64-byte aligned.
void gemm_drive(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k, const OperandSource& a,
                const OperandSource& b, const GemmOutput& c, std::byte* scratch);
// Same with the thread split given (e.g. over M when A is gathered per call
// at a cost that no two threads should both pay); same scratch.
void gemm_drive(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k, const OperandSource& a,
                const OperandSource& b, const GemmOutput& c, std::byte* scratch,
                const GemmThreadSplit& split);

// Same, single-threaded over C rows [m0, m1) and columns [n0, n1) (m0 a
// multiple of MR and n0 a multiple of NR when that operand is prepacked).
void gemm_drive_range(const GemmUkernel& uk, int64_t m0, int64_t m1, int64_t n0, int64_t n1,
                      int64_t k, const OperandSource& a, const OperandSource& b,
                      const GemmOutput& c, float* a_buf, float* b_buf);

}  // namespace grasprt::kernels

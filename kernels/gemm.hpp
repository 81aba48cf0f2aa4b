// f32 GEMM: C = A * B (+ bias) (+ C), with packed, register-tiled
// microkernels (AVX-512 12x32, AVX2 6x16, plain 4x8, chosen once at start-up)
// and an Eigen reference path.
//
// Operands are strided views, so transposes are free: element (r, c) of a
// MatrixView is data[r * row_stride + c * col_stride]. C is row-major with
// row stride ldc and unit column stride. Either operand may be packed once
// (PackedOperand) when it is a weight reused across calls.
//
// Blocking: K in blocks of 256 (a 256 x 32 B panel is 32 KiB, one L1), M in
// blocks of ~240 rows (an A block of ~240 KiB stays in L2), N in blocks of
// ~1024 columns. Threads split N (or M when N is narrow) in whole tiles; each
// output element is reduced over K in the same order whatever the thread
// count, so results are bit-identical across runs and thread counts.
//
// Errors: kShapeMismatch when inner dimensions disagree, kInvalidArgument for
// null pointers/negative sizes or a scratch arena that is too small (the
// message gives the bytes needed: size it with gemm_scratch_bytes()).
#pragma once

#include <cstddef>
#include <cstdint>

#include "engine/aligned_buffer.hpp"
#include "engine/status.hpp"
#include "engine/workspace.hpp"
#include "kernels/gemm_ukernel.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

inline constexpr int64_t kGemmKc = 256;  // K block; packed operands use the same

// How an op stores its weights. kBf16: rounded to bf16 at create(); where the
// CPU has avx512_bf16 (and the path is AVX-512) the forward also rounds the
// activations to bf16 and multiplies with vdpbf16ps (f32 accumulation);
// elsewhere the bf16-rounded weights run the f32 path.
enum class WeightPrecision { kF32, kBf16 };

// Where an op's input VJP finds its weights (docs/kernels.md "VJP weights").
// kFromForward: it reads the forward's pack, re-packing what it needs per
// call into scratch (no second resident copy). kResident: a VJP operand is
// packed once at create (the pre-session-4 behaviour). kAuto: kResident for
// weights of at most kResidentVjpMaxBytes, where the copy costs little
// memory and the per-call re-pack is mostly fixed cost (measured on the
// small diffusion config's guided step), kFromForward above.
enum class VjpWeights { kAuto, kFromForward, kResident };
inline constexpr size_t kResidentVjpMaxBytes = size_t{1} << 20;
inline bool resident_vjp(VjpWeights v, size_t weight_bytes) {
  return v == VjpWeights::kResident ||
         (v == VjpWeights::kAuto && weight_bytes <= kResidentVjpMaxBytes);
}

template <typename T>
struct BasicMatrixView {
  const T* data = nullptr;
  int64_t rows = 0;
  int64_t cols = 0;
  int64_t row_stride = 0;
  int64_t col_stride = 1;

  static BasicMatrixView row_major(const T* d, int64_t r, int64_t c) { return {d, r, c, c, 1}; }
  BasicMatrixView transposed() const { return {data, cols, rows, col_stride, row_stride}; }
  T at(int64_t r, int64_t c) const { return data[r * row_stride + c * col_stride]; }
};
using MatrixView = BasicMatrixView<float>;

// Where C goes and what is folded into it.
template <typename T>
struct BasicGemmOutput {
  T* data = nullptr;
  int64_t ldc = 0;
  bool accumulate = false;      // C += A*B instead of C = A*B
  const T* row_bias = nullptr;  // M values, C(i, j) += row_bias[i] (ignored when accumulating)
  const T* col_bias = nullptr;  // N values, C(i, j) += col_bias[j] (ignored when accumulating)
};
using GemmOutput = BasicGemmOutput<float>;

// A GEMM operand packed once into the chosen microkernel's panel layout.
// kLeft: the matrix is A (M x K); kRight: the matrix is B (K x N).
class PackedOperand {
 public:
  enum class Side { kLeft, kRight };
  PackedOperand() = default;
  // Packs for the microkernel of `path` (a fast path; kBest = the CPU's best).
  static Result<PackedOperand> pack(const MatrixView& m, Side side,
                                    KernelPath path = KernelPath::kBest);

  Side side() const { return side_; }
  int64_t outer() const { return outer_; }  // M for kLeft, N for kRight
  int64_t depth() const { return depth_; }  // K
  const float* data() const { return reinterpret_cast<const float*>(buf_.data()); }
  int64_t padded_outer() const { return padded_outer_; }
  size_t bytes() const { return buf_.size(); }
  const GemmUkernel& ukernel() const { return *uk_; }

 private:
  AlignedBuffer buf_;
  const GemmUkernel* uk_ = nullptr;
  Side side_ = Side::kLeft;
  int64_t outer_ = 0, depth_ = 0, padded_outer_ = 0;
};

// Scratch needed by gemm() for an M x N x K product with the given operands
// already packed (for the thread count in effect now; 0 for kReference).
size_t gemm_scratch_bytes(int64_t m, int64_t n, int64_t k, bool a_prepacked, bool b_prepacked,
                          KernelPath path = KernelPath::kBest);

// C (a.rows x b.cols) = A * B. `scratch`: nullptr allocates internally;
// otherwise the packing buffers are taken from it (no allocation).
Status gemm(const MatrixView& a, const MatrixView& b, const GemmOutput& c,
            KernelPath path = KernelPath::kBest, ScratchArena* scratch = nullptr);
// With a packed operand: runs that operand's microkernel.
Status gemm(const PackedOperand& a, const MatrixView& b, const GemmOutput& c,
            ScratchArena* scratch = nullptr);
Status gemm(const MatrixView& a, const PackedOperand& b, const GemmOutput& c,
            ScratchArena* scratch = nullptr);

// Reference: Eigen's product of the same views, then bias / accumulate
// (f32, or f64 for finite-difference checks).
Status gemm_ref(const BasicMatrixView<float>& a, const BasicMatrixView<float>& b,
                const BasicGemmOutput<float>& c);
Status gemm_ref(const BasicMatrixView<double>& a, const BasicMatrixView<double>& b,
                const BasicGemmOutput<double>& c);

}  // namespace grasprt::kernels

// bf16 GEMM path (internal): both operands rounded to bf16 (round to nearest
// even) and multiplied with vdpbf16ps, accumulating in f32. Used when an op
// is created with bf16 weights on a CPU with avx512_bf16; elsewhere those ops
// keep the bf16-rounded weights in f32 and run the f32 path.
//
// Packed bf16 panels pair consecutive K values: an A panel is
// ceil(kc/2) x MR x 2 (a[(k/2) * MR * 2 + i * 2 + k % 2]), a B panel
// ceil(kc/2) x NR x 2; an odd last K is zero-padded. A prepacked operand is
// stored in K blocks of kGemmKc like the f32 one.
#pragma once

#include <cstddef>
#include <cstdint>

#include "engine/aligned_buffer.hpp"
#include "engine/tensor.hpp"
#include "kernels/gemm_driver.hpp"

namespace grasprt::kernels {

void bf16_gemm_12x32_avx512bf16(int64_t kp, const uint16_t* a, const uint16_t* b, float* c,
                                int64_t ldc, int mr, int nr, const TileInit& init);

// f32 panels [p][kc][w] -> bf16 pair panels [p][ceil(kc/2)][w][2], each
// value rounded like f32_to_bf16 (an odd last K pairs with 0). The AVX-512
// variant (used when bf16_gemm_available()) is bit-identical to the scalar.
void bf16_pack_pairs_scalar(const float* src, int64_t panels, int64_t kc, int w, uint16_t* dst);
void bf16_pack_pairs_avx512(const float* src, int64_t panels, int64_t kc, int w, uint16_t* dst);

inline constexpr int kBf16Mr = 12;
inline constexpr int kBf16Nr = 32;

// True when this CPU (and GRASPRT_ISA) allow the vdpbf16ps path.
bool bf16_gemm_available();

// A contiguous f32 (or f64) copy of `t` with every value rounded to bf16.
Result<Tensor> bf16_rounded(const Tensor& t);

// A whole operand rounded to bf16 and packed (see gemm.hpp PackedOperand).
class PackedBf16Operand {
 public:
  PackedBf16Operand() = default;
  static Result<PackedBf16Operand> pack(const MatrixView& m, PackedOperand::Side side);
  const uint16_t* data() const { return reinterpret_cast<const uint16_t*>(buf_.data()); }
  int64_t padded_outer() const { return padded_outer_; }
  int64_t outer() const { return outer_; }
  int64_t depth() const { return depth_; }
  size_t bytes() const { return buf_.size(); }

 private:
  AlignedBuffer buf_;
  int64_t outer_ = 0, depth_ = 0, padded_outer_ = 0;
};

struct Bf16OperandSource {
  const uint16_t* prepacked = nullptr;  // or null: pack f32 with `pack`, then round
  int64_t padded_outer = 0;
  PackFn pack = nullptr;
  const void* ctx = nullptr;
};

size_t gemm_bf16_scratch_bytes(int64_t m, int64_t n, int64_t k, bool a_packed, bool b_packed,
                               int threads);

// C = A * B like gemm_drive (threads split N or M), bf16 operands.
void gemm_drive_bf16(int64_t m, int64_t n, int64_t k, const Bf16OperandSource& a,
                     const Bf16OperandSource& b, const GemmOutput& c, std::byte* scratch);

}  // namespace grasprt::kernels

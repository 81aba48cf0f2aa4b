// The linear input VJP reading the forward's pack (VjpWeights::kFromForward):
// the per-ISA transpose blocks (kernels/gemm_transpose.hpp) against the
// scalar one at partial blocks with guard bytes, and the whole VJP against
// the resident pack (the session-4 path: the same product, so the same
// bits) and the reference, on every fast path, at sizes around the tiles
// (in / out not multiples of nr or 16, out = kGemmKc +- 1 so the VJP's K
// blocks end on both sides of a block, out = 1024 +- 16 around the in-place
// dy threshold), with bf16 forward packs, and bit-identical at 1 and 2
// threads; and the in-place-A microkernel it uses against the packed one.
#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cstdint>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "engine/threads.hpp"
#include "kernels/gemm.hpp"
#include "kernels/gemm_transpose.hpp"
#include "kernels/gemm_ukernel_rows.hpp"
#include "kernels/linear.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;
using kernels::TransposeKernel;
using kernels::VjpWeights;
using kernels::WeightPrecision;

std::vector<KernelPath> fast_paths() {
  KernelPath p[3];
  const int n = kernels::available_fast_paths(p);
  return {p, p + n};
}

const TransposeKernel& transpose_of(KernelPath p) {
  return *kernels::gemm_ukernel_for(p).value()->transpose;
}

constexpr uint32_t kGuard = 0x7fc0dead;  // a NaN pattern no transpose writes

// One block (rows x cols, zero-filled to dst_cols) into a guarded buffer:
// equal to the scalar block bit for bit, nothing written outside.
TEST(GemmTranspose, BlocksMatchScalarAtPartialSizesWithGuards) {
  for (const KernelPath p : fast_paths()) {
    const TransposeKernel& tk = transpose_of(p);
    const int b = tk.block;
    const int64_t ss = b + 3, ds = b + 5;  // strides wider than a block
    const Tensor src = case_input({b, ss}, 31);
    for (const int rows : {0, 1, b / 2 + 1, b - 1, b})
      for (const int cols : {1, 3, b - 1, b})
        for (const int dst_cols : {rows, b}) {
          if (dst_cols == 0) continue;
          std::vector<float> got(static_cast<size_t>(b * ds + 16)), want(got.size());
          for (auto* v : {&got, &want})
            for (float& f : *v) f = std::bit_cast<float>(kGuard);
          tk.fn(src.data<float>(), ss, rows, cols, got.data(), ds, dst_cols);
          kernels::f32_transpose_block_scalar(src.data<float>(), ss, rows, cols, want.data(), ds,
                                              dst_cols);
          ASSERT_EQ(std::memcmp(got.data(), want.data(), sizeof(float) * got.size()), 0)
              << tk.name << " rows " << rows << " cols " << cols << " dst_cols " << dst_cols;
          for (int j = 0; j < cols; ++j)
            for (int i = 0; i < dst_cols; ++i)
              ASSERT_EQ(want[static_cast<size_t>(j * ds + i)],
                        i < rows ? src.data<float>()[i * ss + j] : 0.0f);
        }
  }
}

// Regions that are not whole blocks, as the packers call them.
TEST(GemmTranspose, RegionsMatchScalar) {
  for (const KernelPath p : fast_paths()) {
    const TransposeKernel& tk = transpose_of(p);
    for (const auto& [rows, cols, dst_cols] : std::vector<std::array<int64_t, 3>>{
             {12, 257, 12}, {5, 33, 12}, {32, 255, 32}, {17, 31, 32}, {6, 40, 6}, {16, 9, 16}}) {
      const int64_t ss = cols + 1;
      const Tensor src = case_input({rows, ss}, 32);
      std::vector<float> got(static_cast<size_t>(cols * dst_cols + 16)), want(got.size());
      for (auto* v : {&got, &want})
        for (float& f : *v) f = std::bit_cast<float>(kGuard);
      kernels::transpose_region(tk, src.data<float>(), ss, rows, cols, got.data(), dst_cols,
                                dst_cols);
      kernels::transpose_region(kernels::kTransposeScalar, src.data<float>(), ss, rows, cols,
                                want.data(), dst_cols, dst_cols);
      EXPECT_EQ(std::memcmp(got.data(), want.data(), sizeof(float) * got.size()), 0)
          << tk.name << " " << rows << "x" << cols << " -> " << dst_cols;
    }
  }
}

// The in-place-A microkernel (A(i, k) = a[i * lda + k], the linear VJP's
// dy) against the packed-panel one on the same rows: the same bits at every
// row count, C stored and accumulated, with biases; a rows vector that ends
// at row mr - 1's last k, so ASan sees any read past it; C guard bytes.
TEST(GemmUkernelRows, InPlaceEqualsPackedPanelAtEveryRowCount) {
  for (const KernelPath p : fast_paths()) {
    const kernels::GemmUkernel& uk = *kernels::gemm_ukernel_for(p).value();
    const kernels::GemmUkernelRowsFn rows_fn = kernels::gemm_ukernel_rows(uk);
    if (rows_fn == nullptr) continue;
    const int MR = uk.mr, NR = uk.nr;
    for (const int64_t kc : {1, 7, 33})
      for (int mr = 1; mr <= MR; ++mr)
        for (const int nr : {NR, 5}) {
          const int64_t lda = kc + 3;
          const Tensor src = case_input({mr, lda}, 40 + mr);
          std::vector<float> rows(src.data<float>(),
                                  src.data<float>() + (mr - 1) * lda + kc);  // exact extent
          Tensor panel = Tensor::zeros({kc, MR}, DType::kF32).value();
          for (int64_t k = 0; k < kc; ++k)
            for (int i = 0; i < mr; ++i) panel.data<float>()[k * MR + i] = rows[i * lda + k];
          const Tensor b = case_input({kc, NR}, 41);
          const Tensor bias = case_input({MR + NR}, 42);
          const int64_t ldc = NR + 2;
          for (const bool acc : {false, true}) {
            kernels::TileInit init;
            init.accumulate = acc;
            init.row_bias = acc ? nullptr : bias.data<float>();
            init.col_bias = acc ? nullptr : bias.data<float>() + MR;
            std::vector<float> got(static_cast<size_t>(MR * ldc + 16)), want(got.size());
            for (size_t i = 0; i < got.size(); ++i)
              got[i] = want[i] =
                  acc && i % 3 ? 0.25f * static_cast<float>(i % 7) : std::bit_cast<float>(kGuard);
            rows_fn(kc, rows.data(), lda, b.data<float>(), got.data(), ldc, mr, nr, init);
            uk.fn(kc, panel.data<float>(), b.data<float>(), want.data(), ldc, mr, nr, init);
            ASSERT_EQ(std::memcmp(got.data(), want.data(), sizeof(float) * got.size()), 0)
                << uk.name << " kc " << kc << " mr " << mr << " nr " << nr << " acc " << acc;
          }
        }
  }
}

// In place only where at most MR / 2 of the MR row starts share an L1 set
// (64-byte lines, 64 sets): rows 1023..1025 floats apart are 4 KiB apart
// give or take a float, so all 12 share one; 2560 and 1536 put 6 in each of
// two sets (the most allowed); 1008 / 1040 (4 KiB -+ one line) spread out.
// Never without a rows variant (AVX2, scalar).
TEST(GemmUkernelRows, InPlaceOnlyWhereRowsDoNotShareAnL1Set) {
  const std::vector<std::pair<int64_t, bool>> cases = {
      {320, true},   {1008, true},  {1040, true},  {1280, true},  {1536, true},  {2560, true},
      {1023, false}, {1024, false}, {1025, false}, {2048, false}, {3072, false}, {4096, false}};
  for (const KernelPath p : fast_paths()) {
    const kernels::GemmUkernel& uk = *kernels::gemm_ukernel_for(p).value();
    const bool has_rows = kernels::gemm_ukernel_rows(uk) != nullptr;
    EXPECT_EQ(has_rows, uk.mr == 12 && uk.nr == 32) << uk.name;
    for (const auto& [ld, want] : cases)
      EXPECT_EQ(kernels::gemm_rows_in_place(uk, ld), has_rows && want) << uk.name << " ld " << ld;
  }
}

Tensor vjp_of(const kernels::Linear& l, const Tensor& dy, int64_t in) {
  Tensor dx = Tensor::empty({dy.dim(0), in}, DType::kF32).value();
  EXPECT_TRUE(l.vjp_input(dy, dx).is_ok());
  return dx;
}

struct VjpSize {
  int64_t rows, in, out;
};

// From the forward's pack == from a resident pack of W, bit for bit, on
// every fast path, f32 and bf16 weights; near the reference; the same bits
// at 1 and 2 threads (both thread splits: rows > 2 in and rows <= 2 in).
TEST(LinearVjp, FromForwardPackEqualsResidentPackOnEveryPath) {
  const std::vector<VjpSize> sizes = {
      {7, 33, 255},
      {13, 17, 257},
      {40, 257, 256},
      {3, 100, 1000},
      {300, 70, 129},
      {25, 255, 31},
      {64, 48, 513},
      {600, 40, 40},
      // dy's row stride around the in-place threshold (out = 1024: dy packed).
      {13, 40, 1008},
      {13, 40, 1024},
      {25, 20, 1040},
  };
  uint64_t seed = 700;
  for (const KernelPath p : fast_paths())
    for (const WeightPrecision prec : {WeightPrecision::kF32, WeightPrecision::kBf16})
      for (const VjpSize& s : sizes) {
        const Tensor w = case_input({s.out, s.in}, ++seed, 0.1f);
        const Tensor dy = case_input({s.rows, s.out}, ++seed);
        auto from =
            kernels::Linear::create(w, Tensor(), p, true, prec, VjpWeights::kFromForward).value();
        auto res =
            kernels::Linear::create(w, Tensor(), p, true, prec, VjpWeights::kResident).value();
        auto fwd = kernels::Linear::create(w, Tensor(), p, false, prec).value();
        EXPECT_EQ(from.packed_bytes(), fwd.packed_bytes());
        const std::string what = std::string(kernels::kernel_path_name(p)) +
                                 (prec == WeightPrecision::kBf16 ? " bf16 " : " f32 ") +
                                 std::to_string(s.rows) + "x" + std::to_string(s.in) + "x" +
                                 std::to_string(s.out);
        const Tensor a = expect_same_bits_at_1_and_2_threads(
            [&] { return std::vector<Tensor>{vjp_of(from, dy, s.in)}; })[0];
        const Tensor r = vjp_of(res, dy, s.in);
        EXPECT_EQ(std::memcmp(a.raw(), r.raw(), sizeof(float) * static_cast<size_t>(a.numel())), 0)
            << what;
        // The reference with the (bf16-rounded, for kBf16) weights the VJP uses.
        auto ref = kernels::Linear::create(w, Tensor(), KernelPath::kReference, true, prec).value();
        EXPECT_LE(rel_l2(a, vjp_of(ref, dy, s.in)), 1e-5) << what;
      }
}

}  // namespace
}  // namespace grasprt::testing

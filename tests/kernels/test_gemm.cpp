// Harness cases for the packed GEMM family: linear (y = x W^T + b) and
// batched matmul, with sizes around the microkernel tiles (MR 12/6/4, NR
// 32/16/8) and the K block (256): K below, equal, above and a multiple of it;
// partial tiles in M and N; N and M blocks (1024 / 240) crossed; plus the
// raw gemm() API, scratch arenas, determinism across thread counts and
// argument errors.
#include <gtest/gtest.h>

#include <bit>
#include <cstdint>
#include <vector>

#include "kernels/gemm.hpp"
#include "kernels/gemm_bf16.hpp"
#include "kernels/linear.hpp"
#include "kernels/matmul.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;

struct LinearSize {
  int64_t rows, in, out;
  bool bias;
};

GRASPRT_OP_CASES(linear_cases) {
  const std::vector<LinearSize> sizes = {
      {1, 1, 1, true},      {5, 7, 3, true},      {12, 255, 32, true},
      {13, 256, 33, false}, {11, 257, 31, true},  {25, 512, 65, true},
      {2, 64, 1100, true},  {300, 600, 70, true}, {7, 1024, 17, false},
  };
  std::vector<OpCase> v;
  uint64_t seed = 5000;
  for (const LinearSize& s : sizes) {
    OpCase c;
    c.op = "linear";
    c.label = "r" + std::to_string(s.rows) + "_in" + std::to_string(s.in) + "_out" +
              std::to_string(s.out) + (s.bias ? "" : "_nobias");
    c.inputs = {case_input({s.rows, s.in}, ++seed), case_input({s.out, s.in}, ++seed, 0.1f)};
    if (s.bias) c.inputs.push_back(case_input({s.out}, ++seed));
    c.differentiable = std::vector<bool>(c.inputs.size(), false);
    c.differentiable[0] = true;
    c.output_shapes = {Shape{s.rows, s.out}};
    c.seed = seed;
    c.forward = [](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      GRASPRT_ASSIGN_OR_RETURN(auto lin,
                               kernels::Linear::create(in[1], in.size() > 2 ? in[2] : Tensor(), p));
      return lin.forward(in[0], out[0]);
    };
    c.vjp = [](std::span<const Tensor> in, std::span<const Tensor>, std::span<const Tensor> cot,
               std::span<Tensor> g, KernelPath p) {
      // The VJP reading the forward's pack (large layers; small ones default to a resident W).
      GRASPRT_ASSIGN_OR_RETURN(
          auto lin, kernels::Linear::create(in[1], in.size() > 2 ? in[2] : Tensor(), p, true,
                                            kernels::WeightPrecision::kF32,
                                            kernels::VjpWeights::kFromForward));
      return lin.vjp_input(cot[0], g[0]);
    };
    v.push_back(std::move(c));
  }
  return v;
}

// bf16 weights (vdpbf16ps on AVX-512 with avx512_bf16; f32 on rounded
// weights elsewhere), tolerance from the harness's bf16 rule.
GRASPRT_OP_CASES(linear_bf16_cases) {
  const std::vector<LinearSize> sizes = {{5, 7, 3, true},      {13, 257, 33, true},
                                         {25, 512, 65, false}, {300, 600, 70, true},
                                         {9, 511, 40, false},  {9, 513, 40, true},
                                         {7, 1030, 33, false}};  // K = 2 kGemmKc +- 1, 4 blocks
  std::vector<OpCase> v;
  uint64_t seed = 5500;
  for (const LinearSize& s : sizes) {
    OpCase c;
    c.op = "linear";
    c.label = "bf16_r" + std::to_string(s.rows) + "_in" + std::to_string(s.in) + "_out" +
              std::to_string(s.out) + (s.bias ? "" : "_nobias");
    c.inputs = {case_input({s.rows, s.in}, ++seed), case_input({s.out, s.in}, ++seed, 0.1f)};
    if (s.bias) c.inputs.push_back(case_input({s.out}, ++seed));
    c.differentiable = std::vector<bool>(c.inputs.size(), false);
    c.differentiable[0] = true;
    c.output_shapes = {Shape{s.rows, s.out}};
    c.seed = seed;
    c.tol = bf16_tolerance(s.in);
    c.forward = [](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      GRASPRT_ASSIGN_OR_RETURN(
          auto lin, kernels::Linear::create(in[1], in.size() > 2 ? in[2] : Tensor(), p, false,
                                            kernels::WeightPrecision::kBf16));
      return lin.forward(in[0], out[0]);
    };
    v.push_back(std::move(c));
  }
  return v;
}

struct BmmSize {
  int64_t batch, m, n, k;
  bool ta, tb;
};

GRASPRT_OP_CASES(batched_matmul_cases) {
  const std::vector<BmmSize> sizes = {
      {1, 1, 1, 1, false, false},    {2, 13, 33, 255, false, false}, {3, 12, 32, 256, false, true},
      {2, 25, 17, 257, true, false}, {1, 40, 70, 512, true, true},   {4, 64, 77, 40, false, true},
  };
  std::vector<OpCase> v;
  uint64_t seed = 6000;
  for (const BmmSize& s : sizes) {
    OpCase c;
    c.op = "batched_matmul";
    c.label = "b" + std::to_string(s.batch) + "_m" + std::to_string(s.m) + "_n" +
              std::to_string(s.n) + "_k" + std::to_string(s.k) + (s.ta ? "_ta" : "") +
              (s.tb ? "_tb" : "");
    c.attrs = {{"trans_a", s.ta}, {"trans_b", s.tb}};
    const Shape sa = s.ta ? Shape{s.batch, s.k, s.m} : Shape{s.batch, s.m, s.k};
    const Shape sb = s.tb ? Shape{s.batch, s.n, s.k} : Shape{s.batch, s.k, s.n};
    c.inputs = {case_input(sa, ++seed), case_input(sb, ++seed)};
    c.output_shapes = {Shape{s.batch, s.m, s.n}};
    c.seed = seed;
    const bool ta = s.ta, tb = s.tb;
    c.forward = [ta, tb](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      return kernels::batched_matmul(in[0], in[1], out[0], ta, tb, p);
    };
    c.vjp = [ta, tb](std::span<const Tensor> in, std::span<const Tensor>,
                     std::span<const Tensor> cot, std::span<Tensor> g, KernelPath p) {
      return kernels::batched_matmul_vjp(in[0], in[1], cot[0], ta, tb, &g[0], &g[1], p);
    };
    v.push_back(std::move(c));
  }
  return v;
}

TEST(Gemm, StridedViewsAccumulateAndBiasesMatchReference) {
  const int64_t m = 37, n = 45, k = 300;
  Tensor a = case_input({k, m}, 1), b = case_input({n, k}, 2);  // used transposed
  Tensor rb = case_input({m}, 3), cb = case_input({n}, 4);
  Tensor c0 = case_input({m, n}, 5);
  const auto av = kernels::MatrixView::row_major(a.data<float>(), k, m).transposed();
  const auto bv = kernels::MatrixView::row_major(b.data<float>(), n, k).transposed();
  for (bool acc : {false, true}) {
    Tensor fast = c0.clone().value(), ref = c0.clone().value();
    kernels::GemmOutput of{fast.data<float>(), n, acc, rb.data<float>(), cb.data<float>()};
    kernels::GemmOutput orf{ref.data<float>(), n, acc, rb.data<float>(), cb.data<float>()};
    ASSERT_TRUE(kernels::gemm(av, bv, of).is_ok());
    ASSERT_TRUE(kernels::gemm_ref(av, bv, orf).is_ok());
    EXPECT_LE(rel_l2_any(fast, ref), 1e-6) << "accumulate=" << acc;
  }
}

TEST(Gemm, ScratchArenaIsUsedAndTooSmallArenaIsReported) {
  const int64_t m = 50, n = 70, k = 90;
  Tensor a = case_input({m, k}, 1), b = case_input({k, n}, 2),
         c = Tensor::empty({m, n}, DType::kF32).value();
  const auto av = kernels::MatrixView::row_major(a.data<float>(), m, k);
  const auto bv = kernels::MatrixView::row_major(b.data<float>(), k, n);
  const size_t need = kernels::gemm_scratch_bytes(m, n, k, false, false);
  ASSERT_GT(need, 0u);
  ScratchArena ok(need);
  EXPECT_TRUE(kernels::gemm(av, bv, kernels::GemmOutput{c.data<float>(), n}, KernelPath::kBest, &ok)
                  .is_ok());
  EXPECT_EQ(ok.high_water(), need);
  ScratchArena small(need / 2);
  const Status st =
      kernels::gemm(av, bv, kernels::GemmOutput{c.data<float>(), n}, KernelPath::kBest, &small);
  EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(st.message().find("scratch arena too small"), std::string::npos) << st.message();
}

TEST(Gemm, BitIdenticalAcrossThreadCounts) {
  const int64_t m = 130, n = 1100, k = 600;  // several N/K blocks, both split directions
  Tensor a = case_input({m, k}, 7), b = case_input({k, n}, 8);
  const auto av = kernels::MatrixView::row_major(a.data<float>(), m, k);
  const auto bv = kernels::MatrixView::row_major(b.data<float>(), k, n);
  expect_same_bits_at_1_and_2_threads([&] {
    Tensor c = Tensor::empty({m, n}, DType::kF32).value();
    EXPECT_TRUE(kernels::gemm(av, bv, kernels::GemmOutput{c.data<float>(), n}).is_ok());
    return std::vector<Tensor>{c};
  });
}

// The vectorised bf16 pair packing must round exactly like f32_to_bf16
// (ties to even, NaN kept quiet, denormals kept) for both panel widths and
// odd K (last pair padded with 0) or a partial 16-lane chunk (w = 12).
TEST(Bf16PackPairs, AvxIsBitIdenticalToScalar) {
  using namespace grasprt::kernels;
  if (!bf16_gemm_available()) GTEST_SKIP() << "no avx512_bf16 on this CPU";
  for (const int w : {kBf16Mr, kBf16Nr}) {
    for (const int64_t kc : {int64_t{1}, int64_t{7}, int64_t{256}}) {
      const int64_t panels = 3;
      std::vector<float> src(static_cast<size_t>(panels * kc * w));
      uint32_t state = 12345u;
      for (float& v : src) {
        state = state * 1664525u + 1013904223u;
        v = std::bit_cast<float>(state);  // every bit pattern: NaN, Inf, denormal, ties
      }
      src[0] = std::bit_cast<float>(0x3f808000u);  // tie, even -> down
      src[1] = std::bit_cast<float>(0x3f818000u);  // tie, odd -> up
      src[2] = std::bit_cast<float>(0x7f800001u);  // signalling NaN -> quiet
      src[3] = std::bit_cast<float>(0x00000001u);  // smallest denormal
      const size_t out = static_cast<size_t>(panels * ((kc + 1) / 2) * w * 2);
      std::vector<uint16_t> want(out, 0xdead), got(out, 0xbeef);
      bf16_pack_pairs_scalar(src.data(), panels, kc, w, want.data());
      bf16_pack_pairs_avx512(src.data(), panels, kc, w, got.data());
      EXPECT_EQ(want, got) << "w=" << w << " kc=" << kc;
    }
  }
}

TEST(Gemm, RejectsMismatchedInnerDimension) {
  Tensor a = case_input({4, 5}, 1), b = case_input({6, 3}, 2), c = case_input({4, 3}, 3);
  const Status st = kernels::gemm(kernels::MatrixView::row_major(a.data<float>(), 4, 5),
                                  kernels::MatrixView::row_major(b.data<float>(), 6, 3),
                                  kernels::GemmOutput{c.data<float>(), 3});
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("A has 5 columns but B has 6 rows"), std::string::npos)
      << st.message();
}

TEST(Linear, RejectsWrongShapesAndDtypes) {
  Tensor w = case_input({8, 5}, 1), b = case_input({7}, 2);
  auto bad_bias = kernels::Linear::create(w, b);
  ASSERT_FALSE(bad_bias.is_ok());
  EXPECT_EQ(bad_bias.status().code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(bad_bias.status().message().find("bias has shape [7], expected [8]"),
            std::string::npos);
  auto lin = kernels::Linear::create(w, Tensor()).value();
  Tensor x = case_input({3, 6}, 3), y = Tensor::empty({3, 8}, DType::kF32).value();
  const Status st = lin.forward(x, y);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("x has shape [3, 6], expected last dim 5"), std::string::npos)
      << st.message();
  Tensor xd = Tensor::zeros({3, 5}, DType::kF64).value();
  EXPECT_EQ(lin.forward(xd, y).code(), ErrorCode::kUnsupported);
  auto no_vjp = kernels::Linear::create(w, Tensor(), KernelPath::kBest, false).value();
  Tensor dy = case_input({3, 8}, 4), dx = Tensor::empty({3, 5}, DType::kF32).value();
  EXPECT_EQ(no_vjp.vjp_input(dy, dx).code(), ErrorCode::kInvalidArgument);
}

TEST(BatchedMatmul, RejectsBatchAndInnerMismatch) {
  Tensor a = case_input({2, 3, 4}, 1), b = case_input({3, 4, 5}, 2),
         c = Tensor::empty({2, 3, 5}, DType::kF32).value();
  EXPECT_EQ(kernels::batched_matmul(a, b, c).code(), ErrorCode::kShapeMismatch);
  Tensor b2 = case_input({2, 5, 5}, 3);
  const Status st = kernels::batched_matmul(a, b2, c);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("K=4"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace grasprt::testing

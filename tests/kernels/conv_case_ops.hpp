// The harness callbacks every conv test shares: the forward through
// kernels::Conv built from the case's weight (and bias) inputs, and for f32
// weights the input VJP; bf16 cases get the tolerance of their reduction
// length (Cin * prod(kernel)) instead, as they have no VJP. Plus the ISA
// test that decides whether the direct conv kernels may run.
#pragma once

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "engine/cpu_features.hpp"
#include "kernels/conv.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt::testing {

// The direct conv kernels run on the AVX-512 path only.
inline bool avx512() {
  return cpu_features().best == Isa::kAvx512;
}

// Runs one forward with an arena of exactly conv.scratch_bytes(x): the
// arena hands out 64-byte multiples, so scratch_bytes() must cover the
// rounding of every piece it takes.
inline void expect_forward_fits_exact_arena(const Tensor& w, const Tensor& x, int stride) {
  auto conv = kernels::Conv::create(w, Tensor(), {stride, 1}, kernels::KernelPath::kBest, false);
  ASSERT_TRUE(conv.is_ok()) << conv.status().message();
  ScratchArena arena(conv->scratch_bytes(x.shape()));
  Tensor y = Tensor::empty(conv->output_shape(x.shape()).value(), DType::kF32).value();
  const Status st = conv->forward(x, y, &arena);
  EXPECT_TRUE(st.is_ok()) << st.message();
}

// forward(x) and vjp_input of that output give the same bits at 1 and 2
// threads.
inline void expect_conv_and_vjp_same_bits_at_1_and_2_threads(const kernels::Conv& conv,
                                                             const Tensor& x) {
  const Shape os = conv.output_shape(x.shape()).value();
  expect_same_bits_at_1_and_2_threads([&] {
    Tensor y = Tensor::empty(os, DType::kF32).value();
    Tensor dx = Tensor::empty(x.shape(), DType::kF32).value();
    EXPECT_TRUE(conv.forward(x, y).is_ok());
    EXPECT_TRUE(conv.vjp_input(y, dx).is_ok());
    return std::vector<Tensor>{y, dx};
  });
}

// vjp_input(dy) with an arena of exactly scratch_bytes(x), at 1 and 2
// threads (expected bit-identical); returns the 1-thread dx.
inline Tensor vjp_in_exact_arena_at_1_and_2_threads(const kernels::Conv& conv, const Tensor& dy,
                                                    const Shape& x) {
  return expect_same_bits_at_1_and_2_threads([&] {
    Tensor dx = Tensor::empty(x, DType::kF32).value();
    ScratchArena arena(conv.scratch_bytes(x));
    const Status st = conv.vjp_input(dy, dx, &arena);
    EXPECT_TRUE(st.is_ok()) << st.message();
    return std::vector<Tensor>{dx};
  })[0];
}

inline void set_conv_ops(OpCase& c, const kernels::ConvParams& params, bool bf16,
                         int64_t reduction_len) {
  using kernels::KernelPath;
  const auto prec = bf16 ? kernels::WeightPrecision::kBf16 : kernels::WeightPrecision::kF32;
  c.forward = [params, prec](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
    GRASPRT_ASSIGN_OR_RETURN(
        auto conv,
        kernels::Conv::create(in[1], in.size() > 2 ? in[2] : Tensor(), params, p, false, prec));
    return conv.forward(in[0], out[0]);
  };
  if (bf16) {
    c.tol = bf16_tolerance(reduction_len);
    return;
  }
  c.vjp = [params](std::span<const Tensor> in, std::span<const Tensor>, std::span<const Tensor> cot,
                   std::span<Tensor> g, KernelPath p) {
    // The per-call re-pack path (what large layers run); the small cases
    // would otherwise keep a resident VJP pack (VjpWeights::kAuto).
    GRASPRT_ASSIGN_OR_RETURN(
        auto conv,
        kernels::Conv::create(in[1], in.size() > 2 ? in[2] : Tensor(), params, p, true,
                              kernels::WeightPrecision::kF32, kernels::VjpWeights::kFromForward));
    return conv.vjp_input(cot[0], g[0]);
  };
}

// One 2-D conv harness case per row of a table (n, Cin, Cout, H, W, k,
// stride, padding, bias): labels `<name>_` / `<name>_bf16_` + the shape,
// seeds from `seed` on, x differentiable, finite differences on the small
// cases (slow in f64) and autograd on all.
struct Conv2dCase {
  int64_t n, cin, cout, h, w;
  int k, stride, pad;
  bool bias;
};

inline std::vector<OpCase> conv2d_cases(const std::vector<Conv2dCase>& table, uint64_t seed,
                                        bool bf16, const std::string& name) {
  std::vector<OpCase> v;
  for (const Conv2dCase& cc : table) {
    OpCase c;
    c.op = "conv";
    c.label = name + (bf16 ? "_bf16_" : "_") + "n" + std::to_string(cc.n) + "_ci" +
              std::to_string(cc.cin) + "_co" + std::to_string(cc.cout) + "_" +
              std::to_string(cc.h) + "x" + std::to_string(cc.w) + "_k" + std::to_string(cc.k) +
              "s" + std::to_string(cc.stride) + "p" + std::to_string(cc.pad) +
              (cc.bias ? "" : "_nobias");
    c.attrs = {{"stride", cc.stride}, {"padding", cc.pad}};
    c.inputs = {case_input({cc.n, cc.cin, cc.h, cc.w}, ++seed),
                case_input({cc.cout, cc.cin, cc.k, cc.k}, ++seed, 0.2f)};
    if (cc.bias) c.inputs.push_back(case_input({cc.cout}, ++seed));
    c.differentiable = std::vector<bool>(c.inputs.size(), false);
    c.differentiable[0] = true;
    auto o = [&](int64_t s) { return (s + 2 * cc.pad - cc.k) / cc.stride + 1; };
    c.output_shapes = {Shape{cc.n, cc.cout, o(cc.h), o(cc.w)}};
    c.seed = seed;
    c.finite_diff = cc.cin * cc.cout * cc.h * cc.w <= 40000;
    set_conv_ops(c, kernels::ConvParams{cc.stride, cc.pad}, bf16, cc.cin * cc.k * cc.k);
    v.push_back(std::move(c));
  }
  return v;
}

}  // namespace grasprt::testing

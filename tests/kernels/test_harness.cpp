// Meta-tests of the op harness itself: it must catch out-of-bounds writes,
// unwritten outputs, wrong values, wrong VJPs and NaN disagreement.
#include <gtest/gtest.h>

#include "kernels/activations.hpp"
#include "tests/common/op_harness.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;

// A good op (y = 2x) that can be broken in one chosen way on its fast paths.
enum class Bug { kNone, kWritePastEnd, kSkipLast, kWrongValue, kWrongVjp, kDropNaN };

OpCase scale_case(Bug bug) {
  OpCase c;
  c.op = "scale2";
  c.label = "meta";
  c.inputs = {case_input({37}, 3)};
  c.output_shapes = {{37}};
  c.forward = [bug](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
    const int64_t n = in[0].numel();
    const bool fast = p != KernelPath::kReference;
    if (in[0].dtype() == DType::kF64) {
      for (int64_t i = 0; i < n; ++i) out[0].data<double>()[i] = 2 * in[0].data<double>()[i];
      return Status::ok();
    }
    const float* x = in[0].data<float>();
    float* y = out[0].data<float>();
    for (int64_t i = 0; i < n; ++i) y[i] = 2 * x[i];
    if (fast && bug == Bug::kWritePastEnd) y[n] = 0;
    if (fast && bug == Bug::kSkipLast)
      y[n - 1] = std::numeric_limits<float>::quiet_NaN();  // as if never written
    if (fast && bug == Bug::kWrongValue) y[5] += 1e-3f;
    if (fast && bug == Bug::kDropNaN)
      for (int64_t i = 0; i < n; ++i)
        if (std::isnan(y[i])) y[i] = 0;
    return Status::ok();
  };
  c.vjp = [bug](std::span<const Tensor> in, std::span<const Tensor>, std::span<const Tensor> cot,
                std::span<Tensor> g, KernelPath) {
    const double k = bug == Bug::kWrongVjp ? 2.001 : 2.0;
    for (int64_t i = 0; i < in[0].numel(); ++i) {
      if (in[0].dtype() == DType::kF64)
        g[0].data<double>()[i] = k * cot[0].data<double>()[i];
      else
        g[0].data<float>()[i] = static_cast<float>(k * cot[0].data<float>()[i]);
    }
    return Status::ok();
  };
  return c;
}

bool mentions(const CaseReport& r, const std::string& what) {
  for (const auto& f : r.failures)
    if (f.find(what) != std::string::npos) return true;
  return false;
}

TEST(OpHarness, CorrectOpPasses) {
  const CaseReport r = check_op_case(scale_case(Bug::kNone), nullptr);
  EXPECT_TRUE(r.failures.empty()) << r.failures.front();
}
TEST(OpHarness, CatchesWritePastEnd) {
  EXPECT_TRUE(mentions(check_op_case(scale_case(Bug::kWritePastEnd), nullptr), "guard bytes"));
}
TEST(OpHarness, CatchesUnwrittenOutput) {
  EXPECT_TRUE(mentions(check_op_case(scale_case(Bug::kSkipLast), nullptr), "vs reference rel L2"));
}
TEST(OpHarness, CatchesWrongValue) {
  EXPECT_TRUE(
      mentions(check_op_case(scale_case(Bug::kWrongValue), nullptr), "vs reference rel L2"));
}
TEST(OpHarness, CatchesWrongVjp) {
  EXPECT_TRUE(mentions(check_op_case(scale_case(Bug::kWrongVjp), nullptr), "finite differences"));
}
TEST(OpHarness, CatchesNaNDisagreement) {
  EXPECT_TRUE(mentions(check_op_case(scale_case(Bug::kDropNaN), nullptr), "NaN/Inf input"));
}

TEST(OpHarness, CatchesTorchDisagreement) {
  OpCase c = scale_case(Bug::kNone);
  TorchResult t;
  t.outputs = {c.inputs[0].to(DType::kF64).value()};  // "torch" says y = x
  EXPECT_TRUE(mentions(check_op_case(c, &t), "reference vs PyTorch"));
}

TEST(OpHarness, Bf16ToleranceGrowsWithReductionLength) {
  EXPECT_GT(bf16_tolerance(1 << 20), bf16_tolerance(16));
  EXPECT_LT(bf16_tolerance(16), 0.01);
  EXPECT_GT(bf16_tolerance(16), 0.003);
}

}  // namespace
}  // namespace grasprt::testing

// Table-driven op harness (in the spirit of ggml's test-backend-ops). It lives
// in tests/common so any test area can register op cases; the kernel cases
// are in tests/kernels/test_*.cpp.
//
// Each op file registers a table of cases with GRASPRT_OP_CASES; every case
// becomes one GoogleTest test `Op_<op>.<label>` that checks, for the case's
// inputs (fresh Philox values from a fixed seed, never zeros):
//   1. forward: every fast path (scalar, AVX2, AVX-512 as available) vs the
//      reference path vs PyTorch (f64 on the same f32 inputs), rel L2 <= tol;
//      a fast path run twice is bit-identical (determinism);
//   2. guard bytes: every output is surrounded by 256 sentinel bytes and
//      pre-filled with NaN, so out-of-bounds and missing writes both fail;
//   3. NaN/Inf agreement: with a NaN and an Inf planted in input 0, fast and
//      reference paths (and PyTorch, unless the case opts out) have the same
//      NaN/Inf pattern;
//   4. VJP (when the case has one): for a random output cotangent, the
//      reference VJP run in f64 matches central finite differences of the
//      f64 reference forward along random directions, and the f32 fast and
//      reference VJPs match torch.autograd's input gradients.
// A failure prints a one-line repro (ISA cap + gtest filter).
//
// PyTorch: ONE /usr/bin/python3 process serves the whole test binary, also
// under ctest's one-process-per-test runs: before the first test, the
// harness writes every registered case's inputs and cotangents as .npy files
// plus a JSON manifest into a build-tree cache keyed by a hash of the cases
// (<build>/test_tmp/torch_oracle_<hash>/, computed once under a file lock)
// and runs tests/kernels/torch_ref.py, which imports every tests/kernels/torch_refs/*.py
// module; each module exports REFS = {"op_name": fn(inputs, attrs) -> [outputs]}.
// To add an op: write its reference function in a new module there and a
// GRASPRT_OP_CASES table in your own tests/kernels/test_<op>.cpp.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::testing {

// ---- Tolerances: the one place they are stated ----
// f32 compute vs an f64 reference: relative L2 over the whole output.
inline constexpr double kF32Tol = 1e-5;
// bf16 operands (weights and/or activations rounded to bf16, 8 significant
// bits, unit roundoff u = 2^-8) with f32 accumulation over `reduction_len`
// terms. Each product carries a relative error of at most 2u with roughly
// uniform, independent sign, so the sum's relative L2 error is about
// sqrt(2/3)·u; we allow 2x that plus the f32 accumulation term
// sqrt(K)·2^-24 with a factor 4.
inline double bf16_tolerance(int64_t reduction_len) {
  const double u = std::ldexp(1.0, -8);
  return 2.0 * std::sqrt(2.0 / 3.0) * u +
         4.0 * std::sqrt(static_cast<double>(reduction_len)) * std::ldexp(1.0, -24);
}
// Finite differences in f64 (central, step h = 1e-6 relative to the input
// scale): truncation O(h^2) plus round-off O(eps/h) ~ 1e-10, so 1e-6 leaves
// margin for curvature in softmax/norm ops.
inline constexpr double kFiniteDiffTol = 1e-6;

using Tensors = std::vector<Tensor>;
// Forward: reads `in`, writes every element of `out` (pre-allocated by the
// harness with the case's output shapes). f32 or f64 tensors; f64 is only
// passed with KernelPath::kReference.
using ForwardFn = std::function<Status(std::span<const Tensor> in, std::span<Tensor> out,
                                       kernels::KernelPath path)>;
// VJP: given inputs, forward outputs and one cotangent per output, writes the
// gradient of <cot, f(in)> w.r.t. every differentiable input into
// grad_in[i] (undefined Tensor for non-differentiable inputs: skip them).
using VjpFn = std::function<Status(std::span<const Tensor> in, std::span<const Tensor> out,
                                   std::span<const Tensor> cot, std::span<Tensor> grad_in,
                                   kernels::KernelPath path)>;

struct OpCase {
  std::string op;     // key of the PyTorch reference in torch_refs/*.py REFS
  std::string label;  // unique per op; gtest name (letters, digits, '_')
  nlohmann::json attrs = nlohmann::json::object();  // passed to the torch ref as-is
  Tensors inputs;                                   // f32, contiguous
  std::vector<bool> differentiable;                 // per input; empty = all
  std::vector<Shape> output_shapes;
  ForwardFn forward;
  VjpFn vjp;                  // optional
  double tol = kF32Tol;       // forward: fast/ref/torch
  double grad_tol = kF32Tol;  // f32 VJPs vs torch.autograd
  // false: skip the f64 finite-difference check (big cases whose op is
  // FD-checked by its small cases; fast/ref/torch checks still run).
  bool finite_diff = true;
  bool check_nonfinite = true;
  bool torch_nonfinite = true;  // false: only fast vs reference agree on NaN/Inf
  uint64_t seed = 1;            // for cotangents and FD directions
};

// Fresh N(0, scale^2) f32 tensor (Philox, seed) — inputs of every case.
Tensor case_input(const Shape& shape, uint64_t seed, float scale = 1.0f);
// Large inputs cheaply: one case_input of a prime length (65521) tiled over
// the tensor (millions of fresh normals cost seconds under ASan).
Tensor tiled_input(const Shape& shape, uint64_t seed, float scale = 1.0f);

// Registration: a function returning a table of cases, run at start-up.
//   GRASPRT_OP_CASES(silu_cases) { std::vector<OpCase> v; ...; return v; }
using CaseTableFn = std::vector<OpCase> (*)();
bool register_op_cases(const char* table_name, CaseTableFn fn);
#define GRASPRT_OP_CASES(fn_name)                                \
  static std::vector<::grasprt::testing::OpCase> fn_name();      \
  [[maybe_unused]] static const bool fn_name##_registered =      \
      ::grasprt::testing::register_op_cases(#fn_name, &fn_name); \
  static std::vector<::grasprt::testing::OpCase> fn_name()

// Result of checking one case; empty `failures` means it passed. Meta-tests
// use this directly; registered cases EXPECT it to be empty.
struct CaseReport {
  std::vector<std::string> failures;
  std::vector<std::string> notes;  // measured errors, for the log
};
// Checks one case. `torch` is the PyTorch result (outputs, grads) or null to
// skip the PyTorch comparisons (meta-tests only).
struct TorchResult {
  Tensors outputs;            // f64
  Tensors grads;              // f64, one per input (undefined if not differentiable)
  Tensors nonfinite_outputs;  // f64, forward with NaN/Inf planted (if requested)
  std::string error;          // non-empty: the reference failed for this case
};
CaseReport check_op_case(const OpCase& c, const TorchResult* torch);

// Plants NaN at element 0 and +Inf at element numel/2 of input 0 (a copy).
Tensors with_nonfinite(const Tensors& inputs);

// Reads a tensor's element i as double (f32 or f64, contiguous).
double element(const Tensor& t, int64_t i);
double rel_l2_any(const Tensor& a, const Tensor& b);

}  // namespace grasprt::testing

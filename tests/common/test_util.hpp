// Helpers shared by every test suite.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "engine/tensor.hpp"

namespace grasprt::testing {

// Fresh N(0, scale^2) values from a fixed seed (never zeros).
Tensor random_tensor(const Shape& shape, uint64_t seed, float scale = 1.0f);
// ||a - b||_2 / ||b||_2 over all elements (f32 or f64 tensors, any strides).
double rel_l2(const Tensor& a, const Tensor& b);
// A fresh empty directory under the build tree, unique per test.
std::string temp_dir();
// Runs /usr/bin/python3 (Debian's, with torch) on `script` (relative to the
// repository root) with `args`; returns its exit code, output in *out.
int run_python(const std::string& script, const std::vector<std::string>& args,
               std::string* out = nullptr);
// Runs a shell command line; returns its exit status and captured stdout+stderr.
int run_command(const std::string& cmd, std::string* out = nullptr);
// True if Debian's python3 can import torch (tests that need it fail, not
// skip, unless GRASPRT_ALLOW_NO_TORCH=1: CI must not silently skip parity).
bool have_torch();
// Runs `run` with 1 thread, then with 2 (restoring the count after); `run`
// makes fresh output tensors each call and returns them. Expects each pair
// bit-identical (the determinism rule) and returns the 1-thread outputs.
std::vector<Tensor> expect_same_bits_at_1_and_2_threads(
    const std::function<std::vector<Tensor>()>& run);

}  // namespace grasprt::testing

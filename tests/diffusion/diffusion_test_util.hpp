// Small helpers for the diffusion tests: npy round trips of std::vector data
// and the python oracle call that must fail (not skip) without torch.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "engine/npy.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt::diffusion::testutil {

inline void save_f32(const std::string& path, const std::vector<float>& v, const Shape& shape) {
  ASSERT_TRUE(write_npy(path, Tensor::borrow(v.data(), shape, DType::kF32)).is_ok()) << path;
}
inline void save_f64(const std::string& path, const std::vector<double>& v, const Shape& shape) {
  ASSERT_TRUE(write_npy(path, Tensor::borrow(v.data(), shape, DType::kF64)).is_ok()) << path;
}
inline void save_i64(const std::string& path, const std::vector<int64_t>& v, const Shape& shape) {
  ASSERT_TRUE(write_npy(path, Tensor::borrow(v.data(), shape, DType::kI64)).is_ok()) << path;
}

// Reads any float npy as doubles (empty on failure, with a test failure).
inline std::vector<double> load_f64(const std::string& path) {
  auto t = read_npy(path);
  EXPECT_TRUE(t.is_ok()) << path << ": " << t.status().to_string();
  if (!t.is_ok()) return {};
  auto d = t->to(DType::kF64);
  EXPECT_TRUE(d.is_ok());
  if (!d.is_ok()) return {};
  return std::vector<double>(d->data<double>(), d->data<double>() + d->numel());
}
inline std::vector<int64_t> load_i64(const std::string& path) {
  auto t = read_npy(path);
  EXPECT_TRUE(t.is_ok()) << path << ": " << t.status().to_string();
  if (!t.is_ok()) return {};
  auto d = t->to(DType::kI64);
  if (!d.is_ok()) return {};
  return std::vector<int64_t>(d->data<int64_t>(), d->data<int64_t>() + d->numel());
}

template <typename A, typename B>
double rel_l2(const A& a, const B& b) {
  double num = 0, den = 0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    const double d = static_cast<double>(a[i]) - static_cast<double>(b[i]);
    num += d * d;
    den += static_cast<double>(b[i]) * static_cast<double>(b[i]);
  }
  EXPECT_EQ(a.size(), b.size());
  return den > 0 ? std::sqrt(num / den) : std::sqrt(num);
}

// Runs a python oracle; a missing torch is a test failure.
inline void run_oracle(const std::string& script, const std::vector<std::string>& args) {
  ASSERT_TRUE(grasprt::testing::have_torch())
      << "Debian python3-torch is required for this parity test";
  std::string out;
  const int rc = grasprt::testing::run_python(script, args, &out);
  ASSERT_EQ(rc, 0) << script << " failed:\n" << out;
}

// Location of the shared diffusers reference (beside the checkout).
inline std::string shared_reference_dir() {
  return std::string(GRASPRT_SOURCE_DIR) + "/../shared/reference/diffusers";
}

}  // namespace grasprt::diffusion::testutil

#include "tests/common/test_util.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "engine/rng.hpp"
#include "engine/threads.hpp"

namespace grasprt::testing {

Tensor random_tensor(const Shape& shape, uint64_t seed, float scale) {
  Tensor t = Tensor::empty(shape, DType::kF32).value();
  Philox(seed).fill_normal(t.data<float>(), static_cast<size_t>(t.numel()));
  for (int64_t i = 0; i < t.numel(); ++i) t.data<float>()[i] *= scale;
  return t;
}

double rel_l2(const Tensor& a, const Tensor& b) {
  const Tensor x = a.to(DType::kF64).value();
  const Tensor y = b.to(DType::kF64).value();
  EXPECT_EQ(x.numel(), y.numel());
  double num = 0, den = 0;
  for (int64_t i = 0; i < x.numel() && i < y.numel(); ++i) {
    const double d = x.data<double>()[i] - y.data<double>()[i];
    num += d * d;
    den += y.data<double>()[i] * y.data<double>()[i];
  }
  if (den == 0) return std::sqrt(num);
  return std::sqrt(num / den);
}

std::string temp_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "anon";
  for (char& c : name)
    if (c == '/') c = '_';
  const std::filesystem::path p = std::filesystem::path(GRASPRT_BINARY_DIR) / "test_tmp" /
                                  (name + "." + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

int run_command(const std::string& cmd, std::string* out) {
  FILE* pipe = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  std::string text;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) text.append(buf.data(), n);
  const int st = ::pclose(pipe);
  if (out) *out = text;
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

int run_python(const std::string& script, const std::vector<std::string>& args, std::string* out) {
  std::string cmd =
      std::string("OMP_NUM_THREADS=2 ") + GRASPRT_PYTHON + " " + GRASPRT_SOURCE_DIR + "/" + script;
  for (const auto& a : args) cmd += " '" + a + "'";
  return run_command(cmd, out);
}

bool have_torch() {
  return run_command(std::string(GRASPRT_PYTHON) + " -c 'import torch'") == 0;
}

std::vector<Tensor> expect_same_bits_at_1_and_2_threads(
    const std::function<std::vector<Tensor>()>& run) {
  const int saved = num_threads();
  set_num_threads(1);
  std::vector<Tensor> one = run();
  set_num_threads(2);
  const std::vector<Tensor> two = run();
  set_num_threads(saved);
  EXPECT_EQ(one.size(), two.size());
  for (size_t i = 0; i < std::min(one.size(), two.size()); ++i) {
    EXPECT_EQ(one[i].nbytes(), two[i].nbytes()) << "output " << i;
    if (one[i].nbytes() == two[i].nbytes()) {
      EXPECT_EQ(std::memcmp(one[i].raw(), two[i].raw(), one[i].nbytes()), 0)
          << "output " << i << " differs between 1 and 2 threads";
    }
  }
  return one;
}

}  // namespace grasprt::testing

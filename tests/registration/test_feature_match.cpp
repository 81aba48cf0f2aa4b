// Nearest neighbours in FPFH space: the AVX-512 kernel and the portable
// path against a double-precision brute force, including ties and sizes that
// are not multiples of the kernel's blocks.
#include <gtest/gtest.h>

#include <limits>

#include "engine/rng.hpp"
#include "engine/threads.hpp"
#include "models/registration/feature_match.hpp"

namespace grasprt::registration {
namespace {

FpfhFeatures random_features(int64_t n, uint64_t seed) {
  Philox rng(seed);
  FpfhFeatures f;
  f.num_points = n;
  f.values.resize(static_cast<size_t>(n * kFpfhBins));
  // Quantised values make exact distance ties common.
  for (double& v : f.values) v = static_cast<double>(rng.below(8)) * 12.5;
  return f;
}

// Lowest index among the smallest (float-rounded) distances; float rounding
// of the kernels can only change near-ties, so compare distances, not ids.
double d2(const FpfhFeatures& a, int64_t i, const FpfhFeatures& b, int64_t j) {
  double s = 0;
  for (int k = 0; k < kFpfhBins; ++k) {
    const double t = a.row(i)[k] - b.row(j)[k];
    s += t * t;
  }
  return s;
}

void check(const FpfhFeatures& s, const FpfhFeatures& t, const std::vector<int>& s2t,
           const std::vector<int>& t2s) {
  ASSERT_EQ(static_cast<int64_t>(s2t.size()), s.num_points);
  ASSERT_EQ(static_cast<int64_t>(t2s.size()), t.num_points);
  for (int64_t i = 0; i < s.num_points; ++i) {
    double best = std::numeric_limits<double>::infinity();
    int64_t arg = -1;
    for (int64_t j = 0; j < t.num_points; ++j) {
      const double d = d2(s, i, t, j);
      if (d < best) best = d, arg = j;
    }
    ASSERT_GE(s2t[static_cast<size_t>(i)], 0);
    // Integer-valued squared distances: exact in float, so ties resolve to the lowest index.
    EXPECT_EQ(s2t[static_cast<size_t>(i)], arg) << "source " << i;
  }
  for (int64_t j = 0; j < t.num_points; ++j) {
    double best = std::numeric_limits<double>::infinity();
    int64_t arg = -1;
    for (int64_t i = 0; i < s.num_points; ++i) {
      const double d = d2(s, i, t, j);
      if (d < best) best = d, arg = i;
    }
    EXPECT_EQ(t2s[static_cast<size_t>(j)], arg) << "target " << j;
  }
}

TEST(FeatureMatch, KernelsMatchBruteForceWithTies) {
  // 12.5 * integer features: squared distances are multiples of 156.25 below 2^24, exact in float.
  for (const auto& [ns, nt] : {std::pair<int64_t, int64_t>{1, 1}, {7, 1500}, {1037, 619}}) {
    const FpfhFeatures s = random_features(ns, 1 + static_cast<uint64_t>(ns));
    const FpfhFeatures t = random_features(nt, 2 + static_cast<uint64_t>(nt));
    std::vector<int> s2t, t2s;
    nearest_features(s, t, &s2t, &t2s);
    check(s, t, s2t, t2s);
    std::vector<int> ps2t, pt2s;
    nearest_features_portable(s, t, &ps2t, &pt2s);
    check(s, t, ps2t, pt2s);
    set_num_threads(1);
    std::vector<int> one_s2t, one_t2s;
    nearest_features(s, t, &one_s2t, &one_t2s);
    set_num_threads(2);
    EXPECT_EQ(one_s2t, s2t);
    EXPECT_EQ(one_t2s, t2s);
  }
}

}  // namespace
}  // namespace grasprt::registration

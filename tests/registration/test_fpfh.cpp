// FPFH: a hand-computed case, pair-feature conventions, and value-for-value
// parity with Open3D 0.16 on the same points and normals.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "engine/threads.hpp"
#include "models/registration/fpfh.hpp"
#include "models/registration/normals.hpp"
#include "tests/common/test_util.hpp"
#include "tests/registration/fixtures.hpp"

namespace grasprt::registration {
namespace {

TEST(Fpfh, PairFeatureHandComputed) {
  // p0 -> p1: n1 is more aligned with d, so the roles swap (u = n1, d -> -d).
  const Eigen::Vector3d n1 = Eigen::Vector3d(1, 0, 1).normalized();
  const Eigen::Vector3d f = pair_features({0, 0, 0}, {0, 0, 1}, {1, 0, 0}, n1);
  EXPECT_NEAR(f(0), std::numbers::pi / 4, 1e-15);
  EXPECT_NEAR(f(1), 0.0, 1e-15);
  EXPECT_NEAR(f(2), -1 / std::sqrt(2.0), 1e-15);
  // p1 -> p2 = (-1, 2, 0): no swap; v = (2, 1, -2)/3 (d x u, Open3D's sign).
  const Eigen::Vector3d g = pair_features({1, 0, 0}, n1, {0, 2, 0}, {0, 0, 1});
  EXPECT_NEAR(g(0), std::atan2(1.0, 3.0), 1e-15);
  EXPECT_NEAR(g(1), -2.0 / 3.0, 1e-15);
  EXPECT_NEAR(g(2), -1 / std::sqrt(10.0), 1e-15);
  // Degenerate pairs give zeros.
  EXPECT_EQ(pair_features({1, 1, 1}, {0, 0, 1}, {1, 1, 1}, {1, 0, 0}), Eigen::Vector3d::Zero());
  EXPECT_EQ(pair_features({0, 0, 0}, {1, 0, 0}, {1, 0, 0}, {0, 0, 1}), Eigen::Vector3d::Zero());
}

TEST(Fpfh, ThreePointHistogramHandComputed) {
  // Worked by hand (see the derivation in docs/registration.md): three points,
  // radius 3 so everyone sees everyone, 1/d^2 weights 1 (p1) and 1/4 (p2).
  PointCloud pc;
  pc.points = {{0, 0, 0}, {1, 0, 0}, {0, 2, 0}};
  pc.normals = {{0, 0, 1}, Eigen::Vector3d(1, 0, 1).normalized(), {0, 0, 1}};
  const FpfhFeatures f = compute_fpfh(pc, FpfhParams{3.0, 10}).value();
  std::vector<double> want(33, 0.0);
  want[5] = 60;
  want[6] = 140;
  want[12] = 50;
  want[16] = 150;
  want[23] = 90;
  want[25] = 50;
  want[27] = 60;
  for (int c = 0; c < 33; ++c) EXPECT_NEAR(f.row(0)[c], want[c], 1e-12) << "bin " << c;
  // SPFH(p1) = {6:100, 12:50, 16:50, 23:50, 25:50}; acc = SPFH(p0) + SPFH(p2)/5.
  // Block sums must all be 200 for every point.
  for (int i = 0; i < 3; ++i) {
    for (int b = 0; b < 3; ++b) {
      double s = 0;
      for (int c = 0; c < 11; ++c) s += f.row(i)[b * 11 + c];
      EXPECT_NEAR(s, 200.0, 1e-9) << "point " << i << " block " << b;
    }
  }
}

TEST(Fpfh, IsolatedPointIsZeroAndBadInputsNamed) {
  PointCloud pc;
  pc.points = {{0, 0, 0}, {1, 0, 0}, {10, 0, 0}};
  pc.normals = {{0, 0, 1}, {0, 0, 1}, {0, 0, 1}};
  const FpfhFeatures f = compute_fpfh(pc, FpfhParams{2.0, 10}).value();
  for (int c = 0; c < 33; ++c) EXPECT_EQ(f.row(2)[c], 0.0);
  PointCloud no_normals;
  no_normals.points = pc.points;
  auto r = compute_fpfh(no_normals, FpfhParams{});
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("no normals"), std::string::npos);
  auto e = compute_fpfh(PointCloud{}, FpfhParams{});
  ASSERT_FALSE(e.is_ok());
  EXPECT_NE(e.status().message().find("empty"), std::string::npos);
}

TEST(Fpfh, MatchesOpen3dValueForValue) {
  // A noisy gripper scan with PCA normals: realistic neighbourhoods.
  PointCloud pc = testing::gripper_cloud(3000, 11);
  Philox rng(5);
  for (auto& p : pc.points) p += Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()) * 3e-4;
  ASSERT_TRUE(estimate_normals(&pc, NormalParams{0.01, 30}).is_ok());
  const FpfhParams params{0.025, 100};
  const FpfhFeatures ours = compute_fpfh(pc, params).value();

  const std::string dir = grasprt::testing::temp_dir();
  testing::save_cloud_npy(dir + "/cloud.npy", pc, true);
  std::string out;
  const int rc = grasprt::testing::run_python(
      "tests/registration/open3d_oracle.py",
      {"fpfh", dir + "/cloud.npy", "0.025", "100", dir + "/fpfh.npy"}, &out);
  ASSERT_EQ(rc, 0) << out;
  const Tensor ref = read_npy(dir + "/fpfh.npy").value();
  (void)write_npy(dir + "/ours.npy",
                  Tensor::borrow(ours.values.data(), Shape({3000, 33}), DType::kF64));
  ASSERT_EQ(ref.dim(0), 3000);
  ASSERT_EQ(ref.dim(1), 33);
  const double* r = ref.data<double>();
  double worst = 0;
  int bad = 0;
  for (int64_t i = 0; i < 3000; ++i) {
    double num = 0, den = 0;
    for (int c = 0; c < 33; ++c) {
      num += (ours.row(i)[c] - r[i * 33 + c]) * (ours.row(i)[c] - r[i * 33 + c]);
      den += r[i * 33 + c] * r[i * 33 + c];
    }
    const double rel = std::sqrt(num / std::max(den, 1e-300));
    bad += rel > 1e-4;
    worst = std::max(worst, rel);
  }

  std::printf(
      "FPFH vs Open3D: worst per-point relative error %.3g over 3000 points (%d above 1e-4)\n",
      worst, bad);
  EXPECT_LE(worst, 1e-4);
}

TEST(Fpfh, BitIdenticalAcrossThreadCounts) {
  PointCloud pc = testing::gripper_cloud(2000, 3);
  ASSERT_TRUE(estimate_normals(&pc, NormalParams{0.01, 30}).is_ok());
  set_num_threads(1);
  const FpfhFeatures a = compute_fpfh(pc, FpfhParams{0.025, 100}).value();
  set_num_threads(2);
  const FpfhFeatures b = compute_fpfh(pc, FpfhParams{0.025, 100}).value();
  EXPECT_EQ(a.values, b.values);
}

// The vectorised SPFH (approximate atan2 with exact fallbacks at bin edges)
// gives exactly the histogram of the scalar pair_features path.
TEST(Fpfh, VectorisedBinsEqualScalarPairFeatures) {
  PointCloud pc = testing::gripper_cloud(3000, 5);
  ASSERT_TRUE(estimate_normals(&pc, NormalParams{0.01, 30}).is_ok());
  const KdTree3 tree = build_tree(pc.points);
  const NeighborLists nl = search_hybrid_self(tree, 0.025, 100);
  const FpfhFeatures got = compute_fpfh(pc, nl, FpfhParams{0.025, 100}).value();
  // Scalar SPFH, then the same weighting, compared per point.
  const size_t n = pc.size();
  std::vector<double> spfh(n * kFpfhBins, 0.0);
  for (size_t i = 0; i < n; ++i) {
    const int k = nl.count[i];
    if (k <= 1) continue;
    for (int j = 1; j < k; ++j) {
      const size_t q = static_cast<size_t>(nl.index[i * 100 + static_cast<size_t>(j)]);
      const Eigen::Vector3d f =
          pair_features(pc.points[i], pc.normals[i], pc.points[q], pc.normals[q]);
      const int b0 = std::clamp(
          static_cast<int>(std::floor(11 * (f(0) + std::numbers::pi) / (2.0 * std::numbers::pi))),
          0, 10);
      const int b1 = std::clamp(static_cast<int>(std::floor(11 * (f(1) + 1.0) * 0.5)), 0, 10);
      const int b2 = std::clamp(static_cast<int>(std::floor(11 * (f(2) + 1.0) * 0.5)), 0, 10);
      spfh[i * kFpfhBins + static_cast<size_t>(b0)] += 100.0 / (k - 1);
      spfh[i * kFpfhBins + 11 + static_cast<size_t>(b1)] += 100.0 / (k - 1);
      spfh[i * kFpfhBins + 22 + static_cast<size_t>(b2)] += 100.0 / (k - 1);
    }
  }
  double worst = 0;
  for (size_t i = 0; i < n; ++i) {
    const int k = nl.count[i];
    std::vector<double> f(kFpfhBins, 0.0);
    double sum[3] = {0, 0, 0};
    for (int j = 1; j < k; ++j) {
      const size_t q = static_cast<size_t>(nl.index[i * 100 + static_cast<size_t>(j)]);
      const double d2 = nl.dist2[i * 100 + static_cast<size_t>(j)];
      if (d2 == 0.0) continue;
      for (int c = 0; c < kFpfhBins; ++c) {
        f[static_cast<size_t>(c)] += spfh[q * kFpfhBins + static_cast<size_t>(c)] / d2;
        sum[c / 11] += spfh[q * kFpfhBins + static_cast<size_t>(c)] / d2;
      }
    }
    double num = 0, den = 0;
    for (int c = 0; c < kFpfhBins; ++c) {
      const double want =
          (sum[c / 11] != 0 ? f[static_cast<size_t>(c)] * 100.0 / sum[c / 11] : 0.0) +
          spfh[i * kFpfhBins + static_cast<size_t>(c)];
      num += std::pow(got.row(static_cast<int64_t>(i))[c] - want, 2);
      den += want * want;
    }
    worst = std::max(worst, std::sqrt(num / std::max(den, 1e-300)));
  }
  // Only summation order differs (a bin change would be >= 1e-3).
  EXPECT_LE(worst, 1e-13);
}

}  // namespace
}  // namespace grasprt::registration

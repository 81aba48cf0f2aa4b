// PCA normals on analytic shapes, orientation rules, and the kd-tree's
// hybrid search against brute force.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include <Eigen/Geometry>

#include "engine/rng.hpp"
#include "engine/threads.hpp"
#include "models/registration/kd_tree.hpp"
#include "models/registration/neighbors.hpp"
#include "models/registration/normals.hpp"

namespace grasprt::registration {
namespace {

TEST(Normals, SphereNormalsAreRadial) {
  // Fibonacci sphere, radius 0.1 m, 4000 points (~5.6 mm spacing).
  PointCloud pc;
  const int n = 4000;
  const Eigen::Vector3d centre(0.3, -0.2, 0.5);
  for (int i = 0; i < n; ++i) {
    const double z = 1 - 2 * (i + 0.5) / n, r = std::sqrt(1 - z * z),
                 a = i * std::numbers::pi * (3 - std::sqrt(5.0));
    pc.points.push_back(centre + 0.1 * Eigen::Vector3d(r * std::cos(a), r * std::sin(a), z));
  }
  ASSERT_TRUE(estimate_normals(&pc, NormalParams{0.015, 30}).is_ok());
  double worst = 0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d radial = (pc.points[i] - centre).normalized();
    worst = std::max(worst, std::acos(std::clamp(pc.normals[i].dot(radial), -1.0, 1.0)));
    EXPECT_NEAR(pc.normals[i].norm(), 1.0, 1e-12);
  }
  // Away-from-centroid orientation makes them outward; PCA on a sphere cap
  // is exact up to sampling asymmetry (< 1 degree here).
  EXPECT_LT(worst * 180 / std::numbers::pi, 1.0);
}

TEST(Normals, PlaneNormalsExactAndOrientationRules) {
  const Eigen::Vector3d nrm = Eigen::Vector3d(1, 2, 3).normalized();
  const Eigen::Vector3d e1 = nrm.unitOrthogonal(), e2 = nrm.cross(e1);
  Philox rng(2);
  PointCloud pc;
  for (int i = 0; i < 2000; ++i)
    pc.points.push_back(Eigen::Vector3d(1, 1, 1) + e1 * rng.uniform_f64() + e2 * rng.uniform_f64());
  NormalParams p{0.08, 30, NormalOrientation::kTowardsViewpoint,
                 Eigen::Vector3d(1, 1, 1) + 5 * nrm};
  ASSERT_TRUE(estimate_normals(&pc, p).is_ok());
  for (const auto& n : pc.normals) EXPECT_NEAR((n - nrm).norm(), 0.0, 1e-9);
  p.viewpoint = Eigen::Vector3d(1, 1, 1) - 5 * nrm;
  ASSERT_TRUE(estimate_normals(&pc, p).is_ok());
  for (const auto& n : pc.normals) EXPECT_NEAR((n + nrm).norm(), 0.0, 1e-9);
}

TEST(Normals, TooFewNeighboursGiveOpen3dDefault) {
  PointCloud pc;
  pc.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {5, 5, 5}};
  ASSERT_TRUE(estimate_normals(&pc, NormalParams{0.5, 30, NormalOrientation::kNone}).is_ok());
  EXPECT_EQ(pc.normals[3], Eigen::Vector3d(0, 0, 1));
  auto st = estimate_normals(&pc, NormalParams{-1.0, 30});
  EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
  PointCloud empty;
  EXPECT_EQ(estimate_normals(&empty, NormalParams{}).code(), ErrorCode::kInvalidArgument);
}

TEST(KdTree, HybridAndNearestMatchBruteForce) {
  Philox rng(9);
  std::vector<Eigen::Vector3d> pts(3000);
  for (auto& p : pts)
    p = Eigen::Vector3d(rng.uniform_f64(), rng.uniform_f64(), rng.uniform_f64() * 0.1);
  const KdTree3 tree = build_tree(pts);
  std::vector<std::pair<double, int>> got;
  for (int q = 0; q < 200; ++q) {
    const Eigen::Vector3d x(rng.uniform_f64(), rng.uniform_f64(), rng.uniform_f64() * 0.1);
    std::vector<std::pair<double, int>> all;
    for (int i = 0; i < 3000; ++i) {
      const double d2 = (pts[i] - x).squaredNorm();
      if (d2 < 0.08 * 0.08) all.emplace_back(d2, i);
    }
    std::sort(all.begin(), all.end());
    if (all.size() > 25) all.resize(25);
    tree.search_hybrid(x.data(), 0.08, 25, &got);
    ASSERT_EQ(got.size(), all.size()) << "query " << q;
    for (size_t k = 0; k < got.size(); ++k) {
      EXPECT_EQ(got[k].second, all[k].second) << "query " << q << " rank " << k;
      EXPECT_NEAR(got[k].first, all[k].first, 1e-15);
    }
    double d2;
    const int j = tree.nearest(x.data(), INFINITY, &d2);
    int best = 0;
    for (int i = 1; i < 3000; ++i)
      if ((pts[i] - x).squaredNorm() < (pts[best] - x).squaredNorm()) best = i;
    EXPECT_EQ(j, best);
    EXPECT_EQ(tree.nearest(x.data(), 1e-12, &d2) >= 0, (pts[best] - x).squaredNorm() < 1e-12);
  }
  // Duplicates and an empty tree are handled.
  std::vector<Eigen::Vector3d> dup(50, Eigen::Vector3d(1, 2, 3));
  const KdTree3 dt = build_tree(dup);
  EXPECT_EQ(dt.search_hybrid(dup[0].data(), 0.1, 10, &got), 10);
  const KdTree3 empty = build_tree({});
  double d2;
  EXPECT_EQ(empty.nearest(dup[0].data(), INFINITY, &d2), -1);
}

TEST(KdTree, SelfSearchAndSelectionMatchBruteForce) {
  Philox rng(10);
  std::vector<Eigen::Vector3d> pts(2500);
  for (auto& p : pts)
    p = Eigen::Vector3d(rng.uniform_f64(), rng.uniform_f64(), rng.uniform_f64() * 0.1);
  pts[7] = pts[3];  // an exact duplicate
  const KdTree3 tree = build_tree(pts);
  const NeighborLists nl = search_hybrid_self(tree, 0.08, 40);
  NeighborScratch scratch;
  for (int i = 0; i < 2500; i += 3) {
    // The brute-force answer: self, then the nearest others by (d2, index).
    auto expect = [&](double r, int max_nn) {
      std::vector<std::pair<double, int>> all;
      for (int j = 0; j < 2500; ++j) {
        const double d2 = (pts[j] - pts[i]).squaredNorm();
        if (j != i && d2 < r * r) all.emplace_back(d2, j);
      }
      std::sort(all.begin(), all.end());
      if (static_cast<int>(all.size()) > max_nn - 1) all.resize(max_nn - 1);
      std::vector<int> ids{i};
      for (const auto& a : all) ids.push_back(a.second);
      return ids;
    };
    for (const auto& [r, k] : {std::pair{0.08, 40}, std::pair{0.03, 12}, std::pair{0.08, 5}}) {
      const NeighborView v = select_neighbors(nl, static_cast<size_t>(i), r, k, &scratch);
      std::vector<int> got(v.index, v.index + v.count);
      ASSERT_GE(v.count, 1);
      EXPECT_EQ(got[0], i);
      for (int j = 0; j < v.count; ++j)
        EXPECT_NEAR(v.dist2[j], (pts[static_cast<size_t>(v.index[j])] - pts[i]).squaredNorm(),
                    1e-15);
      std::sort(got.begin() + 1, got.end());
      std::vector<int> want = expect(r, k);
      std::sort(want.begin() + 1, want.end());
      EXPECT_EQ(got, want) << "point " << i << " radius " << r << " max_nn " << k;
    }
  }
  // Thread count does not change the lists.
  set_num_threads(1);
  const NeighborLists one = search_hybrid_self(tree, 0.08, 40);
  set_num_threads(2);
  EXPECT_EQ(one.index, nl.index);
  EXPECT_EQ(one.dist2, nl.dist2);
}

}  // namespace
}  // namespace grasprt::registration

// No fused multiply-add in this file: Open3D's (and NumPy's) FPFH round
// every product, and the role swap compares two cosines that are often
// within an ulp of each other (neighbours with near-identical PCA normals),
// so an FMA would flip the sign of phi for those pairs.
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

#include "models/registration/fpfh.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include "engine/threads.hpp"

namespace grasprt::registration {
namespace {

int clamp_bin(double floored) {
  const int b = static_cast<int>(floored);
  return b < 0 ? 0 : (b > 10 ? 10 : b);
}

// Number of leading neighbours within params (sorted lists, so a prefix).
int usable(const NeighborLists& nl, size_t i, const FpfhParams& p, double r2) {
  const int limit = std::min(nl.count[i], p.max_nn);
  const double* d2 = &nl.dist2[i * static_cast<size_t>(nl.max_nn)];
  int k = 0;
  while (k < limit && d2[k] < r2) ++k;
  return k;
}

// n.d / len with Eigen's summation order ((x + y) + z).
double cosine(const Eigen::Vector3d& n, const Eigen::Vector3d& d, double len) {
  return (n.x() * d.x() + n.y() * d.y() + n.z() * d.z()) / len;
}

// Open3D swaps when acos|a1| > acos|a2|. acos is decreasing, but rounding
// merges neighbouring doubles (its slope is near -1 while its values are
// larger), and near-ties are common (neighbours with near-identical PCA
// normals); so the libm acos decides whenever the two are within ~1e-13.
bool swap_roles(double a1, double a2) {
  const double x1 = std::fabs(a1), x2 = std::fabs(a2);
  if (!(x1 < x2)) return false;
  if (x2 - x1 > 1e-13 * x2 && x2 > 1e-15 && x1 < 1 - 1e-12) return true;
  return std::acos(x1) > std::acos(x2);
}

}  // namespace

Eigen::Vector3d pair_features(const Eigen::Vector3d& p1, const Eigen::Vector3d& n1,
                              const Eigen::Vector3d& p2, const Eigen::Vector3d& n2) {
  Eigen::Vector3d d = p2 - p1;
  const double len = d.norm();
  if (len == 0.0) return Eigen::Vector3d::Zero();
  const double a1 = cosine(n1, d, len);
  const double a2 = cosine(n2, d, len);
  const Eigen::Vector3d* u = &n1;
  const Eigen::Vector3d* t = &n2;
  double phi = a1;
  if (swap_roles(a1, a2)) {
    u = &n2;
    t = &n1;
    d = -d;
    phi = -a2;
  }
  Eigen::Vector3d v = d.cross(*u);
  const double vn = v.norm();
  if (vn == 0.0) return Eigen::Vector3d::Zero();
  v /= vn;
  const Eigen::Vector3d w = u->cross(v);
  return {std::atan2(w.dot(*t), u->dot(*t)), v.dot(*t), phi};
}

Result<FpfhFeatures> compute_fpfh(const PointCloud& cloud, const NeighborLists& nl,
                                  const FpfhParams& params) {
  const size_t n = cloud.points.size();
  if (n == 0)
    return make_error(ErrorCode::kInvalidArgument, "compute_fpfh: the point cloud is empty");
  if (!cloud.has_normals())
    return make_error(ErrorCode::kInvalidArgument, "compute_fpfh: the point cloud has no normals");
  if (nl.count.size() != n) {
    return make_error(ErrorCode::kInvalidArgument, "compute_fpfh: neighbour lists cover " +
                                                       std::to_string(nl.count.size()) +
                                                       " points, cloud has " + std::to_string(n));
  }
  if (!(params.radius > 0) || params.max_nn < 1) {
    return make_error(ErrorCode::kInvalidArgument,
                      "compute_fpfh: radius must be > 0 and max_nn >= 1");
  }
  const double r2 = params.radius * params.radius;
  const size_t stride = static_cast<size_t>(nl.max_nn);
  std::vector<double> spfh(n * kFpfhBins, 0.0);
  parallel_for(
      static_cast<int64_t>(n),
      [&](int64_t b, int64_t e) {
        for (size_t i = static_cast<size_t>(b); i < static_cast<size_t>(e); ++i) {
          const int k = usable(nl, i, params, r2);
          if (k <= 1) continue;
          const double incr = 100.0 / static_cast<double>(k - 1);
          double* h = &spfh[i * kFpfhBins];
          const int* idx = &nl.index[i * stride];
          for (int j = 1; j < k; ++j) {
            const size_t q = static_cast<size_t>(idx[j]);
            const Eigen::Vector3d f =
                pair_features(cloud.points[i], cloud.normals[i], cloud.points[q], cloud.normals[q]);
            // Open3D's exact expressions (same rounding at bin edges).
            h[clamp_bin(std::floor(11 * (f(0) + std::numbers::pi) / (2.0 * std::numbers::pi)))] +=
                incr;
            h[11 + clamp_bin(std::floor(11 * (f(1) + 1.0) * 0.5))] += incr;
            h[22 + clamp_bin(std::floor(11 * (f(2) + 1.0) * 0.5))] += incr;
          }
        }
      },
      64);

  FpfhFeatures out;
  out.num_points = static_cast<int64_t>(n);
  out.values.assign(n * kFpfhBins, 0.0);
  parallel_for(
      static_cast<int64_t>(n),
      [&](int64_t b, int64_t e) {
        for (size_t i = static_cast<size_t>(b); i < static_cast<size_t>(e); ++i) {
          const int k = usable(nl, i, params, r2);
          if (k <= 1) continue;
          double* f = &out.values[i * kFpfhBins];
          const int* idx = &nl.index[i * stride];
          const double* d2 = &nl.dist2[i * stride];
          double sum[3] = {0, 0, 0};
          for (int j = 1; j < k; ++j) {
            if (d2[j] == 0.0) continue;
            const double inv = 1.0 / d2[j];
            const double* s = &spfh[static_cast<size_t>(idx[j]) * kFpfhBins];
            for (int c = 0; c < kFpfhBins; ++c) {
              const double v = s[c] * inv;
              f[c] += v;
              sum[c / 11] += v;
            }
          }
          for (double& s : sum) s = s != 0.0 ? 100.0 / s : 0.0;
          const double* own = &spfh[i * kFpfhBins];
          for (int c = 0; c < kFpfhBins; ++c) f[c] = f[c] * sum[c / 11] + own[c];
        }
      },
      64);
  return out;
}

Result<FpfhFeatures> compute_fpfh(const PointCloud& cloud, const FpfhParams& params) {
  if (cloud.points.empty())
    return make_error(ErrorCode::kInvalidArgument, "compute_fpfh: the point cloud is empty");
  const KdTree3 tree = build_tree(cloud.points);
  const NeighborLists nl = search_hybrid_all(tree, cloud.points, params.radius, params.max_nn);
  return compute_fpfh(cloud, nl, params);
}

}  // namespace grasprt::registration

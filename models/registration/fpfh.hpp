// Fast Point Feature Histograms, 33 bins, computed exactly as Open3D 0.16's
// ComputeFPFHFeature (so values can be compared one for one):
//
// Pair feature of (p1, n1) and neighbour (p2, n2), d = p2 - p1:
//   if |n1.d^| < |n2.d^| the roles swap (source = the point whose normal is
//   more aligned with d; d -> -d, phi = -(n2.d^)), else phi = n1.d^;
//   u = n_src, v = normalise(d x u), w = u x v;
//   theta = atan2(w.n_tgt, u.n_tgt), alpha = v.n_tgt.
//   A zero-length d or a zero v gives an all-zero feature (it still counts).
// SPFH(p): each neighbour k >= 1 (index 0 is p itself) adds 100/(n-1) to
//   bin floor(11 (theta+pi)/(2pi)), 11 + floor(11 (alpha+1)/2) and
//   22 + floor(11 (phi+1)/2), bins clamped to [0, 10].
// FPFH(p) = SPFH(p) + per-block renormalised (to 100) sum over neighbours
//   k >= 1 at nonzero distance of SPFH(p_k) / |p - p_k|^2.
// A point with fewer than 2 neighbours gets an all-zero histogram.
//
// Layout: row-major, point i's 33 values at [33 i, 33 i + 33).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "models/registration/neighbors.hpp"
#include "models/registration/point_cloud.hpp"

namespace grasprt::registration {

constexpr int kFpfhBins = 33;

struct FpfhParams {
  double radius = 0.025;  // metres (Open3D tutorial: 5 x voxel size)
  int max_nn = 100;
};

struct FpfhFeatures {
  int64_t num_points = 0;
  std::vector<double> values;  // num_points x 33
  const double* row(int64_t i) const { return values.data() + i * kFpfhBins; }
};

// (theta, alpha, phi) for one pair, Open3D's ComputePairFeatures.
Eigen::Vector3d pair_features(const Eigen::Vector3d& p1, const Eigen::Vector3d& n1,
                              const Eigen::Vector3d& p2, const Eigen::Vector3d& n2);

// `neighbors` must be hybrid lists of the cloud against itself with
// params' radius and max_nn (or longer: entries beyond are ignored).
// Errors: kInvalidArgument if the cloud is empty, lacks normals or the lists
// do not match it.
Result<FpfhFeatures> compute_fpfh(const PointCloud& cloud, const NeighborLists& neighbors,
                                  const FpfhParams& params);

// Convenience: builds the tree and searches with params' radius and max_nn.
Result<FpfhFeatures> compute_fpfh(const PointCloud& cloud, const FpfhParams& params);

}  // namespace grasprt::registration

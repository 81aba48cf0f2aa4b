// Fixed-stride neighbour lists from one hybrid (radius + max-nn) kd-tree
// search per point, shared by normal estimation and FPFH so each
// neighbourhood is searched once.
#pragma once

#include <cstdint>
#include <vector>

#include "models/registration/kd_tree.hpp"
#include "models/registration/point_cloud.hpp"

namespace grasprt::registration {

using KdTree3 = KdTree<3, double>;

// Builds a tree over the cloud's points.
KdTree3 build_tree(const std::vector<Eigen::Vector3d>& points);

// For each point i: count[i] neighbours at index[i * max_nn + k] with squared
// distances dist2[i * max_nn + k], nearest first. The point itself is
// usually neighbour 0 (Open3D's convention, which FPFH relies on).
struct NeighborLists {
  int max_nn = 0;
  std::vector<int> count;
  std::vector<int> index;
  std::vector<double> dist2;
};

// Queries every point of `queries` against `tree` (parallel, deterministic).
NeighborLists search_hybrid_all(const KdTree3& tree, const std::vector<Eigen::Vector3d>& queries,
                                double radius, int max_nn);

}  // namespace grasprt::registration

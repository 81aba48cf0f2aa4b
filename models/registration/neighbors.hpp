// Neighbour lists from one hybrid (radius + max-nn) search per point of a
// cloud against itself, shared by normal estimation and FPFH so each
// neighbourhood is searched once (the smaller normal neighbourhood is a
// subset of the FPFH one).
#pragma once

#include <cstdint>
#include <vector>

#include "models/registration/kd_tree.hpp"
#include "models/registration/point_cloud.hpp"

namespace grasprt::registration {

using KdTree3 = KdTree<3, double>;

// Builds a tree over the cloud's points.
KdTree3 build_tree(const std::vector<Eigen::Vector3d>& points);

// For each point i: count[i] entries at index[i * max_nn + k] with squared
// distances dist2[i * max_nn + k]: the point itself first (k = 0, distance
// 0; Open3D's lists also start with it, and FPFH skips it), then the up to
// max_nn - 1 nearest other points with squared distance < radius^2, in no
// particular (but deterministic) order. Ties at the cut go to the lower index.
struct NeighborLists {
  double radius = 0;
  int max_nn = 0;
  std::vector<int> count;
  std::vector<int> index;
  std::vector<double> dist2;
};

// All points of the tree against the tree (parallel, deterministic and
// independent of the thread count). Works leaf by leaf: the candidates of a
// leaf are the points of the leaves within `radius` of its box, and each
// query scans them with a vectorised distance loop; no per-query tree walk
// and no heap.
NeighborLists search_hybrid_self(const KdTree3& tree, double radius, int max_nn);

// Entries of list i with squared distance < radius^2, at most max_nn (the
// nearest; self first). Points into `nl` when no filtering is needed,
// otherwise into `scratch`.
struct NeighborView {
  const int* index;
  const double* dist2;
  int count;
};
struct NeighborScratch {
  std::vector<std::pair<double, int>> pairs;
  std::vector<int> index;
  std::vector<double> dist2;
};
NeighborView select_neighbors(const NeighborLists& nl, size_t i, double radius, int max_nn,
                              NeighborScratch* scratch);

}  // namespace grasprt::registration

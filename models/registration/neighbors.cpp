#include "models/registration/neighbors.hpp"

#include <algorithm>

#include "engine/threads.hpp"

namespace grasprt::registration {
namespace {

// Keeps the `keep` smallest (distance, index) pairs of buf[0, n) at its front.
void keep_nearest(std::pair<double, int>* buf, int n, int keep) {
  if (n > keep) std::nth_element(buf, buf + keep, buf + n);
}

}  // namespace

KdTree3 build_tree(const std::vector<Eigen::Vector3d>& points) {
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double), "Vector3d must be packed");
  return KdTree3(points.empty() ? nullptr : points[0].data(), static_cast<int64_t>(points.size()));
}

NeighborLists search_hybrid_self(const KdTree3& tree, double radius, int max_nn) {
  NeighborLists nl;
  nl.radius = radius;
  nl.max_nn = max_nn;
  const int64_t n = tree.size();
  nl.count.assign(static_cast<size_t>(n), 0);
  nl.index.assign(static_cast<size_t>(n * max_nn), -1);
  nl.dist2.assign(static_cast<size_t>(n * max_nn), 0.0);
  if (n == 0 || max_nn < 1) return nl;
  const double r2 = radius * radius;
  const size_t stride = static_cast<size_t>(max_nn);
  parallel_for(tree.leaf_count(), [&](int64_t lb, int64_t le) {
    std::vector<int> leaves;
    std::vector<double> cx, cy, cz, d2;
    std::vector<int> ci;
    std::vector<std::pair<double, int>> buf;
    for (int64_t l = lb; l < le; ++l) {
      const double* box = tree.leaf_box(static_cast<int>(l));
      leaves.clear();
      tree.leaves_near_box(box, box + 3, r2, &leaves);
      // Candidates in SoA layout (contiguous for the distance loop).
      cx.clear();
      cy.clear();
      cz.clear();
      ci.clear();
      for (const int c : leaves) {
        const auto [b, e] = tree.leaf_range(c);
        for (int pos = b; pos < e; ++pos) {
          const double* p = tree.point_in_leaf_order(pos);
          cx.push_back(p[0]);
          cy.push_back(p[1]);
          cz.push_back(p[2]);
          ci.push_back(tree.original_index(pos));
        }
      }
      const int nc = static_cast<int>(ci.size());
      d2.resize(static_cast<size_t>(nc));
      buf.resize(static_cast<size_t>(nc));
      const auto [qb, qe] = tree.leaf_range(static_cast<int>(l));
      for (int pos = qb; pos < qe; ++pos) {
        const double* q = tree.point_in_leaf_order(pos);
        const int self = tree.original_index(pos);
        const double qx = q[0], qy = q[1], qz = q[2];
#pragma omp simd
        for (int c = 0; c < nc; ++c) {
          const double dx = qx - cx[static_cast<size_t>(c)], dy = qy - cy[static_cast<size_t>(c)],
                       dz = qz - cz[static_cast<size_t>(c)];
          d2[static_cast<size_t>(c)] = dx * dx + dy * dy + dz * dz;
        }
        // Branch-free compaction of the in-radius candidates other than self.
        int k = 0;
        for (int c = 0; c < nc; ++c) {
          buf[static_cast<size_t>(k)] = {d2[static_cast<size_t>(c)], ci[static_cast<size_t>(c)]};
          k += (d2[static_cast<size_t>(c)] < r2) & (ci[static_cast<size_t>(c)] != self);
        }
        keep_nearest(buf.data(), k, max_nn - 1);
        k = std::min(k, max_nn - 1);
        const size_t row = static_cast<size_t>(self) * stride;
        nl.index[row] = self;
        nl.dist2[row] = 0.0;
        for (int j = 0; j < k; ++j) {
          nl.index[row + 1 + static_cast<size_t>(j)] = buf[static_cast<size_t>(j)].second;
          nl.dist2[row + 1 + static_cast<size_t>(j)] = buf[static_cast<size_t>(j)].first;
        }
        nl.count[static_cast<size_t>(self)] = k + 1;
      }
    }
  });
  return nl;
}

NeighborView select_neighbors(const NeighborLists& nl, size_t i, double radius, int max_nn,
                              NeighborScratch* scratch) {
  const size_t row = i * static_cast<size_t>(nl.max_nn);
  const int count = nl.count[i];
  if (radius >= nl.radius && max_nn >= count) return {&nl.index[row], &nl.dist2[row], count};
  const double r2 = radius * radius;
  auto& buf = scratch->pairs;
  buf.clear();
  // Entry 0 is the point itself and always qualifies.
  for (int k = 1; k < count; ++k) {
    if (nl.dist2[row + static_cast<size_t>(k)] < r2)
      buf.emplace_back(nl.dist2[row + static_cast<size_t>(k)],
                       nl.index[row + static_cast<size_t>(k)]);
  }
  const int keep = std::max(0, max_nn - 1);
  keep_nearest(buf.data(), static_cast<int>(buf.size()), keep);
  const int k = std::min(static_cast<int>(buf.size()), keep);
  scratch->index.resize(static_cast<size_t>(k + 1));
  scratch->dist2.resize(static_cast<size_t>(k + 1));
  scratch->index[0] = nl.index[row];
  scratch->dist2[0] = 0.0;
  for (int j = 0; j < k; ++j) {
    scratch->index[static_cast<size_t>(j + 1)] = buf[static_cast<size_t>(j)].second;
    scratch->dist2[static_cast<size_t>(j + 1)] = buf[static_cast<size_t>(j)].first;
  }
  return {scratch->index.data(), scratch->dist2.data(), max_nn >= 1 ? k + 1 : 0};
}

}  // namespace grasprt::registration

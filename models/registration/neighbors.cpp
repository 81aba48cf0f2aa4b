#include "models/registration/neighbors.hpp"

#include "engine/threads.hpp"

namespace grasprt::registration {

KdTree3 build_tree(const std::vector<Eigen::Vector3d>& points) {
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double), "Vector3d must be packed");
  return KdTree3(points.empty() ? nullptr : points[0].data(), static_cast<int64_t>(points.size()));
}

NeighborLists search_hybrid_all(const KdTree3& tree, const std::vector<Eigen::Vector3d>& queries,
                                double radius, int max_nn) {
  NeighborLists nl;
  nl.max_nn = max_nn;
  const int64_t n = static_cast<int64_t>(queries.size());
  nl.count.assign(static_cast<size_t>(n), 0);
  nl.index.assign(static_cast<size_t>(n * max_nn), -1);
  nl.dist2.assign(static_cast<size_t>(n * max_nn), 0.0);
  parallel_for(
      n,
      [&](int64_t b, int64_t e) {
        std::vector<std::pair<double, int>> buf;
        buf.reserve(static_cast<size_t>(max_nn));
        for (int64_t i = b; i < e; ++i) {
          const int k =
              tree.search_hybrid(queries[static_cast<size_t>(i)].data(), radius, max_nn, &buf);
          nl.count[static_cast<size_t>(i)] = k;
          for (int j = 0; j < k; ++j) {
            nl.index[static_cast<size_t>(i * max_nn + j)] = buf[static_cast<size_t>(j)].second;
            nl.dist2[static_cast<size_t>(i * max_nn + j)] = buf[static_cast<size_t>(j)].first;
          }
        }
      },
      64);
  return nl;
}

}  // namespace grasprt::registration

#include "models/registration/normals.hpp"

#include <Eigen/Eigenvalues>
#include <string>

#include "engine/threads.hpp"

namespace grasprt::registration {

Eigen::Vector3d pca_normal(const std::vector<Eigen::Vector3d>& points, const int* idx, int count) {
  if (count < 3) return Eigen::Vector3d::Zero();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int k = 0; k < count; ++k) mean += points[static_cast<size_t>(idx[k])];
  mean /= count;
  // Two-pass (centred) covariance: no cancellation for clouds far from the origin.
  double xx = 0, xy = 0, xz = 0, yy = 0, yz = 0, zz = 0;
  for (int k = 0; k < count; ++k) {
    const Eigen::Vector3d d = points[static_cast<size_t>(idx[k])] - mean;
    xx += d.x() * d.x();
    xy += d.x() * d.y();
    xz += d.x() * d.z();
    yy += d.y() * d.y();
    yz += d.y() * d.z();
    zz += d.z() * d.z();
  }
  Eigen::Matrix3d cov;
  cov << xx, xy, xz, xy, yy, yz, xz, yz, zz;
  if (cov.isZero(0.0)) return Eigen::Vector3d::Zero();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(cov / count);
  Eigen::Vector3d n = es.eigenvectors().col(0);
  const double len = n.norm();
  return len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::Zero();
}

Status estimate_normals(PointCloud* cloud, const NeighborLists& nl, const NormalParams& params) {
  const size_t n = cloud->points.size();
  if (n == 0)
    return make_error(ErrorCode::kInvalidArgument, "estimate_normals: the point cloud is empty");
  if (nl.count.size() != n) {
    return make_error(ErrorCode::kInvalidArgument, "estimate_normals: neighbour lists cover " +
                                                       std::to_string(nl.count.size()) +
                                                       " points, cloud has " + std::to_string(n));
  }
  if (!(params.radius > 0) || params.max_nn < 1) {
    return make_error(ErrorCode::kInvalidArgument,
                      "estimate_normals: radius must be > 0 and max_nn >= 1");
  }
  if (nl.radius < params.radius || (nl.max_nn < params.max_nn && nl.max_nn < static_cast<int>(n))) {
    return make_error(ErrorCode::kInvalidArgument,
                      "estimate_normals: neighbour lists (radius " + std::to_string(nl.radius) +
                          ", max_nn " + std::to_string(nl.max_nn) +
                          ") are smaller than the requested neighbourhood");
  }
  const Eigen::Vector3d c = centroid(cloud->points);
  cloud->normals.resize(n);
  parallel_for(
      static_cast<int64_t>(n),
      [&](int64_t b, int64_t e) {
        NeighborScratch scratch;
        for (int64_t i = b; i < e; ++i) {
          const NeighborView v =
              select_neighbors(nl, static_cast<size_t>(i), params.radius, params.max_nn, &scratch);
          Eigen::Vector3d nrm = pca_normal(cloud->points, v.index, v.count);
          if (nrm.isZero(0.0)) nrm = Eigen::Vector3d(0, 0, 1);
          const Eigen::Vector3d& p = cloud->points[static_cast<size_t>(i)];
          switch (params.orientation) {
            case NormalOrientation::kNone:
              break;
            case NormalOrientation::kTowardsViewpoint:
              if (nrm.dot(params.viewpoint - p) < 0) nrm = -nrm;
              break;
            case NormalOrientation::kAwayFromCentroid:
              if (nrm.dot(p - c) < 0) nrm = -nrm;
              break;
          }
          cloud->normals[static_cast<size_t>(i)] = nrm;
        }
      },
      64);
  return Status::ok();
}

Status estimate_normals(PointCloud* cloud, const NormalParams& params) {
  if (cloud->points.empty())
    return make_error(ErrorCode::kInvalidArgument, "estimate_normals: the point cloud is empty");
  const KdTree3 tree = build_tree(cloud->points);
  const NeighborLists nl = search_hybrid_self(tree, params.radius, params.max_nn);
  return estimate_normals(cloud, nl, params);
}

}  // namespace grasprt::registration

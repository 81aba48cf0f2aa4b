#include "models/registration/point_cloud.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <string>

namespace grasprt::registration {

Status validate_cloud(const PointCloud& cloud, std::string_view name, size_t min_points) {
  const std::string n(name);
  if (cloud.points.empty())
    return make_error(ErrorCode::kInvalidArgument, "point cloud '" + n + "' is empty");
  if (cloud.points.size() < min_points) {
    return make_error(ErrorCode::kInvalidArgument,
                      "point cloud '" + n + "' has " + std::to_string(cloud.points.size()) +
                          " points, need at least " + std::to_string(min_points));
  }
  if (!cloud.normals.empty() && cloud.normals.size() != cloud.points.size()) {
    return make_error(ErrorCode::kInvalidArgument,
                      "point cloud '" + n + "' has " + std::to_string(cloud.normals.size()) +
                          " normals for " + std::to_string(cloud.points.size()) + " points");
  }
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    if (!cloud.points[i].allFinite()) {
      return make_error(ErrorCode::kInvalidArgument,
                        "point cloud '" + n + "' point " + std::to_string(i) + " is not finite");
    }
  }
  // Degeneracy: the spread along the second principal axis must be a
  // non-negligible fraction of the largest (relative, so units do not matter).
  const Eigen::Vector3d c = centroid(cloud.points);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : cloud.points) cov += (p - c) * (p - c).transpose();
  cov /= static_cast<double>(cloud.points.size());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d ev = es.eigenvalues();  // ascending
  if (!(ev(2) > 0.0) || ev(1) <= 1e-12 * ev(2)) {
    return make_error(ErrorCode::kInvalidArgument, "point cloud '" + n + "' is degenerate: its " +
                                                       std::to_string(cloud.points.size()) +
                                                       " points are coincident or collinear");
  }
  return Status::ok();
}

Status validate_mesh(const TriangleMesh& mesh, std::string_view name) {
  const std::string n(name);
  if (mesh.vertices.empty() || mesh.triangles.empty()) {
    return make_error(ErrorCode::kInvalidArgument,
                      "mesh '" + n + "' has " + std::to_string(mesh.vertices.size()) +
                          " vertices and " + std::to_string(mesh.triangles.size()) +
                          " triangles; need both");
  }
  const int nv = static_cast<int>(mesh.vertices.size());
  double area = 0.0;
  for (size_t t = 0; t < mesh.triangles.size(); ++t) {
    const Eigen::Vector3i& f = mesh.triangles[t];
    for (int k = 0; k < 3; ++k) {
      if (f(k) < 0 || f(k) >= nv) {
        return make_error(ErrorCode::kInvalidArgument,
                          "mesh '" + n + "' triangle " + std::to_string(t) + " has vertex index " +
                              std::to_string(f(k)) + " outside [0, " + std::to_string(nv) + ")");
      }
    }
    area += (mesh.vertices[f(1)] - mesh.vertices[f(0)])
                .cross(mesh.vertices[f(2)] - mesh.vertices[f(0)])
                .norm();
  }
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    if (!mesh.vertices[i].allFinite()) {
      return make_error(ErrorCode::kInvalidArgument,
                        "mesh '" + n + "' vertex " + std::to_string(i) + " is not finite");
    }
  }
  if (!(area > 0.0) || !std::isfinite(area)) {
    return make_error(ErrorCode::kInvalidArgument, "mesh '" + n + "' has zero total surface area");
  }
  return Status::ok();
}

Eigen::Vector3d centroid(const std::vector<Eigen::Vector3d>& points) {
  Eigen::Vector3d s = Eigen::Vector3d::Zero();
  for (const auto& p : points) s += p;
  return points.empty() ? s : Eigen::Vector3d(s / static_cast<double>(points.size()));
}

void transform_in_place(PointCloud& cloud, const Eigen::Matrix4d& T) {
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = T.topRightCorner<3, 1>();
  for (auto& p : cloud.points) p = R * p + t;
  for (auto& n : cloud.normals) n = R * n;
}

PointCloud transformed(const PointCloud& cloud, const Eigen::Matrix4d& T) {
  PointCloud out = cloud;
  transform_in_place(out, T);
  return out;
}

void bounding_box(const std::vector<Eigen::Vector3d>& points, Eigen::Vector3d* lo,
                  Eigen::Vector3d* hi) {
  if (points.empty()) {
    *lo = *hi = Eigen::Vector3d::Zero();
    return;
  }
  *lo = *hi = points[0];
  for (const auto& p : points) {
    *lo = lo->cwiseMin(p);
    *hi = hi->cwiseMax(p);
  }
}

}  // namespace grasprt::registration

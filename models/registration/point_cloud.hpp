// Point clouds and triangle meshes for the grasp-pose stage (units: metres).
//
// A PointCloud holds positions and, optionally, one unit normal per point
// (`normals` is either empty or the same length as `points`). Rigid
// transforms are 4x4 homogeneous matrices acting on column vectors:
// p' = R p + t with T = [R t; 0 1].
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string_view>
#include <vector>

#include "engine/status.hpp"

namespace grasprt::registration {

struct PointCloud {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> normals;  // empty, or one per point

  size_t size() const { return points.size(); }
  bool empty() const { return points.empty(); }
  bool has_normals() const { return !normals.empty() && normals.size() == points.size(); }
};

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3i> triangles;  // indices into `vertices`
};

// Checks that `cloud` (called `name` in messages) has at least `min_points`
// finite points, normals of matching length if any, and spans at least two
// dimensions (not all coincident or collinear). kInvalidArgument otherwise.
Status validate_cloud(const PointCloud& cloud, std::string_view name, size_t min_points);

// Checks indices, finiteness and that the mesh has positive total area.
Status validate_mesh(const TriangleMesh& mesh, std::string_view name);

Eigen::Vector3d centroid(const std::vector<Eigen::Vector3d>& points);

// Applies T to points and T's rotation to normals.
PointCloud transformed(const PointCloud& cloud, const Eigen::Matrix4d& T);
void transform_in_place(PointCloud& cloud, const Eigen::Matrix4d& T);

// Axis-aligned bounding box; both zero for an empty list.
void bounding_box(const std::vector<Eigen::Vector3d>& points, Eigen::Vector3d* lo,
                  Eigen::Vector3d* hi);

}  // namespace grasprt::registration

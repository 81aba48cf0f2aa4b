// Surface normals by PCA over hybrid neighbourhoods (Open3D's
// EstimateNormals): the normal of point i is the eigenvector of the smallest
// eigenvalue of the covariance of its neighbours (the point included).
// Fewer than 3 neighbours give (0, 0, 1), as in Open3D.
//
// Orientation: PCA fixes a normal only up to sign. kNone keeps the solver's
// sign (arbitrary but deterministic), kTowardsViewpoint flips normals to face
// `viewpoint` (Open3D's orient_normals_towards_camera_location), and
// kAwayFromCentroid (the default) flips them to point away from the cloud's
// centroid. The last rule moves with the cloud under a rigid transform, so a
// source and a target oriented this way get comparable FPFH descriptors.
#pragma once

#include "models/registration/neighbors.hpp"
#include "models/registration/point_cloud.hpp"

namespace grasprt::registration {

enum class NormalOrientation { kNone, kTowardsViewpoint, kAwayFromCentroid };

struct NormalParams {
  double radius = 0.01;  // metres (Open3D tutorial: 2 x voxel size)
  int max_nn = 30;
  NormalOrientation orientation = NormalOrientation::kAwayFromCentroid;
  Eigen::Vector3d viewpoint = Eigen::Vector3d::Zero();
};

// Fills cloud->normals. `neighbors` are hybrid lists of the cloud against
// itself whose radius and max_nn are at least params' (a longer list, such as
// FPFH's, is trimmed to its max_nn nearest within radius, which is exactly
// the smaller search's answer). Errors: kInvalidArgument for an empty cloud,
// lists of the wrong size or lists searched with a smaller neighbourhood.
Status estimate_normals(PointCloud* cloud, const NeighborLists& neighbors,
                        const NormalParams& params);

// Convenience: builds the tree and searches with params' radius and max_nn.
Status estimate_normals(PointCloud* cloud, const NormalParams& params);

// Unit eigenvector of the smallest eigenvalue of the neighbours' covariance
// (zero vector if fewer than 3 points or the covariance is zero).
Eigen::Vector3d pca_normal(const std::vector<Eigen::Vector3d>& points, const int* idx, int count);

}  // namespace grasprt::registration

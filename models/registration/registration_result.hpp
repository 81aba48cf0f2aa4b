// The result type shared by global (RANSAC) and local (ICP) registration, and
// the evaluation both use: for each source point transformed by T, its
// nearest target point closer than `max_correspondence_distance` is a match;
// fitness = matches / source points, inlier_rmse = sqrt(mean squared match
// distance) in metres (Open3D's definitions).
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "models/registration/neighbors.hpp"
#include "models/registration/point_cloud.hpp"

namespace grasprt::registration {

struct RegistrationResult {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  // source -> target
  double fitness = 0.0;
  double inlier_rmse = 0.0;
  int64_t num_inliers = 0;
  int iterations = 0;       // RANSAC hypotheses drawn / ICP iterations run
  int64_t validations = 0;  // RANSAC: hypotheses that passed the checkers
  bool converged = false;   // ICP: stopped by the relative criteria, not the cap

  // Open3D's IsBetterRANSACThan: higher fitness, then lower RMSE.
  bool better_than(const RegistrationResult& o) const {
    return fitness > o.fitness || (fitness == o.fitness && inlier_rmse < o.inlier_rmse);
  }
};

// Evaluates `T` as described above. Deterministic for any thread count
// (sums are combined over fixed blocks in order).
RegistrationResult evaluate_registration(const PointCloud& source, const KdTree3& target_tree,
                                         double max_correspondence_distance,
                                         const Eigen::Matrix4d& T);

}  // namespace grasprt::registration

// Global registration: RANSAC over FPFH correspondences (Open3D's
// RegistrationRANSACBasedOnFeatureMatching), made deterministic.
//
// Correspondences: each source point's nearest target point in FPFH space;
// with `mutual_filter`, only mutually nearest pairs (falling back to all
// pairs if fewer than 3 * ransac_n survive). Each iteration samples ransac_n
// correspondences uniformly with replacement, rejects the sample if an edge
// length differs by more than the ratio (||s_i - s_j|| < r ||t_i - t_j|| or
// the reverse), estimates T by Kabsch, rejects it if a sampled source point
// lands farther than max_correspondence_distance from its target, and scores
// the rest with evaluate_registration. On every improvement the iteration
// bound shrinks to ceil(log(1 - confidence) / log(1 - w^ransac_n)), w = the
// fraction of correspondences T explains.
//
// Determinism: iteration i draws its sample from Philox(seed, stream i), and
// hypotheses are evaluated in parallel in fixed batches but accepted strictly
// in iteration order, so the result equals the serial loop's and does not
// depend on the thread count. (Open3D's parallel loop does not have this
// property.) A hypothesis whose running match count can no longer beat the
// best of earlier batches is abandoned early; that cannot change the result.
#pragma once

#include <cstdint>

#include "models/registration/fpfh.hpp"
#include "models/registration/registration_result.hpp"

namespace grasprt::registration {

struct RansacParams {
  double max_correspondence_distance = 0.0075;  // metres (tutorial: 1.5 x voxel)
  int ransac_n = 3;
  bool mutual_filter = true;
  double edge_length_ratio = 0.9;  // 0 disables the edge-length checker
  bool distance_check = true;
  int max_iteration = 100000;
  double confidence = 0.999;  // 1 disables the early exit
  uint64_t seed = 0;
};

// (source index, target index) pairs.
using Correspondences = std::vector<std::pair<int, int>>;

// Nearest-neighbour correspondences in feature space (see above).
Correspondences feature_correspondences(const FpfhFeatures& source, const FpfhFeatures& target,
                                        bool mutual_filter, int ransac_n);

// Errors: kInvalidArgument for empty clouds, features that do not match the
// clouds or bad parameters; kNoConvergence (naming the counts) when no
// hypothesis passes the checkers.
Result<RegistrationResult> ransac_registration(const PointCloud& source, const PointCloud& target,
                                               const KdTree3& target_tree,
                                               const FpfhFeatures& source_features,
                                               const FpfhFeatures& target_features,
                                               const RansacParams& params);

}  // namespace grasprt::registration

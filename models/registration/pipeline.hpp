// The registration pipeline: (optional) voxel down-sampling, PCA normals,
// FPFH, RANSAC over FPFH correspondences, ICP refinement, with the time of
// each step. Radii default to the Open3D tutorial's multiples of the voxel
// size v: normals Hybrid(2v, 30), FPFH Hybrid(5v, 100), RANSAC distance
// 1.5v; ICP distance defaults to 1.0v (the tutorial's 0.4v is tuned for its
// dense scans; here ICP runs on the down-sampled clouds).
//
// Half-turn candidates: a shape with a two-fold symmetry (the two-finger
// gripper: a half turn about its approach axis maps it onto itself, up to
// what the crop and the noise break) has two registration basins of almost
// equal fitness, and RANSAC picks either. A two-fold symmetry axis of a
// point set is always one of its principal axes, so after ICP the pipeline
// also tries the refined pose composed with the half turn about each
// principal axis of the source (through its centroid), refines those whose
// starting fitness is within `half_turn_min_fitness_ratio` of the refined
// fitness, and keeps the best (higher fitness, then lower RMSE; ties keep
// the earlier candidate). Deterministic; it costs one evaluation per axis
// and an ICP per kept candidate (about 3 % of a 10k-point registration).
#pragma once

#include <cstdint>

#include "models/registration/fpfh.hpp"
#include "models/registration/icp.hpp"
#include "models/registration/normals.hpp"
#include "models/registration/ransac.hpp"

namespace grasprt::registration {

struct PipelineParams {
  double voxel_size = 0.005;  // metres; sets the radii below when they are 0
  bool downsample = true;     // false: use the clouds as given (benchmarks)
  double normal_radius = 0;   // 0 -> 2 v
  int normal_max_nn = 30;
  NormalOrientation orientation = NormalOrientation::kAwayFromCentroid;
  double feature_radius = 0;  // 0 -> 5 v
  int feature_max_nn = 100;
  double ransac_distance = 0;  // 0 -> 1.5 v
  int ransac_max_iteration = 100000;
  double ransac_confidence = 0.999;
  bool mutual_filter = true;
  double icp_distance = 0;  // 0 -> 1.0 v
  IcpMethod icp_method = IcpMethod::kPointToPlane;
  // Tighter than Open3D's defaults (30, 1e-6, 1e-6): its rmse criterion is
  // absolute (metres), and 1e-6 m stops mm-scale problems after 3 steps.
  int icp_max_iteration = 60;
  double icp_relative_fitness = 1e-6;
  double icp_relative_rmse = 1e-8;
  bool half_turn_candidates = true;
  double half_turn_min_fitness_ratio = 0.8;
  uint64_t seed = 0;

  double resolved_normal_radius() const {
    return normal_radius > 0 ? normal_radius : 2 * voxel_size;
  }
  double resolved_feature_radius() const {
    return feature_radius > 0 ? feature_radius : 5 * voxel_size;
  }
  double resolved_ransac_distance() const {
    return ransac_distance > 0 ? ransac_distance : 1.5 * voxel_size;
  }
  double resolved_icp_distance() const {
    return icp_distance > 0 ? icp_distance : 1.0 * voxel_size;
  }
};

// Seconds per step (wall clock).
struct StepTimes {
  double downsample = 0, normals = 0, fpfh = 0, ransac = 0, icp = 0;
  double total() const { return downsample + normals + fpfh + ransac + icp; }
};

// A cloud ready for registration: down-sampled, with normals, features and
// a kd-tree over its points.
struct PreparedCloud {
  PointCloud cloud;
  FpfhFeatures features;
  KdTree3 tree;
};

// Errors: kInvalidArgument (validate_cloud on the input and on the
// down-sampled cloud, named `name`; bad parameters).
Result<PreparedCloud> prepare_cloud(const PointCloud& input, std::string_view name,
                                    const PipelineParams& params, StepTimes* times);

struct PipelineResult {
  RegistrationResult global;   // RANSAC
  RegistrationResult refined;  // ICP, from global.transform or one of its half turns
  // -1: refined from global.transform; 0-2: from its half turn about the
  // source's principal axis of that rank (0 = largest variance).
  int half_turn_axis = -1;
  StepTimes times;
  int64_t source_points = 0, target_points = 0;  // after down-sampling
};

// Registers `source` onto `target` (result transform maps source -> target).
// Errors: as prepare_cloud, ransac_registration and icp_registration.
Result<PipelineResult> register_prepared(const PreparedCloud& source, const PreparedCloud& target,
                                         const PipelineParams& params, StepTimes times = {});
Result<PipelineResult> register_clouds(const PointCloud& source, const PointCloud& target,
                                       const PipelineParams& params);

}  // namespace grasprt::registration

// Grasp pose for the robot from a generated gripper shape (GraspControl,
// Sec. III-C, Fig. 4): register the gripper CAD model (source) onto the
// shape (target) with FPFH + RANSAC + ICP on the down-sampled clouds, then
// refine once more the other way round: raw shape points (up to
// refine_points, evenly strided) point-to-plane onto the dense model
// samples with their exact mesh normals. The model is complete, so a cropped
// or partial shape does not bias this last step, and no voxel averaging
// blurs its edges. Then, on the registered model:
//   T     = centroid of the registered gripper model (c_gripper);
//   p1,p2 = centroids of the two finger-tip subsets (finger_tips());
//   width = |p2 - p1|;
//   R     = [x y z]: x = (p2 - p1)/|p2 - p1| (grasping axis), z = the
//           approach direction c_gripper -> p_mid = (p1 + p2)/2 made
//           orthogonal to x, y = z x x (right-handed, det R = +1).
// All in the target's frame, metres. score = fitness * max(0, 1 -
// inlier_rmse / icp_distance), in [0, 1].
//
// A two-finger gripper is symmetric under a half turn about its approach
// axis; the two registrations that differ by it give the same physical grasp
// with p1 and p2 (and the signs of x, y) swapped.
//
// Failure is explicit: if registration cannot converge or the fit is too
// poor, the GraspPose has success = false, the error code and a reason, and
// every numeric field NaN, so a robot never receives a garbage pose.
#pragma once

#include <string>

#include "models/registration/gripper_model.hpp"
#include "models/registration/pipeline.hpp"

namespace grasprt::registration {

struct GripperModel {
  PreparedCloud prepared;  // down-sampled model with normals and FPFH
  PointCloud dense;        // surface samples with mesh normals (refinement target)
  KdTree3 dense_tree;
  FingerTips tips;  // in the model frame, from tip_samples samples
  std::string name;
};

struct GraspParams {
  PipelineParams registration;
  int64_t model_samples = 20000;  // surface samples of a model mesh
  int64_t tip_samples = 400000;   // samples for the finger-tip key points (< 0.3 mm noise)
  uint64_t model_seed = 1;
  int64_t refine_points = 4000;  // shape points used by the final refinement
  int refine_max_iteration = 50;
  Eigen::Vector3d approach = Eigen::Vector3d::UnitZ();  // model-frame approach axis
  double tip_depth = 0.01;                              // metres, see finger_tips()
  double min_fitness = 0.3;                             // below: failed grasp
};

// From a mesh in the model frame described in gripper_model.hpp.
Result<GripperModel> make_gripper_model(const TriangleMesh& mesh, std::string name,
                                        const GraspParams& params);

struct GraspPose {
  bool success = false;
  ErrorCode failure_code = ErrorCode::kOk;
  std::string failure_reason;
  Eigen::Matrix3d R;
  Eigen::Vector3d T, p1, p2;
  double width, fitness, inlier_rmse, score;
  Eigen::Matrix4d model_to_shape;  // registered transform
  StepTimes times;
};

// Errors (returned, not a failed grasp): kInvalidArgument for an empty or
// degenerate shape or bad parameters. Registration failures (kNoConvergence,
// fitness below min_fitness) give a GraspPose with success = false.
Result<GraspPose> estimate_grasp_pose(const GripperModel& model, const PointCloud& shape,
                                      const GraspParams& params);

// The pose from a known model -> shape transform (no registration).
GraspPose grasp_from_transform(const FingerTips& tips, const Eigen::Matrix4d& model_to_shape);

}  // namespace grasprt::registration

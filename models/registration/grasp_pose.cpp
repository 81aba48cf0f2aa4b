#include "models/registration/grasp_pose.hpp"

#include <chrono>
#include <cmath>
#include <limits>

#include "models/registration/surface_sampling.hpp"

namespace grasprt::registration {
namespace {

GraspPose failed(ErrorCode code, std::string reason, const StepTimes& times) {
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  GraspPose g;
  g.success = false;
  g.failure_code = code;
  g.failure_reason = std::move(reason);
  g.R.setConstant(nan);
  g.T.setConstant(nan);
  g.p1.setConstant(nan);
  g.p2.setConstant(nan);
  g.width = g.fitness = g.inlier_rmse = g.score = nan;
  g.model_to_shape.setConstant(nan);
  g.times = times;
  return g;
}

}  // namespace

Result<GripperModel> make_gripper_model(const TriangleMesh& mesh, std::string name,
                                        const GraspParams& params) {
  GripperModel m;
  m.name = std::move(name);
  GRASPRT_ASSIGN_OR_RETURN(m.dense, sample_surface(mesh, params.model_samples, params.model_seed));
  {
    GRASPRT_ASSIGN_OR_RETURN(PointCloud tip_cloud,
                             sample_surface(mesh, params.tip_samples, params.model_seed + 1));
    GRASPRT_ASSIGN_OR_RETURN(m.tips,
                             finger_tips(tip_cloud.points, params.approach, params.tip_depth));
  }
  m.dense_tree = build_tree(m.dense.points);
  StepTimes t;
  GRASPRT_ASSIGN_OR_RETURN(m.prepared, prepare_cloud(m.dense, m.name, params.registration, &t));
  return m;
}

GraspPose grasp_from_transform(const FingerTips& tips, const Eigen::Matrix4d& M) {
  GraspPose g;
  const Eigen::Matrix3d Rm = M.topLeftCorner<3, 3>();
  const Eigen::Vector3d tm = M.topRightCorner<3, 1>();
  g.T = Rm * tips.centroid + tm;
  g.p1 = Rm * tips.p1 + tm;
  g.p2 = Rm * tips.p2 + tm;
  g.width = (g.p2 - g.p1).norm();
  const Eigen::Vector3d x = (g.p2 - g.p1).normalized();
  const Eigen::Vector3d mid = 0.5 * (g.p1 + g.p2);
  Eigen::Vector3d z = mid - g.T;
  z = (z - x * x.dot(z)).normalized();
  g.R.col(0) = x;
  g.R.col(1) = z.cross(x);
  g.R.col(2) = z;
  g.model_to_shape = M;
  g.success = true;
  return g;
}

Result<GraspPose> estimate_grasp_pose(const GripperModel& model, const PointCloud& shape,
                                      const GraspParams& params) {
  if (!(params.min_fitness >= 0 && params.min_fitness <= 1)) {
    return make_error(ErrorCode::kInvalidArgument, "grasp pose: min_fitness must be in [0, 1]");
  }
  StepTimes times;
  GRASPRT_ASSIGN_OR_RETURN(PreparedCloud target,
                           prepare_cloud(shape, "gripper shape", params.registration, &times));
  Result<PipelineResult> reg =
      register_prepared(model.prepared, target, params.registration, times);
  if (!reg.is_ok()) {
    if (reg.status().code() == ErrorCode::kInvalidArgument) return reg.status();
    return failed(reg.status().code(), reg.status().message(), times);
  }
  // Final refinement: shape -> dense model, then inverted.
  Eigen::Matrix4d T = reg->refined.transform;
  {
    const auto t0 = std::chrono::steady_clock::now();
    PointCloud sub;
    const size_t stride = std::max<size_t>(
        1, shape.size() / static_cast<size_t>(std::max<int64_t>(1, params.refine_points)));
    for (size_t i = 0; i < shape.size(); i += stride) sub.points.push_back(shape.points[i]);
    IcpParams ip;
    ip.max_correspondence_distance = params.registration.resolved_icp_distance();
    ip.max_iteration = params.refine_max_iteration;
    ip.relative_fitness = params.registration.icp_relative_fitness;
    ip.relative_rmse = params.registration.icp_relative_rmse;
    Result<RegistrationResult> fine =
        icp_registration(sub, model.dense, model.dense_tree, T.inverse(), ip);
    if (fine.is_ok()) T = fine->transform.inverse();
    reg->times.icp += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  const RegistrationResult r = evaluate_registration(
      model.prepared.cloud, target.tree, params.registration.resolved_icp_distance(), T);
  if (r.fitness < params.min_fitness) {
    return failed(ErrorCode::kNoConvergence,
                  "registration fitness " + std::to_string(r.fitness) + " is below min_fitness " +
                      std::to_string(params.min_fitness) + " (inlier RMSE " +
                      std::to_string(r.inlier_rmse) + " m)",
                  reg->times);
  }
  GraspPose g = grasp_from_transform(model.tips, r.transform);
  if (!(g.width > 0) || !g.R.allFinite()) {
    return failed(ErrorCode::kNoConvergence, "degenerate finger tips after registration",
                  reg->times);
  }
  g.fitness = r.fitness;
  g.inlier_rmse = r.inlier_rmse;
  const double d = params.registration.resolved_icp_distance();
  g.score = r.fitness * std::max(0.0, 1.0 - r.inlier_rmse / d);
  g.times = reg->times;
  return g;
}

}  // namespace grasprt::registration

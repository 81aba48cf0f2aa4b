#include "models/registration/pipeline.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <array>
#include <chrono>
#include <numbers>
#include <string>

#include "models/registration/voxel_downsample.hpp"

namespace grasprt::registration {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

Result<PreparedCloud> prepare_cloud(const PointCloud& input, std::string_view name,
                                    const PipelineParams& p, StepTimes* times) {
  if (!(p.voxel_size > 0)) {
    return make_error(ErrorCode::kInvalidArgument,
                      "registration: voxel_size must be > 0, got " + std::to_string(p.voxel_size));
  }
  GRASPRT_RETURN_IF_ERROR(validate_cloud(input, name, 3));
  PreparedCloud out;
  auto t0 = std::chrono::steady_clock::now();
  if (p.downsample) {
    GRASPRT_ASSIGN_OR_RETURN(out.cloud, voxel_downsample(input, p.voxel_size));
    out.cloud.normals.clear();
    GRASPRT_RETURN_IF_ERROR(validate_cloud(out.cloud,
                                           std::string(name) + " (after voxel down-sampling at " +
                                               std::to_string(p.voxel_size) + " m)",
                                           3));
  } else {
    out.cloud.points = input.points;
  }
  times->downsample += seconds_since(t0);

  t0 = std::chrono::steady_clock::now();
  const NormalParams np{p.resolved_normal_radius(), p.normal_max_nn, p.orientation,
                        Eigen::Vector3d::Zero()};
  const FpfhParams fp{p.resolved_feature_radius(), p.feature_max_nn};
  out.tree = build_tree(out.cloud.points);
  // One search serves both: normals use the prefix within their smaller radius / count.
  const bool shared = np.radius <= fp.radius && np.max_nn <= fp.max_nn;
  NeighborLists nl =
      search_hybrid_self(out.tree, shared ? fp.radius : np.radius, shared ? fp.max_nn : np.max_nn);
  GRASPRT_RETURN_IF_ERROR(estimate_normals(&out.cloud, nl, np));
  times->normals += seconds_since(t0);

  t0 = std::chrono::steady_clock::now();
  if (!shared) nl = search_hybrid_self(out.tree, fp.radius, fp.max_nn);
  GRASPRT_ASSIGN_OR_RETURN(out.features, compute_fpfh(out.cloud, nl, fp));
  times->fpfh += seconds_since(t0);
  return out;
}

namespace {

// Half turns about the source's principal axes through its centroid, in
// source coordinates, in the order of decreasing variance.
std::array<Eigen::Matrix4d, 3> principal_half_turns(const PointCloud& cloud) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& q : cloud.points) c += q;
  c /= static_cast<double>(cloud.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& q : cloud.points) cov += (q - c) * (q - c).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  std::array<Eigen::Matrix4d, 3> out;
  for (int a = 0; a < 3; ++a) {
    const Eigen::Vector3d axis = es.eigenvectors().col(2 - a);  // eigenvalues ascend
    const Eigen::Matrix3d R = Eigen::AngleAxisd(std::numbers::pi, axis).toRotationMatrix();
    out[static_cast<size_t>(a)] = Eigen::Matrix4d::Identity();
    out[static_cast<size_t>(a)].topLeftCorner<3, 3>() = R;
    out[static_cast<size_t>(a)].topRightCorner<3, 1>() = c - R * c;
  }
  return out;
}

void refine_half_turns(const PreparedCloud& source, const PreparedCloud& target,
                       const IcpParams& ip, const PipelineParams& p, PipelineResult* r) {
  const std::array<Eigen::Matrix4d, 3> turns = principal_half_turns(source.cloud);
  const Eigen::Matrix4d base = r->refined.transform;
  for (int a = 0; a < 3; ++a) {
    const Eigen::Matrix4d init = base * turns[static_cast<size_t>(a)];
    const RegistrationResult start =
        evaluate_registration(source.cloud, target.tree, ip.max_correspondence_distance, init);
    if (start.fitness < p.half_turn_min_fitness_ratio * r->refined.fitness) continue;
    // A candidate that ICP cannot refine is simply not taken.
    auto cand = icp_registration(source.cloud, target.cloud, target.tree, init, ip);
    if (cand.is_ok() && cand.value().better_than(r->refined)) {
      r->refined = std::move(cand).value();
      r->half_turn_axis = a;
    }
  }
}

}  // namespace

Result<PipelineResult> register_prepared(const PreparedCloud& source, const PreparedCloud& target,
                                         const PipelineParams& p, StepTimes times) {
  PipelineResult r;
  r.source_points = static_cast<int64_t>(source.cloud.size());
  r.target_points = static_cast<int64_t>(target.cloud.size());
  RansacParams rp;
  rp.max_correspondence_distance = p.resolved_ransac_distance();
  rp.mutual_filter = p.mutual_filter;
  rp.max_iteration = p.ransac_max_iteration;
  rp.confidence = p.ransac_confidence;
  rp.seed = p.seed;
  auto t0 = std::chrono::steady_clock::now();
  GRASPRT_ASSIGN_OR_RETURN(r.global, ransac_registration(source.cloud, target.cloud, target.tree,
                                                         source.features, target.features, rp));
  times.ransac += seconds_since(t0);

  IcpParams ip;
  ip.max_correspondence_distance = p.resolved_icp_distance();
  ip.method = p.icp_method;
  ip.max_iteration = p.icp_max_iteration;
  ip.relative_fitness = p.icp_relative_fitness;
  ip.relative_rmse = p.icp_relative_rmse;
  t0 = std::chrono::steady_clock::now();
  GRASPRT_ASSIGN_OR_RETURN(
      r.refined, icp_registration(source.cloud, target.cloud, target.tree, r.global.transform, ip));
  if (p.half_turn_candidates) refine_half_turns(source, target, ip, p, &r);
  times.icp += seconds_since(t0);
  r.times = times;
  return r;
}

Result<PipelineResult> register_clouds(const PointCloud& source, const PointCloud& target,
                                       const PipelineParams& p) {
  StepTimes times;
  GRASPRT_ASSIGN_OR_RETURN(PreparedCloud s, prepare_cloud(source, "source", p, &times));
  GRASPRT_ASSIGN_OR_RETURN(PreparedCloud t, prepare_cloud(target, "target", p, &times));
  return register_prepared(s, t, p, times);
}

}  // namespace grasprt::registration

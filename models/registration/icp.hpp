// Local refinement: ICP (Open3D's RegistrationICP semantics).
//
// Starting from `init`, each iteration matches every transformed source point
// to its nearest target point closer than max_correspondence_distance, solves
// for an increment D and sets T <- D T. Point-to-plane (default, needs target
// normals) minimises sum ((D s - t) . n_t)^2 linearised:
// J = [s x n_t, n_t], J^T J x = -J^T r solved by LDLT, x = (alpha, beta,
// gamma, tx, ty, tz) -> [Rz Ry Rx | t]. Point-to-point uses Kabsch on the
// matched pairs. It stops when both |d fitness| < relative_fitness and
// |d rmse| < relative_rmse (then `converged` is true) or after max_iteration.
// Sums are combined over fixed blocks in order: identical results for any
// thread count.
#pragma once

#include "models/registration/registration_result.hpp"

namespace grasprt::registration {

enum class IcpMethod { kPointToPlane, kPointToPoint };

struct IcpParams {
  double max_correspondence_distance = 0.002;  // metres (tutorial: 0.4 x voxel)
  IcpMethod method = IcpMethod::kPointToPlane;
  double relative_fitness = 1e-6;
  double relative_rmse = 1e-6;
  int max_iteration = 30;
};

// Errors: kInvalidArgument (empty clouds, point-to-plane without target
// normals, bad parameters, tree not built on target); kNoConvergence when
// fewer than 3 (point-to-point) or 6 (point-to-plane) correspondences remain
// or the linear system is singular.
Result<RegistrationResult> icp_registration(const PointCloud& source, const PointCloud& target,
                                            const KdTree3& target_tree, const Eigen::Matrix4d& init,
                                            const IcpParams& params);

}  // namespace grasprt::registration

// GCC 12 at -O1 with AVX-512 reports a false -Wmaybe-uninitialized inside
// Eigen's LDLT (an intrinsic's deliberately undefined operand).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include "models/registration/icp.hpp"

#include <Eigen/Cholesky>
#include <cmath>
#include <string>

#include "engine/threads.hpp"
#include "models/registration/rigid_transform.hpp"

namespace grasprt::registration {
namespace {

constexpr int64_t kBlock = 256;
// Blocks per thread below which a loop stays on one thread (< ~8k points):
// a smaller ICP step takes well under a millisecond, less than what a
// parallel region costs when other processes share the cores (threads
// spinning at the barrier for a descheduled peer).
constexpr int64_t kMinBlocks = 16;

struct Matches {
  std::vector<int> target;  // per source point; -1 = no match
  RegistrationResult eval;
};

// Nearest-target matching of the (already transformed) source points.
void match(const std::vector<Eigen::Vector3d>& src, const KdTree3& tree, double max_dist,
           Matches* m) {
  const int64_t n = static_cast<int64_t>(src.size());
  const int64_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<int64_t> cnt(static_cast<size_t>(blocks));
  std::vector<double> err(static_cast<size_t>(blocks));
  m->target.resize(static_cast<size_t>(n));
  const double max_d2 = max_dist * max_dist;
  parallel_for(
      blocks,
      [&](int64_t b, int64_t e) {
        for (int64_t blk = b; blk < e; ++blk) {
          int64_t c = 0;
          double s = 0;
          for (int64_t i = blk * kBlock; i < std::min(n, (blk + 1) * kBlock); ++i) {
            double d2;
            const int j = tree.nearest(src[static_cast<size_t>(i)].data(), max_d2, &d2);
            m->target[static_cast<size_t>(i)] = j;
            if (j >= 0) {
              ++c;
              s += d2;
            }
          }
          cnt[static_cast<size_t>(blk)] = c;
          err[static_cast<size_t>(blk)] = s;
        }
      },
      kMinBlocks);
  int64_t c = 0;
  double s = 0;
  for (int64_t blk = 0; blk < blocks; ++blk) {
    c += cnt[static_cast<size_t>(blk)];
    s += err[static_cast<size_t>(blk)];
  }
  m->eval.num_inliers = c;
  m->eval.fitness = n > 0 ? static_cast<double>(c) / static_cast<double>(n) : 0.0;
  m->eval.inlier_rmse = c > 0 ? std::sqrt(s / static_cast<double>(c)) : 0.0;
}

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

bool point_to_plane_step(const std::vector<Eigen::Vector3d>& src, const PointCloud& target,
                         const Matches& m, Eigen::Matrix4d* D) {
  const int64_t n = static_cast<int64_t>(src.size());
  const int64_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<Mat6> jtj(static_cast<size_t>(blocks));
  std::vector<Vec6> jtr(static_cast<size_t>(blocks));
  parallel_for(
      blocks,
      [&](int64_t b, int64_t e) {
        for (int64_t blk = b; blk < e; ++blk) {
          Mat6 A = Mat6::Zero();
          Vec6 g = Vec6::Zero();
          for (int64_t i = blk * kBlock; i < std::min(n, (blk + 1) * kBlock); ++i) {
            const int j = m.target[static_cast<size_t>(i)];
            if (j < 0) continue;
            const Eigen::Vector3d& s = src[static_cast<size_t>(i)];
            const Eigen::Vector3d& t = target.points[static_cast<size_t>(j)];
            const Eigen::Vector3d& nt = target.normals[static_cast<size_t>(j)];
            Vec6 J;
            J.head<3>() = s.cross(nt);
            J.tail<3>() = nt;
            const double r = (s - t).dot(nt);
            A.selfadjointView<Eigen::Upper>().rankUpdate(J);
            g += J * r;
          }
          jtj[static_cast<size_t>(blk)] = A;
          jtr[static_cast<size_t>(blk)] = g;
        }
      },
      kMinBlocks);
  Mat6 A = Mat6::Zero();
  Vec6 g = Vec6::Zero();
  for (int64_t blk = 0; blk < blocks; ++blk) {
    A += jtj[static_cast<size_t>(blk)];
    g += jtr[static_cast<size_t>(blk)];
  }
  const Mat6 As = A.selfadjointView<Eigen::Upper>();
  Eigen::LDLT<Mat6> ldlt(As);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
  const Vec6 x = ldlt.solve(-g);
  if (!x.allFinite()) return false;
  *D = vector6_to_transform(x);
  return true;
}

bool point_to_point_step(const std::vector<Eigen::Vector3d>& src, const PointCloud& target,
                         const Matches& m, Eigen::Matrix4d* D) {
  std::vector<Eigen::Vector3d> s, t;
  s.reserve(static_cast<size_t>(m.eval.num_inliers));
  t.reserve(static_cast<size_t>(m.eval.num_inliers));
  for (size_t i = 0; i < src.size(); ++i) {
    if (m.target[i] < 0) continue;
    s.push_back(src[i]);
    t.push_back(target.points[static_cast<size_t>(m.target[i])]);
  }
  return kabsch(s.data(), t.data(), static_cast<int>(s.size()), D);
}

}  // namespace

Result<RegistrationResult> icp_registration(const PointCloud& source, const PointCloud& target,
                                            const KdTree3& target_tree, const Eigen::Matrix4d& init,
                                            const IcpParams& p) {
  if (source.empty() || target.empty()) {
    return make_error(ErrorCode::kInvalidArgument, std::string("icp_registration: the ") +
                                                       (source.empty() ? "source" : "target") +
                                                       " cloud is empty");
  }
  if (target_tree.size() != static_cast<int>(target.size())) {
    return make_error(ErrorCode::kInvalidArgument,
                      "icp_registration: the kd-tree was not built on the target cloud");
  }
  if (p.method == IcpMethod::kPointToPlane && !target.has_normals()) {
    return make_error(ErrorCode::kInvalidArgument,
                      "icp_registration: point-to-plane ICP needs target normals");
  }
  if (!(p.max_correspondence_distance > 0) || p.max_iteration < 0 || !init.allFinite()) {
    return make_error(ErrorCode::kInvalidArgument,
                      "icp_registration: need max_correspondence_distance > 0, max_iteration >= 0 "
                      "and a finite init");
  }
  const int min_matches = p.method == IcpMethod::kPointToPlane ? 6 : 3;
  Eigen::Matrix4d T = init;
  std::vector<Eigen::Vector3d> src(source.points.size());
  {
    const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
    const Eigen::Vector3d t = T.topRightCorner<3, 1>();
    for (size_t i = 0; i < src.size(); ++i) src[i] = R * source.points[i] + t;
  }
  Matches m;
  match(src, target_tree, p.max_correspondence_distance, &m);
  bool converged = false;
  int iter = 0;
  for (; iter < p.max_iteration; ++iter) {
    if (m.eval.num_inliers < min_matches) {
      return make_error(ErrorCode::kNoConvergence,
                        "ICP: only " + std::to_string(m.eval.num_inliers) +
                            " correspondences within " +
                            std::to_string(p.max_correspondence_distance) + " m at iteration " +
                            std::to_string(iter) + ", need " + std::to_string(min_matches));
    }
    Eigen::Matrix4d D;
    const bool ok = p.method == IcpMethod::kPointToPlane ? point_to_plane_step(src, target, m, &D)
                                                         : point_to_point_step(src, target, m, &D);
    if (!ok) {
      return make_error(ErrorCode::kNoConvergence,
                        "ICP: the linear system is singular at iteration " + std::to_string(iter) +
                            " (" + std::to_string(m.eval.num_inliers) + " correspondences)");
    }
    T = D * T;
    const Eigen::Matrix3d R = D.topLeftCorner<3, 3>();
    const Eigen::Vector3d t = D.topRightCorner<3, 1>();
    parallel_for(
        static_cast<int64_t>(src.size()),
        [&](int64_t b, int64_t e) {
          for (int64_t i = b; i < e; ++i)
            src[static_cast<size_t>(i)] = R * src[static_cast<size_t>(i)] + t;
        },
        kMinBlocks * kBlock);
    const RegistrationResult prev = m.eval;
    match(src, target_tree, p.max_correspondence_distance, &m);
    if (std::fabs(prev.fitness - m.eval.fitness) < p.relative_fitness &&
        std::fabs(prev.inlier_rmse - m.eval.inlier_rmse) < p.relative_rmse) {
      converged = true;
      ++iter;
      break;
    }
  }
  RegistrationResult r = m.eval;
  r.transform = T;
  r.iterations = iter;
  r.converged = converged;
  return r;
}

}  // namespace grasprt::registration

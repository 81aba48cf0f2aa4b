#include "models/registration/registration_result.hpp"

#include <cmath>

#include "engine/threads.hpp"

namespace grasprt::registration {

RegistrationResult evaluate_registration(const PointCloud& source, const KdTree3& target_tree,
                                         double max_correspondence_distance,
                                         const Eigen::Matrix4d& T) {
  constexpr int64_t kBlock = 256;
  const int64_t n = static_cast<int64_t>(source.size());
  const int64_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<int64_t> cnt(static_cast<size_t>(blocks), 0);
  std::vector<double> err(static_cast<size_t>(blocks), 0.0);
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = T.topRightCorner<3, 1>();
  const double max_d2 = max_correspondence_distance * max_correspondence_distance;
  parallel_for(blocks, [&](int64_t b, int64_t e) {
    for (int64_t blk = b; blk < e; ++blk) {
      int64_t c = 0;
      double s = 0;
      for (int64_t i = blk * kBlock; i < std::min(n, (blk + 1) * kBlock); ++i) {
        const Eigen::Vector3d p = R * source.points[static_cast<size_t>(i)] + t;
        double d2;
        if (target_tree.nearest(p.data(), max_d2, &d2) >= 0) {
          ++c;
          s += d2;
        }
      }
      cnt[static_cast<size_t>(blk)] = c;
      err[static_cast<size_t>(blk)] = s;
    }
  });
  RegistrationResult r;
  r.transform = T;
  double s = 0;
  for (int64_t blk = 0; blk < blocks; ++blk) {
    r.num_inliers += cnt[static_cast<size_t>(blk)];
    s += err[static_cast<size_t>(blk)];
  }
  if (n > 0) r.fitness = static_cast<double>(r.num_inliers) / static_cast<double>(n);
  r.inlier_rmse = r.num_inliers > 0 ? std::sqrt(s / static_cast<double>(r.num_inliers)) : 0.0;
  return r;
}

}  // namespace grasprt::registration

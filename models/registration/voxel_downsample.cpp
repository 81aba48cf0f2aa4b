#include "models/registration/voxel_downsample.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

namespace grasprt::registration {

Result<PointCloud> voxel_downsample(const PointCloud& cloud, double voxel_size) {
  if (cloud.empty())
    return make_error(ErrorCode::kInvalidArgument, "voxel_downsample: the point cloud is empty");
  if (!(voxel_size > 0) || !std::isfinite(voxel_size)) {
    return make_error(
        ErrorCode::kInvalidArgument,
        "voxel_downsample: voxel_size must be > 0, got " + std::to_string(voxel_size));
  }
  Eigen::Vector3d lo, hi;
  bounding_box(cloud.points, &lo, &hi);
  const Eigen::Vector3d origin = lo - Eigen::Vector3d::Constant(voxel_size * 0.5);
  const double extent = (hi - lo).maxCoeff() + voxel_size;
  if (!std::isfinite(extent) ||
      extent / voxel_size > static_cast<double>(std::numeric_limits<int>::max())) {
    return make_error(ErrorCode::kInvalidArgument,
                      "voxel_downsample: voxel_size " + std::to_string(voxel_size) +
                          " is too small for a cloud of extent " + std::to_string(extent));
  }
  const size_t n = cloud.size();
  std::vector<std::array<int, 3>> key(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d r = (cloud.points[i] - origin) / voxel_size;
    key[i] = {static_cast<int>(std::floor(r.x())), static_cast<int>(std::floor(r.y())),
              static_cast<int>(std::floor(r.z()))};
  }
  std::vector<uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(),
                   [&](uint32_t a, uint32_t b) { return key[a] < key[b]; });
  const bool normals = cloud.has_normals();
  PointCloud out;
  for (size_t s = 0; s < n;) {
    size_t e = s;
    Eigen::Vector3d p = Eigen::Vector3d::Zero(), nn = Eigen::Vector3d::Zero();
    while (e < n && key[order[e]] == key[order[s]]) {
      p += cloud.points[order[e]];
      if (normals) nn += cloud.normals[order[e]];
      ++e;
    }
    out.points.push_back(p / static_cast<double>(e - s));
    if (normals) {
      const double len = nn.norm();
      out.normals.push_back(len > 0 ? Eigen::Vector3d(nn / len) : Eigen::Vector3d(0, 0, 1));
    }
    s = e;
  }
  return out;
}

}  // namespace grasprt::registration

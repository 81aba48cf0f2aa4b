// Shared helpers for the registration tests: seeded poses and clouds, and
// npy exchange with the Open3D oracle.
#pragma once

#include <Eigen/Geometry>
#include <string>

#include "engine/npy.hpp"
#include "engine/rng.hpp"
#include "models/registration/gripper_model.hpp"
#include "models/registration/point_cloud.hpp"
#include "models/registration/surface_sampling.hpp"

namespace grasprt::registration::testing {

// Uniform random rotation (unit quaternion from 4 normals) and a translation
// with components in [-t_max, t_max].
inline Eigen::Matrix4d random_pose(Philox& rng, double t_max) {
  Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
  q.normalize();
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = q.toRotationMatrix();
  for (int i = 0; i < 3; ++i) T(i, 3) = (2 * rng.uniform_f64() - 1) * t_max;
  return T;
}

inline PointCloud gripper_cloud(int64_t n, uint64_t seed, const GripperDimensions& d = {}) {
  return sample_surface(make_gripper_mesh(d).value(), n, seed).value();
}

// N x 3 (or N x 6 with normals) float64 npy.
inline void save_cloud_npy(const std::string& path, const PointCloud& pc, bool with_normals) {
  const int cols = with_normals ? 6 : 3;
  std::vector<double> buf(pc.size() * static_cast<size_t>(cols));
  for (size_t i = 0; i < pc.size(); ++i) {
    for (int k = 0; k < 3; ++k) buf[i * cols + k] = pc.points[i](k);
    if (with_normals)
      for (int k = 0; k < 3; ++k) buf[i * cols + 3 + k] = pc.normals[i](k);
  }
  const Tensor t =
      Tensor::borrow(buf.data(), Shape({static_cast<int64_t>(pc.size()), cols}), DType::kF64);
  if (!write_npy(path, t).is_ok()) throw std::runtime_error("cannot write " + path);
}

inline void save_matrix_npy(const std::string& path, const Eigen::Matrix4d& T) {
  double buf[16];
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) buf[r * 4 + c] = T(r, c);
  const Tensor t = Tensor::borrow(buf, Shape({4, 4}), DType::kF64);
  if (!write_npy(path, t).is_ok()) throw std::runtime_error("cannot write " + path);
}

}  // namespace grasprt::registration::testing

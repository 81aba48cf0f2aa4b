#include "models/registration/rigid_transform.hpp"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

namespace grasprt::registration {

bool kabsch(const Eigen::Vector3d* src, const Eigen::Vector3d* dst, int n, Eigen::Matrix4d* T) {
  T->setIdentity();
  if (n < 3) return false;
  Eigen::Vector3d cs = Eigen::Vector3d::Zero(), cd = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    cs += src[i];
    cd += dst[i];
  }
  cs /= n;
  cd /= n;
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) H += (dst[i] - cd) * (src[i] - cs).transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  if (!(sv(0) > 0) || sv(1) <= 1e-12 * sv(0)) return false;  // collinear or coincident
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) S(2, 2) = -1;
  const Eigen::Matrix3d R = svd.matrixU() * S * svd.matrixV().transpose();
  T->topLeftCorner<3, 3>() = R;
  T->topRightCorner<3, 1>() = cd - R * cs;
  return true;
}

Eigen::Matrix4d vector6_to_transform(const Eigen::Matrix<double, 6, 1>& x) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(x(2), Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(x(1), Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(x(0), Eigen::Vector3d::UnitX()))
                                .matrix();
  T.topRightCorner<3, 1>() = x.tail<3>();
  return T;
}

double rotation_angle(const Eigen::Matrix3d& R) {
  const double c = std::clamp((R.trace() - 1.0) * 0.5, -1.0, 1.0);
  return std::acos(c);
}

}  // namespace grasprt::registration

// Small rigid-transform helpers shared by RANSAC and ICP (4x4 homogeneous,
// column vectors, metres / radians).
#pragma once

#include <Eigen/Core>
#include <vector>

namespace grasprt::registration {

// Least-squares rigid transform (no scaling) taking src[i] onto dst[i]
// (Umeyama / Kabsch with the reflection fix). Requires n >= 3 non-collinear
// pairs; returns false (and identity) when the problem is degenerate.
bool kabsch(const Eigen::Vector3d* src, const Eigen::Vector3d* dst, int n, Eigen::Matrix4d* T);

// (alpha, beta, gamma, tx, ty, tz) -> [Rz(gamma) Ry(beta) Rx(alpha) | t]
// (Open3D's TransformVector6dToMatrix4d).
Eigen::Matrix4d vector6_to_transform(const Eigen::Matrix<double, 6, 1>& x);

// Rotation angle of R in radians, in [0, pi].
double rotation_angle(const Eigen::Matrix3d& R);

}  // namespace grasprt::registration

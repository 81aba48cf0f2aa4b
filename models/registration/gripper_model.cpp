#include "models/registration/gripper_model.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <numbers>
#include <string>

namespace grasprt::registration {
namespace {

// Closed box [lo, hi] with outward counter-clockwise faces.
void add_box(TriangleMesh* m, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  const int b = static_cast<int>(m->vertices.size());
  for (int i = 0; i < 8; ++i) {
    m->vertices.emplace_back((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(),
                             (i & 4) ? hi.z() : lo.z());
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    m->triangles.emplace_back(b + q[0], b + q[1], b + q[2]);
    m->triangles.emplace_back(b + q[0], b + q[2], b + q[3]);
  }
}

// Closed cylinder about z, z in [z0, z1].
void add_cylinder(TriangleMesh* m, double radius, double z0, double z1, int segments) {
  const int b = static_cast<int>(m->vertices.size());
  m->vertices.emplace_back(0, 0, z0);
  m->vertices.emplace_back(0, 0, z1);
  for (int i = 0; i < segments; ++i) {
    const double a = 2 * std::numbers::pi * i / segments;
    m->vertices.emplace_back(radius * std::cos(a), radius * std::sin(a), z0);
    m->vertices.emplace_back(radius * std::cos(a), radius * std::sin(a), z1);
  }
  for (int i = 0; i < segments; ++i) {
    const int j = (i + 1) % segments;
    const int l0 = b + 2 + 2 * i, u0 = l0 + 1, l1 = b + 2 + 2 * j, u1 = l1 + 1;
    m->triangles.emplace_back(b, l1, l0);      // bottom cap (faces -z)
    m->triangles.emplace_back(b + 1, u0, u1);  // top cap (faces +z)
    m->triangles.emplace_back(l0, l1, u1);
    m->triangles.emplace_back(l0, u1, u0);
  }
}

}  // namespace

Result<TriangleMesh> make_gripper_mesh(const GripperDimensions& d) {
  const struct {
    const char* name;
    double v;
  } positive[] = {{"palm_width", d.palm_width},       {"palm_depth", d.palm_depth},
                  {"palm_height", d.palm_height},     {"flange_radius", d.flange_radius},
                  {"flange_height", d.flange_height}, {"finger_length", d.finger_length},
                  {"finger_width", d.finger_width},   {"finger_thickness", d.finger_thickness}};
  for (const auto& p : positive) {
    if (!(p.v > 0) || !std::isfinite(p.v)) {
      return make_error(
          ErrorCode::kInvalidArgument,
          std::string("gripper dimension ") + p.name + " must be > 0, got " + std::to_string(p.v));
    }
  }
  if (!(d.opening >= 0) || d.opening + 2 * d.finger_thickness > d.palm_width ||
      d.finger_width > d.palm_depth || 2 * d.flange_radius > std::min(d.palm_width, d.palm_depth)) {
    return make_error(
        ErrorCode::kInvalidArgument,
        "gripper dimensions are inconsistent: need 0 <= opening, opening + 2 finger_thickness <= "
        "palm_width, finger_width <= palm_depth and 2 flange_radius <= palm size");
  }
  TriangleMesh m;
  add_cylinder(&m, d.flange_radius, 0.0, d.flange_height, 48);
  const double z0 = d.flange_height, z1 = z0 + d.palm_height, z2 = z1 + d.finger_length;
  add_box(&m, {-d.palm_width / 2, -d.palm_depth / 2, z0}, {d.palm_width / 2, d.palm_depth / 2, z1});
  const double xi = d.opening / 2, xo = xi + d.finger_thickness;
  add_box(&m, {-xo, -d.finger_width / 2, z1}, {-xi, d.finger_width / 2, z2});
  add_box(&m, {xi, -d.finger_width / 2, z1}, {xo, d.finger_width / 2, z2});
  return m;
}

Result<FingerTips> finger_tips(const std::vector<Eigen::Vector3d>& pts,
                               const Eigen::Vector3d& approach_in, double tip_depth) {
  if (pts.size() < 2)
    return make_error(ErrorCode::kInvalidArgument,
                      "finger_tips: the gripper model has fewer than 2 points");
  if (!(approach_in.norm() > 0) || !(tip_depth > 0)) {
    return make_error(ErrorCode::kInvalidArgument,
                      "finger_tips: need a nonzero approach direction and tip_depth > 0");
  }
  const Eigen::Vector3d a = approach_in.normalized();
  FingerTips ft;
  ft.centroid = centroid(pts);
  double zmax = -INFINITY;
  for (const auto& p : pts) zmax = std::max(zmax, a.dot(p));
  std::vector<Eigen::Vector3d> tip;
  for (const auto& p : pts)
    if (a.dot(p) >= zmax - tip_depth) tip.push_back(p);
  // Principal axis of the tip points (within the plane orthogonal to `a`).
  const Eigen::Vector3d c = centroid(tip);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : tip) {
    const Eigen::Vector3d q = (p - c) - a * a.dot(p - c);
    cov += q * q.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  const Eigen::Vector3d axis = es.eigenvectors().col(2);
  // 2-means in 1-D along the axis, started at the split through the mean.
  double split = axis.dot(c);
  Eigen::Vector3d m1, m2;
  for (int iter = 0; iter < 20; ++iter) {
    m1.setZero();
    m2.setZero();
    int n1 = 0, n2 = 0;
    for (const auto& p : tip) {
      if (axis.dot(p) < split) {
        m1 += p;
        ++n1;
      } else {
        m2 += p;
        ++n2;
      }
    }
    if (n1 == 0 || n2 == 0) {
      return make_error(
          ErrorCode::kInvalidArgument,
          "finger_tips: the " + std::to_string(tip.size()) + " tip points do not form two fingers");
    }
    m1 /= n1;
    m2 /= n2;
    const double next = 0.5 * (axis.dot(m1) + axis.dot(m2));
    if (next == split) break;
    split = next;
  }
  ft.p1 = m1;
  ft.p2 = m2;
  return ft;
}

}  // namespace grasprt::registration

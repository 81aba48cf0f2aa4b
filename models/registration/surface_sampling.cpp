#include "models/registration/surface_sampling.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "engine/rng.hpp"

namespace grasprt::registration {

Result<PointCloud> sample_surface(const TriangleMesh& mesh, int64_t count, uint64_t seed) {
  if (count < 1)
    return make_error(ErrorCode::kInvalidArgument,
                      "sample_surface: count must be >= 1, got " + std::to_string(count));
  GRASPRT_RETURN_IF_ERROR(validate_mesh(mesh, "surface to sample"));
  const size_t nt = mesh.triangles.size();
  std::vector<double> cdf(nt);
  std::vector<Eigen::Vector3d> face_normal(nt);
  double total = 0;
  for (size_t t = 0; t < nt; ++t) {
    const Eigen::Vector3i& f = mesh.triangles[t];
    const Eigen::Vector3d c = (mesh.vertices[f(1)] - mesh.vertices[f(0)])
                                  .cross(mesh.vertices[f(2)] - mesh.vertices[f(0)]);
    const double a = 0.5 * c.norm();
    face_normal[t] = a > 0 ? Eigen::Vector3d(c.normalized()) : Eigen::Vector3d(0, 0, 1);
    total += a;
    cdf[t] = total;
  }
  PointCloud out;
  out.points.resize(static_cast<size_t>(count));
  out.normals.resize(static_cast<size_t>(count));
  Philox rng(seed);
  for (int64_t i = 0; i < count; ++i) {
    const double r = rng.uniform_f64() * total;
    size_t t = static_cast<size_t>(std::upper_bound(cdf.begin(), cdf.end(), r) - cdf.begin());
    if (t >= nt) t = nt - 1;
    const double r1 = rng.uniform_f64(), r2 = rng.uniform_f64();
    const double a = std::sqrt(r1);
    const Eigen::Vector3i& f = mesh.triangles[t];
    out.points[static_cast<size_t>(i)] = (1 - a) * mesh.vertices[f(0)] +
                                         a * (1 - r2) * mesh.vertices[f(1)] +
                                         a * r2 * mesh.vertices[f(2)];
    out.normals[static_cast<size_t>(i)] = face_normal[t];
  }
  return out;
}

}  // namespace grasprt::registration

// Area-weighted uniform sampling of a triangle mesh's surface (Open3D's
// SamplePointsUniformly): a triangle is picked with probability proportional
// to its area, then a point uniformly inside it (sqrt-barycentric), with the
// triangle's unit normal (counter-clockwise winding = outward).
// Seeded Philox stream: the same mesh, count and seed give the same samples
// on every platform.
#pragma once

#include <cstdint>

#include "models/registration/point_cloud.hpp"

namespace grasprt::registration {

// Errors: kInvalidArgument for count < 1 or a mesh validate_mesh rejects.
Result<PointCloud> sample_surface(const TriangleMesh& mesh, int64_t count, uint64_t seed);

}  // namespace grasprt::registration

// Voxel-grid down-sampling with Open3D's VoxelDownSample semantics: the grid
// starts at (min bound - voxel/2), each occupied voxel becomes the average of
// its points (and the normalised average of their normals, if any).
// Output order: voxels sorted by (ix, iy, iz), so the result is
// deterministic (Open3D's order follows a hash map).
#pragma once

#include "models/registration/point_cloud.hpp"

namespace grasprt::registration {

// Errors: kInvalidArgument for an empty cloud, voxel_size <= 0, or a voxel
// so small that indices would overflow 32 bits (Open3D's limit too).
Result<PointCloud> voxel_downsample(const PointCloud& cloud, double voxel_size);

}  // namespace grasprt::registration

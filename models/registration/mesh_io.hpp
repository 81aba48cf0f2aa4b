// Reading and writing meshes and point clouds (units as stored: metres).
//
// Meshes: any format assimp reads (OBJ, STL, PLY, glTF/GLB, ...), all meshes
// of the scene merged with node transforms applied and polygons
// triangulated. Point clouds: ASCII .xyz ("x y z" or "x y z nx ny nz" per
// line, '#' comments) read here, and vertex-only PLY (or any mesh file,
// whose vertices are then the points) read through assimp.
// Writers go through write_file_atomically: an existing file is replaced
// whole or not at all.
#pragma once

#include <cstdint>
#include <string>

#include "models/registration/point_cloud.hpp"

namespace grasprt::registration {

// Errors: kNotFound (no such file), kCorruptFile (assimp cannot parse it,
// naming the file and assimp's reason), kInvalidArgument (no triangles).
Result<TriangleMesh> load_mesh(const std::string& path);

// Errors as load_mesh; a malformed .xyz line is kCorruptFile naming the line.
Result<PointCloud> load_point_cloud(const std::string& path);

// A cloud for registration from any supported file: a mesh with triangles
// is sampled (`sample_count` points, seeded), anything else gives its points.
Result<PointCloud> load_geometry(const std::string& path, int64_t sample_count, uint64_t seed);

// ASCII PLY / OBJ writers (the format follows the extension for write_mesh:
// .ply or .obj).
Status write_mesh(const std::string& path, const TriangleMesh& mesh);
// ASCII PLY ("x y z [nx ny nz]") or .xyz by extension.
Status write_point_cloud(const std::string& path, const PointCloud& cloud);

}  // namespace grasprt::registration

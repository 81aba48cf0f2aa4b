#include "models/registration/mesh_io.hpp"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <sys/stat.h>
#include <algorithm>
#include <assimp/Importer.hpp>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "engine/file_util.hpp"
#include "models/registration/surface_sampling.hpp"

namespace grasprt::registration {
namespace {

std::string lower_extension(const std::string& path) {
  const size_t dot = path.find_last_of('.');
  const size_t slash = path.find_last_of('/');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string e = path.substr(dot + 1);
  std::transform(e.begin(), e.end(), e.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}

Status check_readable(const std::string& path) {
  struct stat st {};
  if (stat(path.c_str(), &st) != 0)
    return make_error(ErrorCode::kNotFound, "file '" + path + "' does not exist");
  if (!S_ISREG(st.st_mode))
    return make_error(ErrorCode::kIo, "'" + path + "' is not a regular file");
  return Status::ok();
}

// Vertices (with node transforms) and triangles of every mesh in the scene.
void collect(const aiScene* scene, const aiNode* node, const aiMatrix4x4& parent,
             TriangleMesh* mesh, std::vector<Eigen::Vector3d>* normals, bool* have_normals) {
  const aiMatrix4x4 m = parent * node->mTransformation;
  aiMatrix3x3 nm(m);
  nm.Inverse().Transpose();
  for (unsigned k = 0; k < node->mNumMeshes; ++k) {
    const aiMesh* am = scene->mMeshes[node->mMeshes[k]];
    const int base = static_cast<int>(mesh->vertices.size());
    for (unsigned v = 0; v < am->mNumVertices; ++v) {
      const aiVector3D p = m * am->mVertices[v];
      mesh->vertices.emplace_back(p.x, p.y, p.z);
      if (am->mNormals) {
        aiVector3D n = nm * am->mNormals[v];
        n.Normalize();
        normals->emplace_back(n.x, n.y, n.z);
      } else {
        normals->emplace_back(0, 0, 0);
        *have_normals = false;
      }
    }
    for (unsigned f = 0; f < am->mNumFaces; ++f) {
      const aiFace& face = am->mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines after triangulation
      mesh->triangles.emplace_back(base + static_cast<int>(face.mIndices[0]),
                                   base + static_cast<int>(face.mIndices[1]),
                                   base + static_cast<int>(face.mIndices[2]));
    }
  }
  for (unsigned c = 0; c < node->mNumChildren; ++c)
    collect(scene, node->mChildren[c], m, mesh, normals, have_normals);
}

Status read_with_assimp(const std::string& path, TriangleMesh* mesh,
                        std::vector<Eigen::Vector3d>* normals, bool* have_normals) {
  GRASPRT_RETURN_IF_ERROR(check_readable(path));
  Assimp::Importer importer;
  const aiScene* scene =
      importer.ReadFile(path, aiProcess_Triangulate | aiProcess_JoinIdenticalVertices);
  if (!scene || !scene->mRootNode) {
    return make_error(ErrorCode::kCorruptFile,
                      "cannot parse '" + path + "': " + importer.GetErrorString());
  }
  *have_normals = true;
  collect(scene, scene->mRootNode, aiMatrix4x4(), mesh, normals, have_normals);
  if (mesh->vertices.empty())
    return make_error(ErrorCode::kCorruptFile, "'" + path + "' contains no vertices");
  return Status::ok();
}

Result<PointCloud> read_xyz(const std::string& path) {
  GRASPRT_RETURN_IF_ERROR(check_readable(path));
  std::ifstream in(path);
  if (!in) return make_error(ErrorCode::kIo, "cannot open '" + path + "'");
  PointCloud pc;
  std::string line;
  int64_t lineno = 0;
  int columns = -1;
  while (std::getline(in, line)) {
    ++lineno;
    const size_t hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream ss(line);
    std::vector<double> v;
    double x;
    while (ss >> x) v.push_back(x);
    if (!ss.eof()) {
      return make_error(ErrorCode::kCorruptFile,
                        "'" + path + "' line " + std::to_string(lineno) + ": not a number");
    }
    if (v.empty()) continue;
    if ((v.size() != 3 && v.size() != 6) ||
        (columns >= 0 && static_cast<int>(v.size()) != columns)) {
      return make_error(ErrorCode::kCorruptFile,
                        "'" + path + "' line " + std::to_string(lineno) + ": expected " +
                            (columns < 0 ? std::string("3 or 6") : std::to_string(columns)) +
                            " numbers, found " + std::to_string(v.size()));
    }
    columns = static_cast<int>(v.size());
    pc.points.emplace_back(v[0], v[1], v[2]);
    if (columns == 6) pc.normals.emplace_back(v[3], v[4], v[5]);
  }
  if (pc.points.empty())
    return make_error(ErrorCode::kCorruptFile, "'" + path + "' contains no points");
  return pc;
}

Status write_text(const std::string& path, const std::string& text) {
  return write_file_atomically(path, text.data(), text.size());
}

void append(std::string* s, const char* fmt, double a, double b, double c) {
  char buf[96];
  const int n = std::snprintf(buf, sizeof(buf), fmt, a, b, c);
  if (n > 0) s->append(buf, static_cast<size_t>(std::min<int>(n, sizeof(buf) - 1)));
}

}  // namespace

Result<TriangleMesh> load_mesh(const std::string& path) {
  TriangleMesh mesh;
  std::vector<Eigen::Vector3d> normals;
  bool have_normals = false;
  GRASPRT_RETURN_IF_ERROR(read_with_assimp(path, &mesh, &normals, &have_normals));
  if (mesh.triangles.empty()) {
    return make_error(ErrorCode::kInvalidArgument,
                      "'" + path + "' has " + std::to_string(mesh.vertices.size()) +
                          " vertices but no triangles (a point cloud, not a mesh)");
  }
  return mesh;
}

Result<PointCloud> load_point_cloud(const std::string& path) {
  if (lower_extension(path) == "xyz") return read_xyz(path);
  TriangleMesh mesh;
  PointCloud pc;
  bool have_normals = false;
  GRASPRT_RETURN_IF_ERROR(read_with_assimp(path, &mesh, &pc.normals, &have_normals));
  pc.points = std::move(mesh.vertices);
  if (!have_normals) pc.normals.clear();
  return pc;
}

Result<PointCloud> load_geometry(const std::string& path, int64_t sample_count, uint64_t seed) {
  if (lower_extension(path) == "xyz") return read_xyz(path);
  TriangleMesh mesh;
  std::vector<Eigen::Vector3d> normals;
  bool have_normals = false;
  GRASPRT_RETURN_IF_ERROR(read_with_assimp(path, &mesh, &normals, &have_normals));
  if (!mesh.triangles.empty()) {
    Result<PointCloud> r = sample_surface(mesh, sample_count, seed);
    if (!r.is_ok()) {
      Status s = r.status();
      return s.with_context("'" + path + "'");
    }
    return r;
  }
  PointCloud pc;
  pc.points = std::move(mesh.vertices);
  if (have_normals) pc.normals = std::move(normals);
  return pc;
}

Status write_mesh(const std::string& path, const TriangleMesh& mesh) {
  GRASPRT_RETURN_IF_ERROR(validate_mesh(mesh, path));
  const std::string ext = lower_extension(path);
  std::string s;
  if (ext == "ply") {
    s += "ply\nformat ascii 1.0\ncomment grasprt parametric gripper, metres\nelement vertex " +
         std::to_string(mesh.vertices.size()) +
         "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
         std::to_string(mesh.triangles.size()) +
         "\nproperty list uchar int vertex_indices\nend_header\n";
    for (const auto& v : mesh.vertices) append(&s, "%.9g %.9g %.9g\n", v.x(), v.y(), v.z());
    for (const auto& f : mesh.triangles)
      s += "3 " + std::to_string(f(0)) + " " + std::to_string(f(1)) + " " + std::to_string(f(2)) +
           "\n";
  } else if (ext == "obj") {
    s += "# grasprt mesh, metres\n";
    for (const auto& v : mesh.vertices) append(&s, "v %.9g %.9g %.9g\n", v.x(), v.y(), v.z());
    for (const auto& f : mesh.triangles) {
      s += "f " + std::to_string(f(0) + 1) + " " + std::to_string(f(1) + 1) + " " +
           std::to_string(f(2) + 1) + "\n";
    }
  } else {
    return make_error(ErrorCode::kInvalidArgument,
                      "write_mesh: '" + path + "' must end in .ply or .obj");
  }
  return write_text(path, s);
}

Status write_point_cloud(const std::string& path, const PointCloud& cloud) {
  if (cloud.empty())
    return make_error(ErrorCode::kInvalidArgument,
                      "write_point_cloud: the cloud for '" + path + "' is empty");
  const std::string ext = lower_extension(path);
  const bool nrm = cloud.has_normals();
  std::string s;
  if (ext == "ply") {
    s += "ply\nformat ascii 1.0\nelement vertex " + std::to_string(cloud.size()) +
         "\nproperty float x\nproperty float y\nproperty float z\n";
    if (nrm) s += "property float nx\nproperty float ny\nproperty float nz\n";
    s += "end_header\n";
  } else if (ext != "xyz") {
    return make_error(ErrorCode::kInvalidArgument,
                      "write_point_cloud: '" + path + "' must end in .ply or .xyz");
  }
  for (size_t i = 0; i < cloud.size(); ++i) {
    const auto& p = cloud.points[i];
    append(&s, nrm ? "%.9g %.9g %.9g " : "%.9g %.9g %.9g\n", p.x(), p.y(), p.z());
    if (nrm)
      append(&s, "%.9g %.9g %.9g\n", cloud.normals[i].x(), cloud.normals[i].y(),
             cloud.normals[i].z());
  }
  return write_text(path, s);
}

}  // namespace grasprt::registration

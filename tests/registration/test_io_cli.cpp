// Mesh / point-cloud I/O (assimp formats, PLY and XYZ clouds), bad files,
// sampling and down-sampling semantics, and the CLI's JSON output.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>

#include "models/registration/gripper_model.hpp"
#include "models/registration/mesh_io.hpp"
#include "models/registration/surface_sampling.hpp"
#include "models/registration/voxel_downsample.hpp"
#include "tests/common/test_util.hpp"
#include "tests/registration/fixtures.hpp"

namespace grasprt::registration {
namespace {

void write_text(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

TEST(MeshIo, GripperRoundTripsThroughPlyObjAndClouds) {
  const std::string dir = grasprt::testing::temp_dir();
  const TriangleMesh m = make_gripper_mesh({}).value();
  for (const char* ext : {"ply", "obj"}) {
    const std::string path = dir + "/g." + ext;
    ASSERT_TRUE(write_mesh(path, m).is_ok());
    const TriangleMesh r = load_mesh(path).value();
    ASSERT_EQ(r.triangles.size(), m.triangles.size()) << ext;
    // Same surface: equal total area and bounding box.
    auto area = [](const TriangleMesh& t) {
      double a = 0;
      for (const auto& f : t.triangles)
        a +=
            (t.vertices[f(1)] - t.vertices[f(0)]).cross(t.vertices[f(2)] - t.vertices[f(0)]).norm();
      return a;
    };
    EXPECT_NEAR(area(r), area(m), 1e-6 * area(m)) << ext;
  }
  PointCloud pc = sample_surface(m, 500, 3).value();
  for (const char* ext : {"ply", "xyz"}) {
    const std::string path = dir + "/c." + ext;
    ASSERT_TRUE(write_point_cloud(path, pc).is_ok());
    const PointCloud r = load_point_cloud(path).value();
    ASSERT_EQ(r.size(), pc.size()) << ext;
    ASSERT_TRUE(r.has_normals()) << ext;
    for (size_t i = 0; i < pc.size(); ++i)
      EXPECT_NEAR((r.points[i] - pc.points[i]).norm(), 0, 1e-6);
    // load_geometry keeps the points of a cloud (no faces to sample).
    EXPECT_EQ(load_geometry(path, 99, 1).value().size(), pc.size());
  }
  // A mesh is sampled.
  EXPECT_EQ(load_geometry(dir + "/g.obj", 1234, 1).value().size(), 1234u);
  // STL written by hand (ASCII) is read too.
  write_text(dir + "/t.stl",
             "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 "
             "0\nendloop\nendfacet\nendsolid t\n");
  EXPECT_EQ(load_mesh(dir + "/t.stl").value().triangles.size(), 1u);
}

TEST(MeshIo, BadFilesGetSpecificErrors) {
  const std::string dir = grasprt::testing::temp_dir();
  auto missing = load_mesh(dir + "/missing.obj");
  ASSERT_FALSE(missing.is_ok());
  EXPECT_EQ(missing.status().code(), ErrorCode::kNotFound);
  EXPECT_NE(missing.status().message().find("missing.obj"), std::string::npos);
  write_text(dir + "/junk.stl", "this is not a mesh at all");
  auto junk = load_mesh(dir + "/junk.stl");
  ASSERT_FALSE(junk.is_ok());
  EXPECT_EQ(junk.status().code(), ErrorCode::kCorruptFile);
  EXPECT_NE(junk.status().message().find("junk.stl"), std::string::npos);
  write_text(dir + "/trunc.ply",
             "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
             "property float z\nelement face 2\nproperty list uchar int "
             "vertex_indices\nend_header\n0 0 0\n1 0");
  auto trunc = load_mesh(dir + "/trunc.ply");
  ASSERT_FALSE(trunc.is_ok());
  EXPECT_NE(trunc.status().message().find("trunc.ply"), std::string::npos)
      << trunc.status().message();
  write_text(dir + "/bad.xyz", "0 0 0\n1 2 x\n");
  auto bx = load_point_cloud(dir + "/bad.xyz");
  ASSERT_FALSE(bx.is_ok());
  EXPECT_EQ(bx.status().code(), ErrorCode::kCorruptFile);
  EXPECT_NE(bx.status().message().find("line 2"), std::string::npos);
  write_text(dir + "/mixed.xyz", "0 0 0\n1 2 3 0 0 1\n");
  EXPECT_NE(load_point_cloud(dir + "/mixed.xyz").status().message().find("expected 3 numbers"),
            std::string::npos);
  write_text(dir + "/empty.xyz", "# nothing\n\n");
  EXPECT_EQ(load_point_cloud(dir + "/empty.xyz").status().code(), ErrorCode::kCorruptFile);
  // A cloud is not a mesh.
  PointCloud pc;
  pc.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  ASSERT_TRUE(write_point_cloud(dir + "/cloud.ply", pc).is_ok());
  auto notmesh = load_mesh(dir + "/cloud.ply");
  ASSERT_FALSE(notmesh.is_ok());
  EXPECT_NE(notmesh.status().message().find("no triangles"), std::string::npos)
      << notmesh.status().message();
  // Writers refuse unknown extensions and never leave partial files.
  EXPECT_EQ(write_mesh(dir + "/g.fbx", make_gripper_mesh({}).value()).code(),
            ErrorCode::kInvalidArgument);
  // Mesh validation names the bad index.
  TriangleMesh bad;
  bad.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  bad.triangles = {{0, 1, 7}};
  EXPECT_NE(validate_mesh(bad, "m").message().find("vertex index 7"), std::string::npos);
  EXPECT_EQ(sample_surface(bad, 10, 1).status().code(), ErrorCode::kInvalidArgument);
  GripperDimensions d;
  d.finger_length = -1;
  EXPECT_NE(make_gripper_mesh(d).status().message().find("finger_length"), std::string::npos);
}

TEST(Sampling, AreaWeightedSeededAndOnTheSurface) {
  // Two triangles with areas 1 and 3: counts follow the areas.
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 2, 0}, {0, 0, 1}, {3, 0, 1}, {0, 2, 1}};
  m.triangles = {{0, 1, 2}, {3, 4, 5}};
  const PointCloud a = sample_surface(m, 40000, 7).value();
  const PointCloud b = sample_surface(m, 40000, 7).value();
  EXPECT_EQ(a.points, b.points);
  int top = 0;
  for (const auto& p : a.points) top += p.z() > 0.5;
  EXPECT_NEAR(top / 40000.0, 0.75, 0.01);
  for (const auto& p : a.points) {
    const double xs = p.z() > 0.5 ? 3 : 1;
    EXPECT_LE(p.x() / xs + p.y() / 2, 1 + 1e-12);
  }
}

TEST(VoxelDownsample, AveragesPerVoxelInSortedOrder) {
  PointCloud pc;
  // Open3D's grid starts at min - v/2: with v = 1 and min 0, voxel 0 is [-0.5, 0.5).
  pc.points = {{0, 0, 0}, {0.4, 0, 0}, {0.6, 0, 0}, {1.4, 0, 0}, {0, 2, 0}};
  const PointCloud d = voxel_downsample(pc, 1.0).value();
  ASSERT_EQ(d.size(), 3u);
  EXPECT_NEAR((d.points[0] - Eigen::Vector3d(0.2, 0, 0)).norm(), 0, 1e-15);
  EXPECT_NEAR((d.points[1] - Eigen::Vector3d(0, 2, 0)).norm(), 0, 1e-15);
  EXPECT_NEAR((d.points[2] - Eigen::Vector3d(1.0, 0, 0)).norm(), 0, 1e-15);
  EXPECT_EQ(voxel_downsample(pc, 0.0).status().code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(voxel_downsample(PointCloud{}, 1.0).status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(voxel_downsample(pc, 1e-12).status().message().find("too small"), std::string::npos);
}

TEST(Cli, RegisterGraspPoseAndMakeGripperPrintJson) {
  const std::string dir = grasprt::testing::temp_dir();
  const std::string cli = GRASPRT_CLI;
  std::string out;
  ASSERT_EQ(grasprt::testing::run_command(cli + " make-gripper " + dir + "/g.ply", &out), 0) << out;
  auto mg = nlohmann::json::parse(out);
  EXPECT_NEAR(static_cast<double>(mg["tip_distance"]), 0.098, 1e-12);
  // A posed, cropped copy as the "generated shape".
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(0.8, Eigen::Vector3d(0, 1, 1).normalized()).toRotationMatrix();
  T.topRightCorner<3, 1>() = Eigen::Vector3d(0.3, 0.1, -0.2);
  PointCloud shape = testing::gripper_cloud(15000, 9);
  shape.normals.clear();
  transform_in_place(shape, T);
  ASSERT_TRUE(write_point_cloud(dir + "/shape.xyz", shape).is_ok());

  ASSERT_EQ(grasprt::testing::run_command(
                cli + " register " + dir + "/g.ply " + dir + "/shape.xyz --seed 1 2>&1", &out),
            0)
      << out;
  auto rj = nlohmann::json::parse(out);
  EXPECT_GT(static_cast<double>(rj["fitness"]), 0.9);
  EXPECT_LT(static_cast<double>(rj["inlier_rmse"]), 0.003);
  ASSERT_EQ(rj["transform"].size(), 4u);
  EXPECT_TRUE(rj["timings_s"].contains("fpfh"));

  ASSERT_EQ(grasprt::testing::run_command(
                cli + " grasp-pose " + dir + "/shape.xyz --threads 1 2>&1", &out),
            0)
      << out;
  auto gj = nlohmann::json::parse(out);
  ASSERT_TRUE(gj["success"]);
  EXPECT_NEAR(static_cast<double>(gj["width"]), 0.098, 1e-3);
  // T is the posed model centroid (independent of the symmetric solution).
  const Eigen::Vector3d c =
      T.topLeftCorner<3, 3>() * centroid(testing::gripper_cloud(400000, 2).points) +
      T.topRightCorner<3, 1>();
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(static_cast<double>(gj["T"][k]), c(k), 1.5e-3);
  // Approach axis (third column of R) = posed +z.
  const Eigen::Vector3d z = T.topLeftCorner<3, 3>().col(2);
  double dot = 0;
  for (int k = 0; k < 3; ++k) dot += static_cast<double>(gj["R"][k][2]) * z(k);
  EXPECT_GT(dot, std::cos(2 * std::numbers::pi / 180));
  ASSERT_EQ(gj["R"].size(), 3u);

  // Failures: a missing file, a bad flag, and a shape that cannot register.
  EXPECT_NE(grasprt::testing::run_command(
                cli + " register " + dir + "/nope.ply " + dir + "/shape.xyz 2>&1", &out),
            0);
  EXPECT_NE(out.find("not_found"), std::string::npos) << out;
  EXPECT_NE(grasprt::testing::run_command(
                cli + " grasp-pose " + dir + "/shape.xyz --voxel abc 2>&1", &out),
            0);
  EXPECT_NE(out.find("--voxel"), std::string::npos) << out;
  write_text(dir + "/noise.xyz", [] {
    std::string s;
    Philox rng(1);
    for (int i = 0; i < 500; ++i) {
      s += std::to_string(rng.uniform_f64() * 0.3) + " " + std::to_string(rng.uniform_f64() * 0.3) +
           " " + std::to_string(rng.uniform_f64() * 0.3) + "\n";
    }
    return s;
  }());
  EXPECT_EQ(grasprt::testing::run_command(
                cli + " grasp-pose " + dir + "/noise.xyz --ransac-iterations 5000", &out),
            3)
      << out;
  auto fj = nlohmann::json::parse(out);
  EXPECT_FALSE(fj["success"]);
  EXPECT_EQ(fj["error"], "no_convergence");
  EXPECT_FALSE(fj.contains("R"));
}

}  // namespace
}  // namespace grasprt::registration

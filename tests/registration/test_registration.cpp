// Registration: synthetic pose recovery (100 seeded trials), grasp pose and
// width, determinism, ICP variants, Open3D as the oracle for fitness/RMSE,
// and failures reported with reasons.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>

#include "engine/threads.hpp"
#include "models/registration/grasp_pose.hpp"
#include "models/registration/rigid_transform.hpp"
#include "tests/common/test_util.hpp"
#include "tests/registration/fixtures.hpp"

namespace grasprt::registration {
namespace {

using testing::random_pose;

constexpr double kDeg = std::numbers::pi / 180;

GraspParams default_grasp_params() {
  GraspParams p;
  p.registration.voxel_size = 0.005;
  return p;
}

const GripperModel& shipped_model() {
  static const GripperModel m =
      make_gripper_model(make_gripper_mesh({}).value(), "franka-like", default_grasp_params())
          .value();
  return m;
}

// The observed gripper shape: fresh surface samples, posed, with Gaussian
// noise (sigma metres) and the part beyond a random plane cropped away
// (`crop` = fraction of the extent along that direction removed).
PointCloud observed_shape(const Eigen::Matrix4d& pose, uint64_t seed, double sigma, double crop) {
  PointCloud pc = testing::gripper_cloud(10000, 1000 + seed);
  Philox rng(seed, 77);
  Eigen::Vector3d dir(rng.normal(), rng.normal(), rng.normal());
  dir.normalize();
  double lo = INFINITY, hi = -INFINITY;
  for (const auto& p : pc.points) {
    lo = std::min(lo, dir.dot(p));
    hi = std::max(hi, dir.dot(p));
  }
  const double cut = hi - crop * (hi - lo);
  PointCloud out;
  for (const auto& p : pc.points) {
    if (dir.dot(p) > cut) continue;
    out.points.push_back(p + sigma * Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()));
  }
  transform_in_place(out, pose);
  return out;
}

// Pose error at the gripper centroid, modulo the half turn about the
// approach axis that maps the two-finger gripper onto itself.
void pose_error(const Eigen::Matrix4d& est, const Eigen::Matrix4d& truth, const Eigen::Vector3d& c,
                double* trans, double* rot) {
  Eigen::Matrix4d flip = Eigen::Matrix4d::Identity();
  flip.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  // The half turn is about the model's z axis through the centroid's x/y.
  Eigen::Matrix4d about_c = Eigen::Matrix4d::Identity();
  about_c.topRightCorner<3, 1>() = Eigen::Vector3d(c.x(), c.y(), 0);
  const Eigen::Matrix4d sym = about_c * flip * about_c.inverse();
  *trans = INFINITY;
  *rot = INFINITY;
  for (const Eigen::Matrix4d& t : {truth, Eigen::Matrix4d(truth * sym)}) {
    const Eigen::Vector3d pe = est.topLeftCorner<3, 3>() * c + est.topRightCorner<3, 1>();
    const Eigen::Vector3d pt = t.topLeftCorner<3, 3>() * c + t.topRightCorner<3, 1>();
    const double a =
        rotation_angle(est.topLeftCorner<3, 3>() * t.topLeftCorner<3, 3>().transpose());
    if (a < *rot) {
      *rot = a;
      *trans = (pe - pt).norm();
    }
  }
}

TEST(Registration, RecoversHundredSeededPosesWithNoiseAndCrop) {
  const GripperModel& model = shipped_model();
  const GraspParams gp = default_grasp_params();
  const double want_width = gripper_tip_distance({});
  Philox rng(2024);
  int ok = 0;
  double worst_width_err = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int trial = 0; trial < 100; ++trial) {
    const Eigen::Matrix4d truth = random_pose(rng, 0.3);
    const PointCloud shape = observed_shape(truth, static_cast<uint64_t>(trial), 5e-4, 0.15);
    GraspParams p = gp;
    p.registration.seed = static_cast<uint64_t>(trial);
    const GraspPose g = estimate_grasp_pose(model, shape, p).value();
    double te = INFINITY, re = INFINITY;
    if (g.success) {
      pose_error(g.model_to_shape, truth, model.tips.centroid, &te, &re);
      worst_width_err = std::max(worst_width_err, std::fabs(g.width - want_width));
      // R is a proper rotation whose x axis is the grasping axis.
      EXPECT_NEAR((g.R.transpose() * g.R - Eigen::Matrix3d::Identity()).norm(), 0, 1e-9);
      EXPECT_NEAR(g.R.determinant(), 1.0, 1e-9);
      EXPECT_NEAR(g.R.col(0).dot((g.p2 - g.p1).normalized()), 1.0, 1e-9);
    }
    const bool good = g.success && te <= 0.002 && re <= 2 * kDeg;
    if (!good) {
      std::printf("trial %d: success=%d fitness=%.3f trans_err=%.2f mm rot_err=%.2f deg %s\n",
                  trial, g.success, g.fitness, te * 1e3, re / kDeg, g.failure_reason.c_str());
    }
    ok += good;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "synthetic recovery: %d/100 within 2 mm and 2 deg; worst width error %.3f mm; %.2f s\n", ok,
      worst_width_err * 1e3, secs);
  EXPECT_GE(ok, 95);
  EXPECT_LE(worst_width_err, 1e-3);
}

TEST(Registration, ModelWidthAndTipsMatchTheParametricModel) {
  // (A fully closed hand, opening 0, merges the two tips into one block.)
  for (double opening : {0.01, 0.04, 0.08}) {
    GripperDimensions d;
    d.opening = opening;
    const PointCloud pc = testing::gripper_cloud(400000, 4, d);
    const FingerTips ft = finger_tips(pc.points, Eigen::Vector3d::UnitZ(), 0.01).value();
    EXPECT_NEAR((ft.p2 - ft.p1).norm(), gripper_tip_distance(d), 5e-4) << "opening " << opening;
    EXPECT_NEAR(ft.p1.z(), d.flange_height + d.palm_height + d.finger_length - 0.004, 1.5e-3);
    const GraspPose g = grasp_from_transform(ft, Eigen::Matrix4d::Identity());
    // Identity pose: grasp axis = +x, approach = +z.
    EXPECT_NEAR(g.R.col(0).dot(Eigen::Vector3d::UnitX()), 1.0, 1e-3);
    EXPECT_NEAR(g.R.col(2).dot(Eigen::Vector3d::UnitZ()), 1.0, 1e-3);
  }
}

TEST(Registration, BitIdenticalForOneAndTwoThreads) {
  Philox rng(7);
  const Eigen::Matrix4d truth = random_pose(rng, 0.2);
  const PointCloud shape = observed_shape(truth, 3, 5e-4, 0.1);
  const PointCloud src = testing::gripper_cloud(20000, 1);
  PipelineParams p;
  p.seed = 42;
  set_num_threads(1);
  const PipelineResult a = register_clouds(src, shape, p).value();
  set_num_threads(2);
  const PipelineResult b = register_clouds(src, shape, p).value();
  const PipelineResult c = register_clouds(src, shape, p).value();
  EXPECT_EQ(a.refined.transform, b.refined.transform);
  EXPECT_EQ(a.global.iterations, b.global.iterations);
  EXPECT_EQ(b.refined.transform, c.refined.transform);
  EXPECT_EQ(a.refined.fitness, b.refined.fitness);
  EXPECT_EQ(a.refined.inlier_rmse, b.refined.inlier_rmse);
  // A different seed is a different (but still valid) RANSAC run.
  p.seed = 43;
  const PipelineResult d = register_clouds(src, shape, p).value();
  EXPECT_GT(d.refined.fitness, 0.5);
}

TEST(Registration, IcpPointToPlaneAndPointToPointRefineSmallOffsets) {
  PointCloud src = testing::gripper_cloud(6000, 2);
  PointCloud tgt = testing::gripper_cloud(6000, 3);
  ASSERT_TRUE(estimate_normals(&tgt, NormalParams{0.01, 30}).is_ok());
  const KdTree3 tree = build_tree(tgt.points);
  Eigen::Matrix4d init = Eigen::Matrix4d::Identity();
  init.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(2 * kDeg, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  init.topRightCorner<3, 1>() = Eigen::Vector3d(0.002, -0.001, 0.0015);
  for (IcpMethod m : {IcpMethod::kPointToPlane, IcpMethod::kPointToPoint}) {
    IcpParams ip;
    ip.max_correspondence_distance = 0.01;
    ip.method = m;
    ip.max_iteration = 60;
    const RegistrationResult r = icp_registration(src, tgt, tree, init, ip).value();
    double te, re;
    pose_error(r.transform, Eigen::Matrix4d::Identity(), centroid(src.points), &te, &re);
    EXPECT_LT(te, 1e-3) << (m == IcpMethod::kPointToPlane ? "point-to-plane" : "point-to-point");
    EXPECT_LT(re, 0.5 * kDeg);
    EXPECT_GT(r.fitness, 0.95);
  }
  // Point-to-plane without target normals is a named error.
  PointCloud bare;
  bare.points = tgt.points;
  auto e = icp_registration(src, bare, tree, init, IcpParams{});
  ASSERT_FALSE(e.is_ok());
  EXPECT_EQ(e.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(e.status().message().find("normals"), std::string::npos);
  // Far from the target: nothing within the distance -> kNoConvergence.
  Eigen::Matrix4d far = Eigen::Matrix4d::Identity();
  far(0, 3) = 5.0;
  auto f = icp_registration(src, tgt, tree, far, IcpParams{});
  ASSERT_FALSE(f.is_ok());
  EXPECT_EQ(f.status().code(), ErrorCode::kNoConvergence);
  EXPECT_NE(f.status().message().find("correspondences"), std::string::npos);
}

TEST(Registration, FitnessAndRmseAtLeastAsGoodAsOpen3d) {
  // Same down-sampled clouds and parameters; both final transforms are scored
  // by Open3D's evaluate_registration at the same ICP distance. Open3D's
  // parallel RANSAC is not deterministic (it lands in either of the gripper's
  // two half-turn basins), so the oracle reports its best of 5 runs
  // (open3d_oracle.py); ours is deterministic and tries both basins.
  const std::string dir = grasprt::testing::temp_dir();
  PipelineParams p;  // voxel 5 mm, tutorial radii, ICP at 1 v
  Philox rng(99);
  for (int k = 0; k < 3; ++k) {
    const Eigen::Matrix4d truth = random_pose(rng, 0.2);
    StepTimes t;
    const PreparedCloud s =
        prepare_cloud(testing::gripper_cloud(20000, 1), "source", p, &t).value();
    const PreparedCloud g =
        prepare_cloud(observed_shape(truth, 50 + k, 5e-4, 0.15), "target", p, &t).value();
    p.seed = static_cast<uint64_t>(k);
    const PipelineResult ours = register_prepared(s, g, p).value();
    PointCloud sp, tp;
    sp.points = s.cloud.points;
    tp.points = g.cloud.points;
    const std::string tag = dir + "/case" + std::to_string(k) + "_";
    testing::save_cloud_npy(tag + "src.npy", sp, false);
    testing::save_cloud_npy(tag + "tgt.npy", tp, false);
    testing::save_matrix_npy(tag + "ours.npy", ours.refined.transform);
    testing::save_matrix_npy(tag + "ours_ransac.npy", ours.global.transform);
    testing::save_matrix_npy(tag + "truth.npy", truth);
    std::string out;
    const int rc = grasprt::testing::run_python(
        "tests/registration/open3d_oracle.py",
        {"register", tag + "src.npy", tag + "tgt.npy", "0.005", "0.005", std::to_string(k),
         tag + "ours.npy", tag + "o3d.json"},
        &out);
    ASSERT_EQ(rc, 0) << out;
    std::ifstream in(tag + "o3d.json");
    const nlohmann::json j = nlohmann::json::parse(in);
    const double of = j["open3d_fitness"], orm = j["open3d_inlier_rmse"];
    const double mf = j["ours_fitness"], mr = j["ours_inlier_rmse"];
    std::printf(
        "  ransac fitness ours %.4f (%d its) / open3d %.4f; icp its %d converged %d half turn "
        "%d; open3d runs %s\n",
        ours.global.fitness, ours.global.iterations,
        static_cast<double>(j["open3d_ransac_fitness"]), ours.refined.iterations,
        ours.refined.converged, ours.half_turn_axis, j["open3d_fitness_runs"].dump().c_str());
    std::printf(
        "case %d: ours fitness %.5f rmse %.6f | Open3D fitness %.5f rmse %.6f (our own eval %.5f "
        "%.6f)\n",
        k, mf, mr, of, orm, ours.refined.fitness, ours.refined.inlier_rmse);
    // Our evaluation agrees with Open3D's on our transform.
    EXPECT_NEAR(mf, ours.refined.fitness, 1e-9);
    EXPECT_NEAR(mr, ours.refined.inlier_rmse, 1e-9);
    // At least as good as Open3D's best run, up to where the two ICPs stop
    // around the same optimum: fitness at most 0.2 % (absolute) lower and
    // RMSE at most 1 % higher. Without the half-turn candidates ours stayed
    // in the worse basin in case 1 (0.946 against 0.953).
    EXPECT_GE(mf, of - 2e-3);
    EXPECT_LE(mr, orm * 1.01);
  }
}

TEST(Registration, BadInputsGetSpecificErrors) {
  const GripperModel& model = shipped_model();
  const GraspParams gp = default_grasp_params();
  // Empty shape.
  auto e = estimate_grasp_pose(model, PointCloud{}, gp);
  ASSERT_FALSE(e.is_ok());
  EXPECT_EQ(e.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(e.status().message().find("'gripper shape' is empty"), std::string::npos)
      << e.status().message();
  // Collinear points: degenerate.
  PointCloud line;
  for (int i = 0; i < 100; ++i) line.points.emplace_back(i * 0.001, 2 * i * 0.001, 0.5);
  auto d = estimate_grasp_pose(model, line, gp);
  ASSERT_FALSE(d.is_ok());
  EXPECT_NE(d.status().message().find("degenerate"), std::string::npos) << d.status().message();
  // NaN coordinates.
  PointCloud nan_pc = testing::gripper_cloud(100, 1);
  nan_pc.points[17].y() = NAN;
  auto n = estimate_grasp_pose(model, nan_pc, gp);
  ASSERT_FALSE(n.is_ok());
  EXPECT_NE(n.status().message().find("point 17 is not finite"), std::string::npos)
      << n.status().message();
  // Down-sampling that leaves too little.
  PointCloud tiny;
  tiny.points = {{0, 0, 0}, {0.001, 0, 0}, {0, 0.001, 0}, {0.001, 0.001, 0}};
  auto t = estimate_grasp_pose(model, tiny, gp);
  ASSERT_FALSE(t.is_ok());
  EXPECT_NE(t.status().message().find("after voxel down-sampling"), std::string::npos)
      << t.status().message();
}

TEST(Registration, UnregistrableShapeIsAFailedGraspWithReasonNotAPose) {
  const GripperModel& model = shipped_model();
  GraspParams gp = default_grasp_params();
  gp.registration.ransac_max_iteration = 20000;
  PointCloud noise;
  Philox rng(5);
  for (int i = 0; i < 600; ++i)
    noise.points.emplace_back(rng.uniform_f64() * 0.3, rng.uniform_f64() * 0.3,
                              rng.uniform_f64() * 0.3);
  const GraspPose g = estimate_grasp_pose(model, noise, gp).value();
  EXPECT_FALSE(g.success);
  EXPECT_EQ(g.failure_code, ErrorCode::kNoConvergence);
  EXPECT_FALSE(g.failure_reason.empty());
  std::printf("failure reason: %s\n", g.failure_reason.c_str());
  EXPECT_TRUE(std::isnan(g.width));
  EXPECT_TRUE(std::isnan(g.T.x()));
  EXPECT_TRUE(std::isnan(g.R(0, 0)));
}

}  // namespace
}  // namespace grasprt::registration

// `grasprt grasp-pose GRIPPER_SHAPE [--gripper MODEL]`: registers the gripper
// CAD model onto a generated gripper shape and prints the grasp (R, T,
// width, score, p1, p2) as JSON. A registration that fails prints
// {"success": false, "error": ..., "reason": ...} and exits with 3.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>

#include "models/registration/grasp_pose.hpp"
#include "models/registration/mesh_io.hpp"
#include "tools/cli/command.hpp"
#include "tools/cli/registration_flags.hpp"

namespace grasprt::cli {
namespace {

nlohmann::json vec_json(const Eigen::Vector3d& v) {
  return {v.x(), v.y(), v.z()};
}

}  // namespace

int cmd_grasp_pose(int argc, char** argv) {
  if (argc >= 2 && (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h"))) {
    std::printf(
        "usage: grasprt grasp-pose GRIPPER_SHAPE [--gripper MODEL] [--opening M] [--min-fitness F] "
        "[flags]\n"
        "Registers the two-finger gripper model (default: the shipped parametric Franka-like "
        "hand,\n"
        "see `grasprt make-gripper`; MODEL: a mesh in its frame, +z = approach) onto "
        "GRIPPER_SHAPE\n"
        "(mesh or point cloud, metres) and prints JSON: R (3x3, columns = grasping axis, y, "
        "approach),\n"
        "T (gripper centroid), width (|p2 - p1|), p1, p2, score, fitness, inlier_rmse, timings.\n"
        "  --opening M       finger gap of the shipped model (default 0.08)\n"
        "  --min-fitness F   below this the grasp fails (default 0.3)\n%s",
        registration_flags_help());
    return 0;
  }
  std::set<std::string> valued = registration_valued_flags();
  valued.insert({"gripper", "opening", "min-fitness"});
  auto parsed = Args::parse(argc, argv, valued, {"no-downsample"});
  if (!parsed.is_ok()) return report_error("grasp-pose", parsed.status());
  const Args& a = *parsed;
  if (a.positional().size() != 1) {
    return report_error("grasp-pose", make_error(ErrorCode::kInvalidArgument,
                                                 "expected one GRIPPER_SHAPE (see --help)"));
  }
  registration::GraspParams gp;
  int64_t samples = 20000;
  if (Status s = parse_registration_flags(a, &gp.registration, &samples); !s.is_ok())
    return report_error("grasp-pose", s);
  gp.model_samples = samples;
  auto min_fit = a.get_double("min-fitness", gp.min_fitness);
  if (!min_fit.is_ok()) return report_error("grasp-pose", min_fit.status());
  gp.min_fitness = *min_fit;

  registration::TriangleMesh mesh;
  std::string model_name = "parametric";
  if (auto path = a.get("gripper")) {
    auto m = registration::load_mesh(*path);
    if (!m.is_ok()) return report_error("grasp-pose", m.status());
    mesh = std::move(*m);
    model_name = *path;
  } else {
    registration::GripperDimensions d;
    auto opening = a.get_double("opening", d.opening);
    if (!opening.is_ok()) return report_error("grasp-pose", opening.status());
    d.opening = *opening;
    auto m = registration::make_gripper_mesh(d);
    if (!m.is_ok()) return report_error("grasp-pose", m.status());
    mesh = std::move(*m);
  }
  auto model = registration::make_gripper_model(mesh, model_name, gp);
  if (!model.is_ok()) return report_error("grasp-pose", model.status());
  auto shape = registration::load_geometry(a.positional()[0], samples, gp.registration.seed + 2);
  if (!shape.is_ok()) return report_error("grasp-pose", shape.status());
  auto g = registration::estimate_grasp_pose(*model, *shape, gp);
  if (!g.is_ok()) return report_error("grasp-pose", g.status());
  nlohmann::json j;
  j["success"] = g->success;
  j["gripper"] = model_name;
  if (!g->success) {
    j["error"] = std::string(error_code_name(g->failure_code));
    j["reason"] = g->failure_reason;
    std::printf("%s\n", j.dump(2).c_str());
    return 3;
  }
  j["R"] = {vec_json(g->R.row(0).transpose()), vec_json(g->R.row(1).transpose()),
            vec_json(g->R.row(2).transpose())};
  j["T"] = vec_json(g->T);
  j["width"] = g->width;
  j["p1"] = vec_json(g->p1);
  j["p2"] = vec_json(g->p2);
  j["score"] = g->score;
  j["fitness"] = g->fitness;
  j["inlier_rmse"] = g->inlier_rmse;
  const registration::StepTimes& t = g->times;
  j["timings_s"] = {{"downsample", t.downsample}, {"normals", t.normals}, {"fpfh", t.fpfh},
                    {"ransac", t.ransac},         {"icp", t.icp},         {"total", t.total()}};
  std::printf("%s\n", j.dump(2).c_str());
  return 0;
}

}  // namespace grasprt::cli

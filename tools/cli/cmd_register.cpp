// `grasprt register SOURCE TARGET`: FPFH + RANSAC + ICP registration of two
// meshes or point clouds; prints the source -> target transform, fitness,
// inlier RMSE and step timings as JSON on stdout.
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>

#include "models/registration/mesh_io.hpp"
#include "tools/cli/command.hpp"
#include "tools/cli/registration_flags.hpp"

namespace grasprt::cli {
namespace {

nlohmann::json matrix_json(const Eigen::MatrixXd& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < m.rows(); ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (int c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    rows.push_back(row);
  }
  return rows;
}

}  // namespace

int cmd_register(int argc, char** argv) {
  if (argc >= 2 && (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h"))) {
    std::printf(
        "usage: grasprt register SOURCE TARGET [flags]\n"
        "Registers SOURCE onto TARGET (meshes in any format assimp reads, or PLY/XYZ point "
        "clouds;\n"
        "meshes are surface-sampled). Prints JSON: transform (4x4, row-major, maps source to "
        "target,\n"
        "metres), fitness, inlier_rmse, RANSAC/ICP details and timings.\n\n%s",
        registration_flags_help());
    return 0;
  }
  auto parsed = Args::parse(argc, argv, registration_valued_flags(), {"no-downsample"});
  if (!parsed.is_ok()) return report_error("register", parsed.status());
  const Args& a = *parsed;
  if (a.positional().size() != 2) {
    return report_error("register", make_error(ErrorCode::kInvalidArgument,
                                               "expected SOURCE and TARGET (see --help)"));
  }
  registration::PipelineParams p;
  int64_t samples = 20000;
  if (Status s = parse_registration_flags(a, &p, &samples); !s.is_ok())
    return report_error("register", s);
  auto src = registration::load_geometry(a.positional()[0], samples, p.seed + 1);
  if (!src.is_ok()) return report_error("register", src.status());
  auto tgt = registration::load_geometry(a.positional()[1], samples, p.seed + 2);
  if (!tgt.is_ok()) return report_error("register", tgt.status());
  auto r = registration::register_clouds(*src, *tgt, p);
  if (!r.is_ok()) return report_error("register", r.status());
  const registration::StepTimes& t = r->times;
  nlohmann::json j;
  j["transform"] = matrix_json(r->refined.transform);
  j["fitness"] = r->refined.fitness;
  j["inlier_rmse"] = r->refined.inlier_rmse;
  j["ransac"] = {{"fitness", r->global.fitness},
                 {"inlier_rmse", r->global.inlier_rmse},
                 {"iterations", r->global.iterations},
                 {"validations", r->global.validations}};
  j["icp"] = {{"iterations", r->refined.iterations}, {"converged", r->refined.converged}};
  j["points"] = {{"source", r->source_points}, {"target", r->target_points}};
  j["timings_s"] = {{"downsample", t.downsample}, {"normals", t.normals}, {"fpfh", t.fpfh},
                    {"ransac", t.ransac},         {"icp", t.icp},         {"total", t.total()}};
  std::printf("%s\n", j.dump(2).c_str());
  return 0;
}

}  // namespace grasprt::cli

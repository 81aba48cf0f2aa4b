// `grasprt make-gripper OUT.ply|OUT.obj`: writes the shipped parametric
// two-finger gripper mesh (models/registration/gripper_model.hpp; the
// generator is the source of truth, no mesh file is checked in).
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>

#include "models/registration/gripper_model.hpp"
#include "models/registration/mesh_io.hpp"
#include "tools/cli/args.hpp"
#include "tools/cli/command.hpp"

namespace grasprt::cli {

int cmd_make_gripper(int argc, char** argv) {
  if (argc >= 2 && (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h"))) {
    std::printf(
        "usage: grasprt make-gripper OUT.ply|OUT.obj [--opening M] [--finger-length M] "
        "[--finger-width M]\n"
        "       [--finger-thickness M] [--palm-width M] [--palm-depth M] [--palm-height M]\n"
        "Writes the parametric Franka-like two-finger gripper (metres; origin at the flange, +z = "
        "approach,\n"
        "x = closing axis) and prints its dimensions as JSON. Defaults: opening 0.08, fingers "
        "0.0454 x\n"
        "0.020 x 0.018, palm 0.204 x 0.063 x 0.058, flange radius 0.0315 x 0.006.\n");
    return 0;
  }
  auto parsed = Args::parse(argc, argv,
                            {"opening", "finger-length", "finger-width", "finger-thickness",
                             "palm-width", "palm-depth", "palm-height"},
                            {});
  if (!parsed.is_ok()) return report_error("make-gripper", parsed.status());
  const Args& a = *parsed;
  if (a.positional().size() != 1) {
    return report_error("make-gripper", make_error(ErrorCode::kInvalidArgument,
                                                   "expected one output path (see --help)"));
  }
  registration::GripperDimensions d;
  struct Flag {
    const char* name;
    double* v;
  } flags[] = {{"opening", &d.opening},           {"finger-length", &d.finger_length},
               {"finger-width", &d.finger_width}, {"finger-thickness", &d.finger_thickness},
               {"palm-width", &d.palm_width},     {"palm-depth", &d.palm_depth},
               {"palm-height", &d.palm_height}};
  for (const Flag& f : flags) {
    auto v = a.get_double(f.name, *f.v);
    if (!v.is_ok()) return report_error("make-gripper", v.status());
    *f.v = *v;
  }
  auto mesh = registration::make_gripper_mesh(d);
  if (!mesh.is_ok()) return report_error("make-gripper", mesh.status());
  if (Status s = registration::write_mesh(a.positional()[0], *mesh); !s.is_ok())
    return report_error("make-gripper", s);
  nlohmann::json j = {{"path", a.positional()[0]},
                      {"vertices", mesh->vertices.size()},
                      {"triangles", mesh->triangles.size()},
                      {"opening", d.opening},
                      {"tip_distance", registration::gripper_tip_distance(d)},
                      {"finger_length", d.finger_length},
                      {"finger_width", d.finger_width},
                      {"finger_thickness", d.finger_thickness},
                      {"palm_width", d.palm_width},
                      {"palm_depth", d.palm_depth},
                      {"palm_height", d.palm_height},
                      {"flange_radius", d.flange_radius},
                      {"flange_height", d.flange_height}};
  std::printf("%s\n", j.dump(2).c_str());
  return 0;
}

}  // namespace grasprt::cli

#include "tools/cli/registration_flags.hpp"

#include "engine/threads.hpp"

namespace grasprt::cli {

Status parse_registration_flags(const Args& a, registration::PipelineParams* p, int64_t* samples) {
  GRASPRT_ASSIGN_OR_RETURN(p->voxel_size, a.get_double("voxel", p->voxel_size));
  GRASPRT_ASSIGN_OR_RETURN(p->normal_radius, a.get_double("normal-radius", 0));
  GRASPRT_ASSIGN_OR_RETURN(p->feature_radius, a.get_double("feature-radius", 0));
  GRASPRT_ASSIGN_OR_RETURN(p->ransac_distance, a.get_double("ransac-distance", 0));
  GRASPRT_ASSIGN_OR_RETURN(p->icp_distance, a.get_double("icp-distance", 0));
  GRASPRT_ASSIGN_OR_RETURN(p->ransac_confidence, a.get_double("confidence", p->ransac_confidence));
  GRASPRT_ASSIGN_OR_RETURN(int64_t ri, a.get_int("ransac-iterations", p->ransac_max_iteration));
  GRASPRT_ASSIGN_OR_RETURN(int64_t ii, a.get_int("icp-iterations", p->icp_max_iteration));
  GRASPRT_ASSIGN_OR_RETURN(int64_t seed, a.get_int("seed", 0));
  GRASPRT_ASSIGN_OR_RETURN(int64_t threads, a.get_int("threads", num_threads()));
  GRASPRT_ASSIGN_OR_RETURN(*samples, a.get_int("samples", *samples));
  if (ri < 1 || ri > 100000000 || ii < 0 || ii > 100000) {
    return make_error(ErrorCode::kInvalidArgument,
                      "--ransac-iterations must be in [1, 1e8] and --icp-iterations in [0, 1e5]");
  }
  if (threads < 1 || threads > 1024)
    return make_error(ErrorCode::kInvalidArgument, "--threads must be in [1, 1024]");
  if (*samples < 3) return make_error(ErrorCode::kInvalidArgument, "--samples must be >= 3");
  if (seed < 0) return make_error(ErrorCode::kInvalidArgument, "--seed must be >= 0");
  for (double r : {p->normal_radius, p->feature_radius, p->ransac_distance, p->icp_distance}) {
    if (r < 0)
      return make_error(ErrorCode::kInvalidArgument,
                        "radii and distances must be >= 0 (0 = default multiple of --voxel)");
  }
  p->ransac_max_iteration = static_cast<int>(ri);
  p->icp_max_iteration = static_cast<int>(ii);
  p->seed = static_cast<uint64_t>(seed);
  p->downsample = !a.has("no-downsample");
  const std::string icp = a.get_or("icp", "point-to-plane");
  if (icp == "point-to-plane") {
    p->icp_method = registration::IcpMethod::kPointToPlane;
  } else if (icp == "point-to-point") {
    p->icp_method = registration::IcpMethod::kPointToPoint;
  } else {
    return make_error(ErrorCode::kInvalidArgument,
                      "--icp must be point-to-plane or point-to-point, got '" + icp + "'");
  }
  set_num_threads(static_cast<int>(threads));
  return Status::ok();
}

const char* registration_flags_help() {
  return "  --voxel M              voxel size in metres (default 0.005); radii default to "
         "multiples of it\n"
         "  --normal-radius M      normals search radius (default 2 x voxel, max 30 neighbours)\n"
         "  --feature-radius M     FPFH search radius (default 5 x voxel, max 100 neighbours)\n"
         "  --ransac-distance M    RANSAC inlier distance (default 1.5 x voxel)\n"
         "  --icp-distance M       ICP correspondence distance (default 1 x voxel)\n"
         "  --ransac-iterations N  RANSAC iteration cap (default 100000)\n"
         "  --confidence C         RANSAC confidence for the early exit (default 0.999)\n"
         "  --icp-iterations N     ICP iteration cap (default 60)\n"
         "  --icp KIND             point-to-plane (default) or point-to-point\n"
         "  --seed N               RANSAC seed (default 0); results are identical for any "
         "--threads\n"
         "  --threads N            worker threads\n"
         "  --samples N            surface samples taken from a mesh input (default 20000)\n"
         "  --no-downsample        use the clouds as given\n";
}

}  // namespace grasprt::cli

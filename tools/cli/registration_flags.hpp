// Flags shared by `grasprt register` and `grasprt grasp-pose`.
#pragma once

#include <set>
#include <string>

#include "models/registration/pipeline.hpp"
#include "tools/cli/args.hpp"

namespace grasprt::cli {

// --voxel --normal-radius --feature-radius --ransac-distance --icp-distance
// --ransac-iterations --icp-iterations --confidence --seed --threads
// --samples --icp (point-to-plane|point-to-point) --no-downsample
inline std::set<std::string> registration_valued_flags() {
  return {"voxel",        "normal-radius",     "feature-radius", "ransac-distance",
          "icp-distance", "ransac-iterations", "icp-iterations", "confidence",
          "seed",         "threads",           "samples",        "icp"};
}

// Fills `p` from the flags; errors name the flag.
Status parse_registration_flags(const Args& a, registration::PipelineParams* p, int64_t* samples);

const char* registration_flags_help();

}  // namespace grasprt::cli

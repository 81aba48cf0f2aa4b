#include <cstdio>

#include "engine/cpu_features.hpp"
#include "engine/threads.hpp"
#include "engine/version.hpp"
#include "tools/cli/command.hpp"

namespace grasprt::cli {

int cmd_info(int, char**) {
  std::printf("grasprt %s\ncpu: %s\nthreads: %d\n", kVersion, cpu_features_string().c_str(),
              num_threads());
  return 0;
}

}  // namespace grasprt::cli

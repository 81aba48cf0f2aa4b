// `-o FILE` is the conventional output flag of the weights commands; the
// shared parser (args.hpp) only knows `--name` flags, so these commands
// rewrite `-o` to `--output` before parsing.
#pragma once

#include <string>
#include <vector>

namespace grasprt::cli {

inline std::vector<char*> with_long_output_flag(int argc, char** argv) {
  static char kOutput[] = "--output";
  std::vector<char*> out(argv, argv + argc);
  for (char*& a : out)
    if (std::string(a) == "-o") a = kOutput;
  return out;
}

}  // namespace grasprt::cli

// `grasprt <command> [args]`: dispatches to the sub-commands in this folder.
#include <cstdio>
#include <cstring>
#include <iterator>

#include "tools/cli/command.hpp"

namespace grasprt::cli {
namespace {

// One line per sub-command.
constexpr Command kCommands[] = {
    {"info", "print the build, CPU features and selected kernel ISA", cmd_info},
    {"convert", "convert safetensors files (merged, renamed, retyped) to one .grw", cmd_convert},
    {"inspect", "print a .grw file's metadata, tensors and checksum status", cmd_inspect},
    {"verify", "check every checksum of a .grw file (exit 0 = intact)", cmd_verify},
    {"make-sample", "write a small sample .grw weights file", cmd_make_sample},
    {"sketch", "object image -> object sketch and its corner cells", cmd_sketch},
    {"instruction", "tokenize a grasp instruction; print its slots and key tokens",
     cmd_instruction},
    {"register", "register two meshes / point clouds (FPFH + RANSAC + ICP), JSON out",
     cmd_register},
    {"grasp-pose", "grasp (R, T, width) from a generated gripper shape, JSON out", cmd_grasp_pose},
    {"make-gripper", "write the parametric two-finger gripper mesh (PLY/OBJ)", cmd_make_gripper},
    {"compare", "run one diffusion model / DDIM run on .npy inputs -> .npy outputs", cmd_compare},
    {"grasp-sketch",
     "object image + instruction -> grasp sketch and attention maps (diffusion stage)",
     cmd_grasp_sketch},
};

void usage() {
  std::printf("usage: grasprt <command> [args]\n\ncommands:\n");
  for (const Command& c : kCommands) std::printf("  %-12s %s\n", c.name, c.summary);
  std::printf("\n`grasprt <command> --help` describes each command.\n");
}

}  // namespace
}  // namespace grasprt::cli

int main(int argc, char** argv) {
  using namespace grasprt::cli;
  if (argc < 2 || !std::strcmp(argv[1], "help") || !std::strcmp(argv[1], "--help")) {
    usage();
    return argc < 2 ? 2 : 0;
  }
  for (const Command& c : kCommands) {
    if (!std::strcmp(argv[1], c.name)) return c.run(argc - 1, argv + 1);
  }
  std::fprintf(stderr, "grasprt: unknown command '%s' (try `grasprt help`)\n", argv[1]);
  return 2;
}

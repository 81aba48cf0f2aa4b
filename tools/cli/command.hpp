// Sub-command registry of the `grasprt` CLI: each sub-command lives in its own
// file and is listed once in main.cpp's table.
#pragma once

#include <string>
#include <vector>

namespace grasprt::cli {

// argv[0] is the sub-command's name. Returns the process exit code.
using CommandFn = int (*)(int argc, char** argv);

struct Command {
  const char* name;
  const char* summary;  // one line for `grasprt help`
  CommandFn run;
};

int cmd_info(int argc, char** argv);
int cmd_convert(int argc, char** argv);
int cmd_inspect(int argc, char** argv);
int cmd_verify(int argc, char** argv);
int cmd_make_sample(int argc, char** argv);
int cmd_sketch(int argc, char** argv);
int cmd_instruction(int argc, char** argv);
int cmd_register(int argc, char** argv);
int cmd_grasp_pose(int argc, char** argv);
int cmd_make_gripper(int argc, char** argv);
int cmd_compare(int argc, char** argv);
int cmd_grasp_sketch(int argc, char** argv);

}  // namespace grasprt::cli

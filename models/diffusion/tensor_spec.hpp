// The state_dict a model config implies: every tensor's diffusers /
// transformers name and shape, in the order the module tree registers them.
// The weights loader checks a file against it (a missing tensor or a wrong
// shape is reported by name) and the converter uses it as the name list.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace grasprt::diffusion {

struct TensorSpec {
  std::string name;
  std::vector<int64_t> shape;
};

}  // namespace grasprt::diffusion

// The guidance case both diffusion benches run: key tokens, corner cells
// and lambda. The PyTorch anchors take the same values from GUIDANCE_CASE
// in bench/anchors/torch_diffusion.py: change both together.
#pragma once

#include "models/diffusion/attention_guidance.hpp"

namespace grasprt::bench {

inline diffusion::GuidanceSpec guidance_case() {
  diffusion::GuidanceSpec g;
  g.key_tokens = {1, 3, 4, 9};
  g.corner_cells = {0, 37, 128, 255};
  g.loss.lambda = 0.6;
  return g;
}

}  // namespace grasprt::bench

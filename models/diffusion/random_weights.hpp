// Seeded random weights for a model's state_dict specs, as an in-memory .grw
// (what the main job runs on until a trained model exists). Each tensor is
// 0.05 N(0, 1) from Philox(seed, stream = its index), plus 1 on norm gammas
// ("...norm...weight" of rank 1) so normalisations are not degenerate.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "models/diffusion/tensor_spec.hpp"
#include "weights/reader.hpp"

namespace grasprt::diffusion {

struct PrefixedSpecs {
  std::string prefix;  // "unet" -> names "unet.<name>"
  std::vector<TensorSpec> specs;
};

Result<weights::WeightsFile> random_weights_file(const std::vector<PrefixedSpecs>& models,
                                                 uint64_t seed);

}  // namespace grasprt::diffusion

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

// Weights whose activations stay O(1) at any width (the SD-1.5-sized
// benchmarks): rank >= 2 tensors N(0, 1) / sqrt(fan_in) with fan_in =
// prod(shape[1:]); norm gammas 1 + 0.05 N; other rank-1 tensors (biases,
// betas) 0.02 N. Philox(seed, stream = tensor index) as above.
enum class RandomInit { kFixedScale, kFanIn };

// Fills `out` (the spec's shape, f32) with tensor `index`'s values.
void fill_random_weight(const TensorSpec& spec, uint64_t seed, uint64_t index, RandomInit init,
                        float* out);

// Writes the specs' random weights (F32, names "<prefix>.<name>" when the
// prefix is non-empty) as a safetensors file, one tensor in memory at a time,
// so the same weights can be handed to the PyTorch anchor and to
// `weights::convert_safetensors`. Written to "<path>.tmp", then renamed.
// kIo names the path.
Status write_random_safetensors(const std::string& path, const PrefixedSpecs& model, uint64_t seed,
                                RandomInit init);

}  // namespace grasprt::diffusion

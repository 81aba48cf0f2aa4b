// The GraspControl diffusion models the main command runs on until a trained
// model exists: tiny configs with SEEDED RANDOM WEIGHTS (random_weights.hpp),
// as one .grw file carrying the text encoder, the U-Net, the VAE (latent kind
// only), the word-level tokenizer (tokenizer.* metadata) and the scheduler
// config ("scheduler.config.*"). `grasprt make-sample --diffusion KIND`
// writes it; `grasprt grasp-sketch --weights FILE` runs it.
//
//   pixel:  U-Net on 32x32 images, channels [noisy image, sketch] -> 1; no VAE.
//   latent: VAE (2 levels, factor 2, 3 <-> 4 channels, scaling 0.18215) and a
//           U-Net on its 16x16 latents, channels [noisy latent (4), encoded
//           sketch (4)] -> 4; sketches enter at 32x32 pixels. The 16x16
//           attention layers are its first level (down_blocks.0,
//           up_blocks.1).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "engine/status.hpp"

namespace grasprt::diffusion {

enum class SampleModelKind { kPixel, kLatent };

// Word vocabulary: the special tokens, Table I's phrases and `text`'s words.
std::vector<std::string> sample_word_vocab(const std::string& text);

// The diffusers / transformers config JSON of each part ("" for the VAE of
// the pixel kind), and the scheduler's.
struct SampleModelConfigs {
  std::string text_encoder, unet, vae, scheduler;
  std::vector<std::string> vocab;
};
SampleModelConfigs sample_model_configs(SampleModelKind kind);

// Writes the whole model to `path` (atomically).
Status write_sample_model(const std::string& path, SampleModelKind kind, uint64_t seed);

}  // namespace grasprt::diffusion

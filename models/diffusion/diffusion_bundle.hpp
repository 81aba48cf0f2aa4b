// The models of one GraspControl diffusion weights file, loaded together:
// the tokenizer ("tokenizer.*" metadata), the text encoder ("text_encoder"),
// the U-Net ("unet"), the VAE ("vae", optional: without it the U-Net works
// in pixel space) and the DDIM scheduler config ("scheduler.config.*").
// Errors name the missing part or tensor.
#pragma once

#include <memory>
#include <string>

#include "models/diffusion/autoencoder_kl.hpp"
#include "models/diffusion/clip_text_model.hpp"
#include "models/diffusion/ddim_config.hpp"
#include "models/diffusion/text_tokenizer.hpp"
#include "models/diffusion/unet2d_condition.hpp"

namespace grasprt::diffusion {

struct DiffusionBundle {
  weights::WeightsFile file;  // the models borrow its tensors
  std::unique_ptr<TextTokenizer> tokenizer;
  std::unique_ptr<ClipTextModel> text_encoder;
  std::unique_ptr<UNet2DConditionModel> unet;
  std::unique_ptr<AutoencoderKL> vae;  // null: pixel space
  DdimConfig scheduler;

  // The VAE's spatial factor (1 without a VAE).
  int vae_factor() const { return vae ? vae->config().downscale() : 1; }
  // The sketch / output side in pixels: U-Net sample_size x vae_factor().
  int pixel_size() const { return unet->config().sample_size * vae_factor(); }
};

Result<DiffusionBundle> load_diffusion_bundle(weights::WeightsFile file);

}  // namespace grasprt::diffusion

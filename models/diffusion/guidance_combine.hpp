// Classifier-free guidance combiners over noise predictions (diffusers'
// StableDiffusion and InstructPix2Pix pipelines). Element-wise, float32, the
// same operation order as the pipelines so results match them to rounding.
#pragma once

#include <span>

#include "engine/status.hpp"

namespace grasprt::diffusion {

// Text CFG: out = uncond + scale * (text - uncond). `out` may alias an input.
Status combine_text_guidance(std::span<const float> eps_uncond, std::span<const float> eps_text,
                             float guidance_scale, std::span<float> out);

// InstructPix2Pix three-way form, branches [text+image, image only, neither]:
// out = uncond + text_scale * (text - image) + image_scale * (image - uncond).
Status combine_pix2pix_guidance(std::span<const float> eps_text, std::span<const float> eps_image,
                                std::span<const float> eps_uncond, float text_scale,
                                float image_scale, std::span<float> out);

// diffusers' activation rules: text CFG runs when guidance_scale > 1; the
// three-way form when text_scale > 1 and image_scale >= 1.
inline bool text_guidance_active(float guidance_scale) {
  return guidance_scale > 1.0f;
}
inline bool pix2pix_guidance_active(float text_scale, float image_scale) {
  return text_scale > 1.0f && image_scale >= 1.0f;
}

}  // namespace grasprt::diffusion

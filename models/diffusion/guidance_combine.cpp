#include "models/diffusion/guidance_combine.hpp"

#include <string>

// Bit-for-bit parity with PyTorch needs every multiply and add rounded on its
// own: no fused multiply-add contraction (GCC contracts by default in C++).
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

namespace grasprt::diffusion {

Status combine_text_guidance(std::span<const float> u, std::span<const float> t, float s,
                             std::span<float> out) {
  if (u.size() != t.size() || out.size() != u.size())
    return make_error(ErrorCode::kShapeMismatch, "text guidance: uncond (" +
                                                     std::to_string(u.size()) + "), text (" +
                                                     std::to_string(t.size()) + ") and out (" +
                                                     std::to_string(out.size()) + ") sizes differ");
  for (size_t i = 0; i < u.size(); ++i) {
    const float d = t[i] - u[i];
    out[i] = u[i] + s * d;
  }
  return Status::ok();
}

Status combine_pix2pix_guidance(std::span<const float> t, std::span<const float> im,
                                std::span<const float> u, float ts, float is,
                                std::span<float> out) {
  if (t.size() != im.size() || u.size() != t.size() || out.size() != t.size())
    return make_error(ErrorCode::kShapeMismatch,
                      "pix2pix guidance: the three branches and out must have equal sizes");
  for (size_t i = 0; i < t.size(); ++i) {
    // diffusers: noise_pred_uncond + g_text * (text - image) + g_img * (image - uncond), left to
    // right.
    const float a = ts * (t[i] - im[i]);
    const float b = is * (im[i] - u[i]);
    out[i] = (u[i] + a) + b;
  }
  return Status::ok();
}

}  // namespace grasprt::diffusion

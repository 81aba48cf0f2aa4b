// A whole DDIM run of the U-Net, optionally with classifier-free guidance
// (text CFG or InstructPix2Pix's three-way form, guidance_combine.hpp) and
// the attention-guided latent updates at spec.steps:
//   for i, t in timesteps:
//     if i in steps: z -= alpha_i * dL/dz      (taped text-conditional pass)
//     eps = combine(unet(branches of [z, cond], t, contexts))
//     z = step(eps, t, z)
// Branches, batched in one U-Net pass in diffusers' order:
//   no CFG (guidance_scale <= 1):            [ (z, cond, ctx) ]
//   text CFG (guidance_scale > 1, and no cond or image_guidance_scale == 1):
//     [ (z, cond, uncond_ctx), (z, cond, ctx) ],   eps = u + s (t - u)
//   InstructPix2Pix (guidance_scale > 1, cond, image_guidance_scale != 1):
//     [ (z, cond, ctx), (z, cond, uncond_ctx), (z, 0, uncond_ctx) ],
//     eps = u + s (t - i) + s_img (i - u)
// (with image_guidance_scale == 1 the three-way form equals text CFG with
// the condition in both branches, so the cheaper two-branch pass runs.)
// The guided update always uses the text-conditional branch (z, cond, ctx).
//
// z0: (1, C, h, w) initial latent (seeded or injected); cond (1, Cc, h, w)
// or undefined; context / uncond_context (1, n, D). Returns the final
// latent; `trajectory` (optional) receives z after every step, `records`
// the loss values of every guided step. After the first step every step
// runs from planned memory (activation_plan.hpp).
#pragma once

#include <vector>

#include "models/diffusion/attention_guidance.hpp"
#include "models/diffusion/ddim_scheduler.hpp"

namespace grasprt::diffusion {

struct GuidedStepRecord {
  int step = 0, timestep = 0;
  double alpha = 0;
  AttentionLossValue loss;
  Tensor grad;
  Tensor cross_map, self_map;  // see GuidanceGrad
};

struct DdimRunOptions {
  const GuidanceSpec* guidance = nullptr;  // null: no attention guidance
  float eta = 0.0f;
  uint64_t noise_seed = 0;                 // eta noise (Philox stream per step)
  float guidance_scale = 1.0f;             // text CFG scale (diffusers' guidance_scale)
  float image_guidance_scale = 1.0f;       // InstructPix2Pix image scale; >= 1
  const Tensor* uncond_context = nullptr;  // needed when guidance_scale > 1
};

// Which branches a run evaluates (see the header comment).
enum class CfgMode { kNone, kText, kPix2Pix };
Result<CfgMode> cfg_mode(const DdimRunOptions& options, bool has_cond);

Result<Tensor> ddim_run(const UNet2DConditionModel& unet, const DdimScheduler& sched,
                        const Tensor& z0, const Tensor& cond, const Tensor& context,
                        const DdimRunOptions& options, std::vector<Tensor>* trajectory = nullptr,
                        std::vector<GuidedStepRecord>* records = nullptr);

}  // namespace grasprt::diffusion

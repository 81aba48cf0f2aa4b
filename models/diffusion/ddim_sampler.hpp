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
// runs from planned memory (activation_plan.hpp); a DdimMemory kept by the
// caller carries the plans over to later runs.
#pragma once

#include <string>
#include <vector>

#include "models/diffusion/attention_guidance.hpp"
#include "models/diffusion/ddim_scheduler.hpp"
#include "models/diffusion/dump_sink.hpp"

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
  // Per-step values by name (dump_sink.hpp), i = DDIM step index:
  //   step.i.latent      z after step i (= trajectory[i])
  //   step.i.noise_pred  the (combined) noise prediction step i used
  // and at guided steps g:
  //   step.g.grad        dL/dz;  step.g.loss  f64 [L, L_T, L_I]
  //   step.g.cross_map   A (1, P, n);  step.g.self_map  SA (1, P, P)
  //   step.g.guided_latent  z - alpha_g dL/dz (the latent the step ran on)
  DumpSink* dump = nullptr;
};

// Every name a run with these steps / guided steps can dump, in run order.
std::vector<std::string> ddim_dump_names(int steps, const GuidanceSpec* guidance);

// Which branches a run evaluates (see the header comment).
enum class CfgMode { kNone, kText, kPix2Pix };
Result<CfgMode> cfg_mode(const DdimRunOptions& options, bool has_cond);

// What a run reuses from step to step, and from run to run when the caller
// keeps it (many samples with one model): the plain steps' U-Net plan and
// the guided step's plan and tape. The first run at a signature records
// both plans (a recording pass costs ~1.7x a planned one at the 16x16
// U-Net); later runs with the same shapes and guidance layers allocate no
// activation memory. Results are bit-identical to fresh memory. Not shared
// between threads; use one per concurrent run.
struct DdimMemory {
  UNetMemory unet;
  GuidanceMemory guided;
  GuidanceGrad guided_step;  // the last guided step's result (its vectors reused)
};

Result<Tensor> ddim_run(const UNet2DConditionModel& unet, const DdimScheduler& sched,
                        const Tensor& z0, const Tensor& cond, const Tensor& context,
                        const DdimRunOptions& options, DdimMemory& memory,
                        std::vector<Tensor>* trajectory = nullptr,
                        std::vector<GuidedStepRecord>* records = nullptr);
// One-shot: the same with memory of its own.
Result<Tensor> ddim_run(const UNet2DConditionModel& unet, const DdimScheduler& sched,
                        const Tensor& z0, const Tensor& cond, const Tensor& context,
                        const DdimRunOptions& options, std::vector<Tensor>* trajectory = nullptr,
                        std::vector<GuidedStepRecord>* records = nullptr);

}  // namespace grasprt::diffusion

// A whole DDIM run of the U-Net (conditional branch; CFG is the caller's
// combination of branches, see guidance_combine.hpp), optionally with the
// attention-guided latent updates at spec.steps:
//   for i, t in timesteps: if i in steps: z -= alpha_i * dL/dz (taped pass);
//                          eps = unet([z, cond], t, context); z = step(eps, t, z)
// z0: (1, C, h, w) initial latent (seeded or injected). Returns the final
// latent; `trajectory` (optional) receives z after every step, `records` the
// loss values of every guided step.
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
  const GuidanceSpec* guidance = nullptr;  // null: unguided
  float eta = 0.0f;
  uint64_t noise_seed = 0;  // eta noise (Philox stream per step)
};

Result<Tensor> ddim_run(const UNet2DConditionModel& unet, const DdimScheduler& sched,
                        const Tensor& z0, const Tensor& cond, const Tensor& context,
                        const DdimRunOptions& options, std::vector<Tensor>* trajectory = nullptr,
                        std::vector<GuidedStepRecord>* records = nullptr);

}  // namespace grasprt::diffusion

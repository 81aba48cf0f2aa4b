#include "models/diffusion/ddim_sampler.hpp"

#include <algorithm>

namespace grasprt::diffusion {

Result<Tensor> ddim_run(const UNet2DConditionModel& unet, const DdimScheduler& sched,
                        const Tensor& z0, const Tensor& cond, const Tensor& context,
                        const DdimRunOptions& opt, std::vector<Tensor>* trajectory,
                        std::vector<GuidedStepRecord>* records) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor z, z0.clone());
  const auto n = static_cast<size_t>(z.numel());
  std::vector<float> noise(opt.eta > 0 ? n : 0);
  Tape tape;
  const int steps = sched.num_inference_steps();
  for (int i = 0; i < steps; ++i) {
    const int t = sched.timesteps()[static_cast<size_t>(i)];
    const GuidanceSpec* g = opt.guidance;
    if (g && std::find(g->steps.begin(), g->steps.end(), i) != g->steps.end()) {
      GRASPRT_ASSIGN_OR_RETURN(GuidanceGrad gg,
                               attention_guidance_grad(unet, tape, z, cond, t, context, *g));
      const double alpha = guidance_step_size(i, steps, g->alpha_scale);
      float* zp = z.data<float>();
      const float* gp = gg.grad.data<float>();
      const auto a = static_cast<float>(alpha);
      for (size_t k = 0; k < n; ++k) zp[k] -= a * gp[k];
      if (records) records->push_back({i, t, alpha, gg.loss, gg.grad, gg.cross_map, gg.self_map});
    }
    GRASPRT_ASSIGN_OR_RETURN(Tensor sample, unet_sample(z, cond));
    GRASPRT_ASSIGN_OR_RETURN(Tensor eps, unet.forward(sample, t, context));
    if (opt.eta > 0) DdimScheduler::fill_step_noise(opt.noise_seed, i, noise);
    std::span<float> zs(z.data<float>(), n);
    GRASPRT_RETURN_IF_ERROR(sched.step({eps.data<float>(), n}, t, zs, zs, opt.eta, noise));
    if (trajectory) {
      GRASPRT_ASSIGN_OR_RETURN(Tensor snap, z.clone());
      trajectory->push_back(std::move(snap));
    }
  }
  return z;
}

}  // namespace grasprt::diffusion

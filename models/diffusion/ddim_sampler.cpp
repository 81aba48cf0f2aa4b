#include "models/diffusion/ddim_sampler.hpp"

#include <algorithm>
#include <cstring>
#include <string>

#include "models/diffusion/guidance_combine.hpp"

namespace grasprt::diffusion {

Result<CfgMode> cfg_mode(const DdimRunOptions& o, bool has_cond) {
  if (!text_guidance_active(o.guidance_scale)) return CfgMode::kNone;
  if (o.uncond_context == nullptr || !o.uncond_context->defined()) {
    return make_error(ErrorCode::kInvalidArgument,
                      "classifier-free guidance (guidance_scale " +
                          std::to_string(o.guidance_scale) +
                          " > 1) needs the unconditional text context");
  }
  if (o.image_guidance_scale < 1.0f) {
    return make_error(ErrorCode::kInvalidArgument,
                      "image_guidance_scale must be >= 1 (diffusers' InstructPix2Pix rule), got " +
                          std::to_string(o.image_guidance_scale));
  }
  if (has_cond && o.image_guidance_scale != 1.0f) return CfgMode::kPix2Pix;
  return CfgMode::kText;
}

namespace {

// Copies `src` into batch entry `b` of `dst` (same trailing shape).
void put_batch(Tensor& dst, int64_t b, const float* src, size_t n) {
  std::memcpy(dst.data<float>() + b * static_cast<int64_t>(n), src, n * sizeof(float));
}

// The batched U-Net input [z, cond] per branch and the branch contexts.
struct Branches {
  int count = 1;
  Tensor sample, context, eps;
};

Result<Branches> make_branches(CfgMode mode, const Tensor& z, const Tensor& cond, const Tensor& ctx,
                               const Tensor* uncond, int in_channels) {
  Branches b;
  b.count = mode == CfgMode::kNone ? 1 : mode == CfgMode::kText ? 2 : 3;
  const int64_t h = z.dim(2), w = z.dim(3);
  GRASPRT_ASSIGN_OR_RETURN(b.sample, Tensor::empty(Shape{b.count, in_channels, h, w}, DType::kF32));
  GRASPRT_ASSIGN_OR_RETURN(b.eps, Tensor::empty(Shape{b.count, z.dim(1), h, w}, DType::kF32));
  GRASPRT_ASSIGN_OR_RETURN(b.context,
                           Tensor::empty(Shape{b.count, ctx.dim(1), ctx.dim(2)}, DType::kF32));
  if (uncond && (uncond->shape() != ctx.shape() || uncond->dtype() != DType::kF32)) {
    return make_error(ErrorCode::kShapeMismatch, "unconditional context " + uncond->describe() +
                                                     " differs from the context " + ctx.describe());
  }
  const auto nc = static_cast<size_t>(ctx.numel());
  const float* text = ctx.data<float>();
  const float* none = uncond ? uncond->data<float>() : nullptr;
  // diffusers' orders: text CFG [uncond, text]; pix2pix [text, uncond, uncond].
  if (mode == CfgMode::kNone) put_batch(b.context, 0, text, nc);
  if (mode == CfgMode::kText) {
    put_batch(b.context, 0, none, nc);
    put_batch(b.context, 1, text, nc);
  }
  if (mode == CfgMode::kPix2Pix) {
    put_batch(b.context, 0, text, nc);
    put_batch(b.context, 1, none, nc);
    put_batch(b.context, 2, none, nc);
  }
  // The condition channels are constant over the run: written once. The
  // pix2pix "no image" branch has zeros there.
  const int64_t cz = z.dim(1), plane = h * w;
  const bool has_cond = cond.defined() && cond.numel() > 0;
  float* s = b.sample.data<float>();
  for (int k = 0; k < b.count; ++k) {
    float* cdst = s + (k * in_channels + cz) * plane;
    const size_t nco = static_cast<size_t>((in_channels - cz) * plane);
    if (!has_cond) continue;
    if (mode == CfgMode::kPix2Pix && k == 2) {
      std::memset(cdst, 0, nco * sizeof(float));
    } else {
      std::memcpy(cdst, cond.data<float>(), nco * sizeof(float));
    }
  }
  return b;
}

void put_latent(Branches& b, const Tensor& z, int in_channels) {
  const auto n = static_cast<size_t>(z.numel());
  for (int k = 0; k < b.count; ++k)
    std::memcpy(
        b.sample.data<float>() + static_cast<int64_t>(k) * in_channels * z.dim(2) * z.dim(3),
        z.data<float>(), n * sizeof(float));
}

std::string step_name(int i, const char* what) {
  return "step." + std::to_string(i) + "." + what;
}

Status dump_guided(DumpSink& d, int i, const GuidanceGrad& gg, const Tensor& z) {
  GRASPRT_RETURN_IF_ERROR(d.offer(step_name(i, "grad"), gg.grad));
  GRASPRT_ASSIGN_OR_RETURN(Tensor loss, Tensor::empty(Shape{3}, DType::kF64));
  loss.data<double>()[0] = gg.loss.loss;
  loss.data<double>()[1] = gg.loss.text_loss;
  loss.data<double>()[2] = gg.loss.image_loss;
  GRASPRT_RETURN_IF_ERROR(d.offer(step_name(i, "loss"), loss));
  GRASPRT_RETURN_IF_ERROR(d.offer(step_name(i, "cross_map"), gg.cross_map));
  GRASPRT_RETURN_IF_ERROR(d.offer(step_name(i, "self_map"), gg.self_map));
  return d.offer(step_name(i, "guided_latent"), z);
}

}  // namespace

std::vector<std::string> ddim_dump_names(int steps, const GuidanceSpec* g) {
  std::vector<std::string> names;
  for (int i = 0; i < steps; ++i) {
    if (g && std::find(g->steps.begin(), g->steps.end(), i) != g->steps.end()) {
      for (const char* w : {"grad", "loss", "cross_map", "self_map", "guided_latent"})
        names.push_back(step_name(i, w));
    }
    names.push_back(step_name(i, "noise_pred"));
    names.push_back(step_name(i, "latent"));
  }
  return names;
}

Result<Tensor> ddim_run(const UNet2DConditionModel& unet, const DdimScheduler& sched,
                        const Tensor& z0, const Tensor& cond, const Tensor& context,
                        const DdimRunOptions& opt, std::vector<Tensor>* trajectory,
                        std::vector<GuidedStepRecord>* records) {
  // Borrowing saves (GuidanceMemory's default) here too: with the recording
  // pass in one huge-page region its recording step is no dearer than a
  // copying one, and its planned steps are faster (docs/diffusion.md
  // "Session 7").
  DdimMemory memory;
  return ddim_run(unet, sched, z0, cond, context, opt, memory, trajectory, records);
}

Result<Tensor> ddim_run(const UNet2DConditionModel& unet, const DdimScheduler& sched,
                        const Tensor& z0, const Tensor& cond, const Tensor& context,
                        const DdimRunOptions& opt, DdimMemory& mem, std::vector<Tensor>* trajectory,
                        std::vector<GuidedStepRecord>* records) {
  const bool has_cond = cond.defined() && cond.numel() > 0;
  GRASPRT_ASSIGN_OR_RETURN(CfgMode mode, cfg_mode(opt, has_cond));
  const int in_channels = unet.config().in_channels;
  if (z0.rank() != 4 || z0.dim(0) != 1 || context.rank() != 3 || context.dim(0) != 1 ||
      in_channels != z0.dim(1) + (has_cond ? cond.dim(1) : 0) ||
      (has_cond && (cond.dim(2) != z0.dim(2) || cond.dim(3) != z0.dim(3)))) {
    return make_error(ErrorCode::kShapeMismatch,
                      "DDIM run: latent " + z0.describe() + ", condition " + cond.describe() +
                          " and context " + context.describe() +
                          " do not fit a batch-1 U-Net with " + std::to_string(in_channels) +
                          " input channels");
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor z, z0.clone());
  const auto n = static_cast<size_t>(z.numel());
  std::vector<float> noise(opt.eta > 0 ? n : 0);
  GRASPRT_ASSIGN_OR_RETURN(Branches br,
                           make_branches(mode, z, cond, context, opt.uncond_context, in_channels));
  UNetMemory& memory = mem.unet;
  GuidanceMemory& guided = mem.guided;
  const int steps = sched.num_inference_steps();
  for (int i = 0; i < steps; ++i) {
    const int t = sched.timesteps()[static_cast<size_t>(i)];
    const GuidanceSpec* g = opt.guidance;
    if (g && std::find(g->steps.begin(), g->steps.end(), i) != g->steps.end()) {
      GuidanceGrad& gg = mem.guided_step;
      GRASPRT_RETURN_IF_ERROR(attention_guidance_grad(unet, guided, z, cond, t, context, *g, gg));
      const double alpha = guidance_step_size(i, steps, g->alpha_scale);
      float* zp = z.data<float>();
      const float* gp = gg.grad.data<float>();
      const auto a = static_cast<float>(alpha);
      for (size_t k = 0; k < n; ++k) zp[k] -= a * gp[k];
      if (opt.dump) GRASPRT_RETURN_IF_ERROR(dump_guided(*opt.dump, i, gg, z));
      if (records) {
        GuidedStepRecord r{i, t, alpha, gg.loss, Tensor(), Tensor(), Tensor()};
        GRASPRT_ASSIGN_OR_RETURN(r.grad, gg.grad.clone());
        GRASPRT_ASSIGN_OR_RETURN(r.cross_map, gg.cross_map.clone());
        GRASPRT_ASSIGN_OR_RETURN(r.self_map, gg.self_map.clone());
        records->push_back(std::move(r));
      }
    }
    put_latent(br, z, in_channels);
    GRASPRT_RETURN_IF_ERROR(unet.forward(br.sample, t, br.context, memory, br.eps));
    const float* e = br.eps.data<float>();
    std::span<float> e0(br.eps.data<float>(), n);
    if (mode == CfgMode::kText) {
      GRASPRT_RETURN_IF_ERROR(combine_text_guidance({e, n}, {e + n, n}, opt.guidance_scale, e0));
    } else if (mode == CfgMode::kPix2Pix) {
      GRASPRT_RETURN_IF_ERROR(combine_pix2pix_guidance(
          {e, n}, {e + n, n}, {e + 2 * n, n}, opt.guidance_scale, opt.image_guidance_scale, e0));
    }
    if (opt.eta > 0) DdimScheduler::fill_step_noise(opt.noise_seed, i, noise);
    std::span<float> zs(z.data<float>(), n);
    if (opt.dump) {
      GRASPRT_ASSIGN_OR_RETURN(Tensor e_used, br.eps.narrow(0, 0, 1));
      GRASPRT_RETURN_IF_ERROR(opt.dump->offer(step_name(i, "noise_pred"), e_used));
    }
    GRASPRT_RETURN_IF_ERROR(sched.step({br.eps.data<float>(), n}, t, zs, zs, opt.eta, noise));
    if (opt.dump) GRASPRT_RETURN_IF_ERROR(opt.dump->offer(step_name(i, "latent"), z));
    if (trajectory) {
      GRASPRT_ASSIGN_OR_RETURN(Tensor snap, z.clone());
      trajectory->push_back(std::move(snap));
    }
  }
  return z;
}

}  // namespace grasprt::diffusion

// GraspControl's attention-guided latent update (shared/spec/graspcontrol.md
// section 3) on the U-Net: the text-conditional pass with the tape on,
// stopped after the last 16x16 attention layer; cross- (attn2) and self-
// (attn1) attention probabilities of those layers averaged over heads and
// layers; the attention loss (attention_loss.hpp); its gradient w.r.t. the
// noisy latent z through the taped pass.
//
// z: (1, C_latent, h, w) f32; cond: (1, in_channels - C_latent, h, w) or an
// undefined Tensor when in_channels == C_latent; context (1, n, D).
// Errors: kInvalidArgument when the U-Net has no attention layer with a
// grid x grid query grid at this latent size; the loss's own errors.
#pragma once

#include <vector>

#include "models/diffusion/attention_loss.hpp"
#include "models/diffusion/unet2d_condition.hpp"

namespace grasprt::diffusion {

struct GuidanceSpec {
  std::vector<int> key_tokens;    // indices into the n-token context, in [1, n-2]
  std::vector<int> corner_cells;  // cells of the grid x grid query grid, row-major
  AttentionLossOptions loss;
  std::vector<int> steps = {0, 10, 20};  // DDIM step indices that get an update
  double alpha_scale = 20.0;             // alpha_i = scale * sqrt(linspace(1, .5, N)[i])
};

struct GuidanceGrad {
  AttentionLossValue loss;
  Tensor grad;                 // dL/dz, shape of z
  Tensor cross_map, self_map;  // A (1, P, n) and SA (1, P, P): the maps the loss read
  int cross_layers = 0, self_layers = 0;
};

// Reusable memory of repeated guided passes: the planned activations of the
// taped pass and its loss, the tape (saved tensors and gradient plan), the
// capture list, the loss's scratch and the gradient. After the first step at
// a latent size, a step into a reused GuidanceGrad (the out-parameter
// overload) allocates nothing (tests/models/test_planned_memory.cpp).
struct GuidanceMemory {
  // The tape keeps views of the pass's buffers instead of copying what the
  // VJPs read (Tape::set_borrow_saves): planned steps are ~10% faster at the
  // 16x16 U-Net, for a bigger plan (8.5 vs 5.3 MiB there). Until session 7
  // the recording step cost ~3x more this way (every saved buffer a fresh
  // run of 4-KiB page faults); with the recording in one huge-page region
  // (activation_plan.hpp) it costs about a copying one, so the one-shot
  // ddim_run borrows too. Same gradients either way.
  bool borrow_saves = true;
  UNetMemory unet;
  Tape tape;
  AttentionCapture capture;
  GridAttentionLayers layers;
  int64_t layers_hw = -1;  // latent size `layers` was derived for
  int layers_grid = -1;
  AttentionLossScratch loss_scratch;
  Tensor grad;
};

// The sample the U-Net sees: [z, cond] on channels (z alone without cond).
Result<Tensor> unet_sample(const Tensor& z, const Tensor& cond);

// Unplanned: activations allocated per op.
Result<GuidanceGrad> attention_guidance_grad(const UNet2DConditionModel& unet, Tape& tape,
                                             const Tensor& z, const Tensor& cond, double t,
                                             const Tensor& context, const GuidanceSpec& spec);
// Planned: bit-identical to the above. The result's grad is memory.grad and
// its maps are views into memory's plan: valid until the next call.
Result<GuidanceGrad> attention_guidance_grad(const UNet2DConditionModel& unet,
                                             GuidanceMemory& memory, const Tensor& z,
                                             const Tensor& cond, double t, const Tensor& context,
                                             const GuidanceSpec& spec);
// The same into `out`: reusing one `out` across steps, a warmed-up step
// makes no heap allocation (the loss value's vectors keep their capacity).
Status attention_guidance_grad(const UNet2DConditionModel& unet, GuidanceMemory& memory,
                               const Tensor& z, const Tensor& cond, double t, const Tensor& context,
                               const GuidanceSpec& spec, GuidanceGrad& out);

}  // namespace grasprt::diffusion

#include "models/diffusion/attention_guidance.hpp"

#include "engine/threads.hpp"
#include "kernels/autodiff.hpp"
#include "kernels/concat.hpp"
#include "models/diffusion/taped_layers.hpp"

namespace grasprt::diffusion {
namespace ad = kernels::ad;

Result<Tensor> unet_sample(const Tensor& z, const Tensor& cond) {
  if (!cond.defined() || cond.numel() == 0) return z;
  GRASPRT_ASSIGN_OR_RETURN(Tensor y, layers::buffer(nullptr, Shape{z.dim(0), z.dim(1) + cond.dim(1),
                                                                   z.dim(2), z.dim(3)}));
  const Tensor xs[2] = {z, cond};
  GRASPRT_RETURN_IF_ERROR(kernels::concat_channels(xs, y));
  return y;
}

namespace {

// Below this many floats an elementwise loop stays on the caller (a region
// costs ~1 us; 16K floats take a few).
constexpr int64_t kElementGrain = 16384;

// Head-weighted mean of the captured maps [first, first + count) into a
// buffer of the pass: a value the loss reads, computed off the tape (the
// gradient enters each captured map directly, inject_cotangent below).
// Same float operations, in the same order, as a chain of scale and add ops.
Result<Tensor> mean_maps(ActivationPlan* plan, const AttentionCapture& cap, size_t first,
                         size_t count) {
  int total = 0;
  for (size_t i = first; i < first + count; ++i) total += cap.heads[i];
  GRASPRT_ASSIGN_OR_RETURN(Tensor acc, layers::buffer(plan, cap.maps[first].value.shape()));
  float* a = acc.data<float>();
  const int64_t n = acc.numel();
  for (size_t i = first; i < first + count; ++i) {
    const Tensor& m = cap.maps[i].value;
    if (m.shape() != acc.shape())
      return make_error(ErrorCode::kInternal, "attention guidance: captured maps " +
                                                  m.shape().to_string() + " and " +
                                                  acc.shape().to_string() + " differ");
  }
  // Elementwise, maps in order per element: any split gives the same bits.
  parallel_for(
      n,
      [&](int64_t b, int64_t e) {
        for (size_t i = first; i < first + count; ++i) {
          const float c = static_cast<float>(double(cap.heads[i]) / total);
          const float* p = cap.maps[i].value.data<float>();
          if (i == first) {
            for (int64_t k = b; k < e; ++k) a[k] = c * p[k];
          } else {
            for (int64_t k = b; k < e; ++k) a[k] = a[k] + c * p[k];
          }
        }
      },
      kElementGrain);
  return acc;
}

// A node whose VJP hands the captured map P the fixed cotangent c * w (w =
// dL/dA or dL/dSA from attention_loss, c = the map's weight in the mean),
// times the incoming scalar gradient: the backward root is the sum of these
// nodes' outputs, so the tape computes dL/dz = sum over maps of
// (dP/dz)^T c w. The node's scalar value is not a loss and is never read
// (0); the loss values come from attention_loss. This replaces the taped
// mean (scale + add per map), mul, reshape and reduce and their VJPs.
// params: 0 = c; saved: 0 = w (borrowed: the pass's buffer).
Status inject_bwd(BackwardContext& ctx) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dp, ctx.grad_input(0));
  const float g = ctx.grad_output(0).data<float>()[0];
  const auto c = static_cast<float>(ctx.param(0));
  const float* w = ctx.saved(0).data<float>();
  float* d = dp.data<float>();
  parallel_for(
      dp.numel(),
      [&](int64_t b, int64_t e) {
        for (int64_t k = b; k < e; ++k) d[k] = c * (g * w[k]);
      },
      kElementGrain);
  return Status::ok();
}

Result<Var> inject_cotangent(Tape& tape, ActivationPlan* plan, const Var& map, double c,
                             const Tensor& w) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor out, layers::buffer(plan, Shape{1}));
  out.data<float>()[0] = 0.0f;
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record("inject_cotangent", inject_bwd, {&map}, {&y})) {
    n->params[0] = c;
    GRASPRT_RETURN_IF_ERROR(tape.save_borrowed(n, w));
  }
  return y;
}

// The backward root: the sum of one injection per captured map.
Result<Var> injection_root(Tape& tape, ActivationPlan* plan, const AttentionCapture& cap, size_t nc,
                           const Tensor& dA, const Tensor& dSA) {
  int heads_c = 0, heads_s = 0;
  for (size_t i = 0; i < cap.maps.size(); ++i) (i < nc ? heads_c : heads_s) += cap.heads[i];
  Var root;
  for (size_t i = 0; i < cap.maps.size(); ++i) {
    const double c = double(cap.heads[i]) / (i < nc ? heads_c : heads_s);
    GRASPRT_ASSIGN_OR_RETURN(Var s,
                             inject_cotangent(tape, plan, cap.maps[i], c, i < nc ? dA : dSA));
    if (i == 0) {
      root = s;
    } else {
      GRASPRT_ASSIGN_OR_RETURN(Tensor rb, layers::buffer(plan, Shape{1}));
      GRASPRT_ASSIGN_OR_RETURN(root, ad::binary(tape, kernels::BinaryOp::kAdd, root, s, rb));
    }
  }
  return root;
}

// The shared body: `memory` null is the unplanned path (fresh tape state is
// the caller's `tape`, per-op allocations).
Status guidance_pass(const UNet2DConditionModel& unet, Tape& tape, AttentionCapture& cap,
                     const GridAttentionLayers& gl, UNetMemory* memory, Tensor* grad_out,
                     const Tensor& z, const Tensor& cond, double t, const Tensor& context,
                     const GuidanceSpec& spec, bool borrow_saves, AttentionLossScratch& scratch,
                     GuidanceGrad& g) {
  ActivationPlan* plan = memory ? &memory->plan : nullptr;
  tape.set_recording(true);
  // Every buffer of the pass is written once and lives to the end of the
  // pass (planned, or allocated per op): the tape may keep views of them.
  tape.set_borrow_saves(borrow_saves);
  tape.begin();
  const Var zv = tape.input(z);
  Var sample = zv;
  if (cond.defined() && cond.numel() > 0) {
    GRASPRT_ASSIGN_OR_RETURN(sample, layers::concat2(tape, plan, zv, Var::constant(cond)));
  }
  GRASPRT_RETURN_IF_ERROR(unet.forward(tape, sample, t, context, &cap, memory).status());
  if (cap.found != static_cast<int>(cap.names.size())) {
    return make_error(ErrorCode::kInternal, "attention guidance: captured " +
                                                std::to_string(cap.found) + " of " +
                                                std::to_string(cap.names.size()) + " layers");
  }
  const size_t nc = gl.cross_attention.size(), ns = gl.self_attention.size();
  GRASPRT_ASSIGN_OR_RETURN(Tensor A, mean_maps(plan, cap, 0, nc));
  GRASPRT_ASSIGN_OR_RETURN(Tensor SA, mean_maps(plan, cap, nc, ns));
  const int n = static_cast<int>(A.dim(2));
  GRASPRT_ASSIGN_OR_RETURN(Tensor dA, layers::buffer(plan, A.shape()));
  GRASPRT_ASSIGN_OR_RETURN(Tensor dSA, layers::buffer(plan, SA.shape()));
  g.cross_layers = static_cast<int>(nc);
  g.self_layers = static_cast<int>(ns);
  g.cross_map = A;
  g.self_map = SA;
  GRASPRT_RETURN_IF_ERROR(attention_loss(
      {A.data<float>(), static_cast<size_t>(A.numel())}, n,
      {SA.data<float>(), static_cast<size_t>(SA.numel())}, spec.key_tokens, spec.corner_cells,
      spec.loss, {dA.data<float>(), static_cast<size_t>(dA.numel())},
      {dSA.data<float>(), static_cast<size_t>(dSA.numel())}, scratch, g.loss));
  GRASPRT_ASSIGN_OR_RETURN(Var total, injection_root(tape, plan, cap, nc, dA, dSA));
  if (grad_out) {
    g.grad = *grad_out;
  } else {
    GRASPRT_ASSIGN_OR_RETURN(g.grad, layers::buffer(nullptr, z.shape()));
  }
  return tape.backward(total, {&zv, 1}, {&g.grad, 1});
}

Status check_guidance_inputs(const GridAttentionLayers& gl, const Tensor& z, int grid) {
  if (gl.cross_attention.empty()) {
    return make_error(ErrorCode::kInvalidArgument,
                      "attention guidance: the U-Net has no attention layer with a " +
                          std::to_string(grid) + "x" + std::to_string(grid) +
                          " query grid at latent size " + std::to_string(z.dim(2)));
  }
  if (z.dim(0) != 1) {
    return make_error(ErrorCode::kShapeMismatch,
                      "attention guidance: batch 1 expected, got " + z.shape().to_string());
  }
  return Status::ok();
}

void set_capture_names(AttentionCapture& cap, const GridAttentionLayers& gl) {
  cap.names = gl.cross_attention;
  cap.names.insert(cap.names.end(), gl.self_attention.begin(), gl.self_attention.end());
  cap.stop_after_last = true;
}

}  // namespace

Result<GuidanceGrad> attention_guidance_grad(const UNet2DConditionModel& unet, Tape& tape,
                                             const Tensor& z, const Tensor& cond, double t,
                                             const Tensor& context, const GuidanceSpec& spec) {
  const int grid = spec.loss.grid;
  const GridAttentionLayers gl =
      unet_grid_attention_layers(unet.config(), static_cast<int>(z.dim(2)), grid);
  GRASPRT_RETURN_IF_ERROR(check_guidance_inputs(gl, z, grid));
  AttentionCapture cap;
  set_capture_names(cap, gl);
  AttentionLossScratch scratch;
  GuidanceGrad g;
  GRASPRT_RETURN_IF_ERROR(guidance_pass(unet, tape, cap, gl, nullptr, nullptr, z, cond, t, context,
                                        spec, false, scratch, g));
  return g;
}

Result<GuidanceGrad> attention_guidance_grad(const UNet2DConditionModel& unet,
                                             GuidanceMemory& memory, const Tensor& z,
                                             const Tensor& cond, double t, const Tensor& context,
                                             const GuidanceSpec& spec) {
  GuidanceGrad g;
  GRASPRT_RETURN_IF_ERROR(attention_guidance_grad(unet, memory, z, cond, t, context, spec, g));
  return g;
}

Status attention_guidance_grad(const UNet2DConditionModel& unet, GuidanceMemory& memory,
                               const Tensor& z, const Tensor& cond, double t, const Tensor& context,
                               const GuidanceSpec& spec, GuidanceGrad& out) {
  const int grid = spec.loss.grid;
  if (memory.layers_hw != z.dim(2) || memory.layers_grid != grid) {
    memory.layers = unet_grid_attention_layers(unet.config(), static_cast<int>(z.dim(2)), grid);
    memory.layers_hw = z.dim(2);
    memory.layers_grid = grid;
    set_capture_names(memory.capture, memory.layers);
  }
  GRASPRT_RETURN_IF_ERROR(check_guidance_inputs(memory.layers, z, grid));
  if (memory.grad.shape() != z.shape() || !memory.grad.defined() || memory.grad.numel() == 0) {
    GRASPRT_ASSIGN_OR_RETURN(memory.grad, Tensor::empty(z.shape(), DType::kF32));
  }
  const bool has_cond = cond.defined() && cond.numel() > 0;
  const Shape sample{z.dim(0), z.dim(1) + (has_cond ? cond.dim(1) : 0), z.dim(2), z.dim(3)};
  UNet2DConditionModel::PlanKey key{};
  // The saving mode changes buffer lifetimes: it is part of the plan's key.
  const size_t nk = UNet2DConditionModel::plan_key(
      sample, context.shape(),
      2 * static_cast<int64_t>(memory.capture.names.size()) + (memory.borrow_saves ? 1 : 0), key);
  GRASPRT_RETURN_IF_ERROR(memory.unet.plan.begin({key.data(), nk}));
  const Status st =
      guidance_pass(unet, memory.tape, memory.capture, memory.layers, &memory.unet, &memory.grad, z,
                    cond, t, context, spec, memory.borrow_saves, memory.loss_scratch, out);
  if (!st.is_ok()) return st;
  // The tape's nodes hold views of the pass's buffers; they end with the pass.
  memory.tape.begin();
  return memory.unet.plan.end();
}

}  // namespace grasprt::diffusion

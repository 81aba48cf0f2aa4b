#include "models/diffusion/attention_guidance.hpp"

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

// Head-weighted mean of the captured maps [first, first + count).
Result<Var> mean_maps(Tape& tape, ActivationPlan* plan, const AttentionCapture& cap, size_t first,
                      size_t count) {
  int total = 0;
  for (size_t i = first; i < first + count; ++i) total += cap.heads[i];
  Var acc;
  for (size_t i = first; i < first + count; ++i) {
    GRASPRT_ASSIGN_OR_RETURN(Tensor sb, layers::buffer(plan, cap.maps[i].value.shape()));
    GRASPRT_ASSIGN_OR_RETURN(Var s, ad::scale(tape, cap.maps[i], double(cap.heads[i]) / total, sb));
    if (i == first) {
      acc = s;
    } else {
      GRASPRT_ASSIGN_OR_RETURN(Tensor ab, layers::buffer(plan, s.value.shape()));
      GRASPRT_ASSIGN_OR_RETURN(acc, ad::binary(tape, kernels::BinaryOp::kAdd, acc, s, ab));
    }
  }
  return acc;
}

// sum(x * w) for a constant w (the loss's gradient on the maps), so the tape
// backpropagates exactly dL/dmaps from one scalar.
Result<Var> dot_const(Tape& tape, ActivationPlan* plan, const Var& x, const Tensor& w) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor mb, layers::buffer(plan, x.value.shape()));
  GRASPRT_ASSIGN_OR_RETURN(Var m,
                           ad::binary(tape, kernels::BinaryOp::kMul, x, Var::constant(w), mb));
  GRASPRT_ASSIGN_OR_RETURN(Var flat, ad::reshape(tape, m, Shape{m.value.numel()}));
  GRASPRT_ASSIGN_OR_RETURN(Tensor rb, layers::buffer(plan, Shape{1}));
  return ad::reduce(tape, kernels::ReduceOp::kSum, flat, 0, rb);
}

// The shared body: `memory` null is the unplanned path (fresh tape state is
// the caller's `tape`, per-op allocations).
Result<GuidanceGrad> guidance_pass(const UNet2DConditionModel& unet, Tape& tape,
                                   AttentionCapture& cap, const GridAttentionLayers& gl,
                                   UNetMemory* memory, Tensor* grad_out, const Tensor& z,
                                   const Tensor& cond, double t, const Tensor& context,
                                   const GuidanceSpec& spec) {
  ActivationPlan* plan = memory ? &memory->plan : nullptr;
  tape.set_recording(true);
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
  GRASPRT_ASSIGN_OR_RETURN(Var A, mean_maps(tape, plan, cap, 0, nc));
  GRASPRT_ASSIGN_OR_RETURN(Var SA, mean_maps(tape, plan, cap, nc, ns));
  const int n = static_cast<int>(A.value.dim(2));
  GRASPRT_ASSIGN_OR_RETURN(Tensor dA, layers::buffer(plan, A.value.shape()));
  GRASPRT_ASSIGN_OR_RETURN(Tensor dSA, layers::buffer(plan, SA.value.shape()));
  GuidanceGrad g;
  g.cross_layers = static_cast<int>(nc);
  g.self_layers = static_cast<int>(ns);
  g.cross_map = A.value;
  g.self_map = SA.value;
  GRASPRT_ASSIGN_OR_RETURN(
      g.loss, attention_loss({A.value.data<float>(), static_cast<size_t>(A.value.numel())}, n,
                             {SA.value.data<float>(), static_cast<size_t>(SA.value.numel())},
                             spec.key_tokens, spec.corner_cells, spec.loss,
                             {dA.data<float>(), static_cast<size_t>(dA.numel())},
                             {dSA.data<float>(), static_cast<size_t>(dSA.numel())}));
  GRASPRT_ASSIGN_OR_RETURN(Var l1, dot_const(tape, plan, A, dA));
  GRASPRT_ASSIGN_OR_RETURN(Var l2, dot_const(tape, plan, SA, dSA));
  GRASPRT_ASSIGN_OR_RETURN(Tensor lb, layers::buffer(plan, Shape{1}));
  GRASPRT_ASSIGN_OR_RETURN(Var total, ad::binary(tape, kernels::BinaryOp::kAdd, l1, l2, lb));
  if (grad_out) {
    g.grad = *grad_out;
  } else {
    GRASPRT_ASSIGN_OR_RETURN(g.grad, layers::buffer(nullptr, z.shape()));
  }
  GRASPRT_RETURN_IF_ERROR(tape.backward(total, {&zv, 1}, {&g.grad, 1}));
  return g;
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
  return guidance_pass(unet, tape, cap, gl, nullptr, nullptr, z, cond, t, context, spec);
}

Result<GuidanceGrad> attention_guidance_grad(const UNet2DConditionModel& unet,
                                             GuidanceMemory& memory, const Tensor& z,
                                             const Tensor& cond, double t, const Tensor& context,
                                             const GuidanceSpec& spec) {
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
  const size_t nk = UNet2DConditionModel::plan_key(
      sample, context.shape(), static_cast<int64_t>(memory.capture.names.size()), key);
  GRASPRT_RETURN_IF_ERROR(memory.unet.plan.begin({key.data(), nk}));
  auto g = guidance_pass(unet, memory.tape, memory.capture, memory.layers, &memory.unet,
                         &memory.grad, z, cond, t, context, spec);
  if (!g) return g.status();
  // The tape's nodes hold views of the pass's buffers; they end with the pass.
  memory.tape.begin();
  GRASPRT_RETURN_IF_ERROR(memory.unet.plan.end());
  return g;
}

}  // namespace grasprt::diffusion

#include "models/diffusion/taped_layers.hpp"

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstring>

#include "engine/threads.hpp"
#include "kernels/concat.hpp"
#include "kernels/resample.hpp"

namespace grasprt::diffusion::layers {
namespace {

// The node's params are doubles; a layer's address travels as their bits
// (copied, never computed with) so the VJP finds the packed weights.
double ptr_param(const void* p) {
  return std::bit_cast<double>(reinterpret_cast<uintptr_t>(p));
}
template <typename T>
const T* param_ptr(const BackwardContext& c, int i) {
  return reinterpret_cast<const T*>(std::bit_cast<uintptr_t>(c.param(i)));
}

// params[1] of conv / linear / concat nodes: the ActivationPlan (or null).
ScratchArena* node_scratch(const BackwardContext& c) {
  return scratch(const_cast<ActivationPlan*>(param_ptr<ActivationPlan>(c, 1)));
}
Status conv_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  return param_ptr<kernels::Conv>(c, 0)->vjp_input(c.grad_output(0), dx, node_scratch(c));
}
Status linear_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  return param_ptr<kernels::Linear>(c, 0)->vjp_input(c.grad_output(0), dx, node_scratch(c));
}
// saved: 0 = a (shape only), 1 = b (shape only). An unwanted part's
// gradient goes to scratch (the plan's arena, or a temporary).
Status concat_bwd(BackwardContext& c) {
  Tensor parts[2];
  ScratchArena* arena = node_scratch(c);
  for (int i = 0; i < 2; ++i) {
    if (c.wants(i)) {
      GRASPRT_ASSIGN_OR_RETURN(parts[i], c.grad_input(i));
    } else if (arena != nullptr) {
      const Shape& s = c.saved(i).shape();
      std::byte* p = arena->take(static_cast<size_t>(s.numel()) * sizeof(float));
      if (p == nullptr)
        return make_error(ErrorCode::kOutOfMemory, "concat VJP: activation scratch too small");
      parts[i] = Tensor::borrow(static_cast<void*>(p), s, DType::kF32);
    } else {
      GRASPRT_ASSIGN_OR_RETURN(parts[i], buffer(nullptr, c.saved(i).shape()));
    }
  }
  return kernels::concat_channels_vjp(c.grad_output(0), parts);
}
Status upsample_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  return kernels::upsample_nearest2x_vjp(c.grad_output(0), dx);
}

}  // namespace

// y[n, j, i] = x[n, i, j] for x (N, R, C) viewed as planes. Rows in blocks of
// kTransposeBlock so that the strided writes of a block stay within a few
// cache lines per column; below kTransposeGrain elements per thread the
// copy runs inline (a parallel region costs more than a 16x16 U-Net
// layout change: 8192 elements).
void transpose_planes(const float* x, float* y, int64_t n, int64_t rows, int64_t cols) {
  constexpr int64_t kTransposeBlock = 16;
  const int64_t row_blocks = (rows + kTransposeBlock - 1) / kTransposeBlock;
  const int64_t grain =
      std::max<int64_t>(1, kTransposeGrain / std::max<int64_t>(1, kTransposeBlock * cols));
  parallel_for(
      n * row_blocks,
      [&](int64_t lo, int64_t hi) {
        for (int64_t w = lo; w < hi; ++w) {
          const int64_t b = w / row_blocks, r0 = (w % row_blocks) * kTransposeBlock;
          const int64_t r1 = std::min(rows, r0 + kTransposeBlock);
          const float* src = x + b * rows * cols;
          float* dst = y + b * rows * cols;
          for (int64_t q0 = 0; q0 < cols; q0 += kTransposeBlock) {
            const int64_t q1 = std::min(cols, q0 + kTransposeBlock);
            for (int64_t r = r0; r < r1; ++r)
              for (int64_t q = q0; q < q1; ++q) dst[q * rows + r] = src[r * cols + q];
          }
        }
      },
      grain);
}

namespace {
// params: 0 = n, 1 = rows, 2 = cols of the forward's input planes
Status transpose_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  const auto n = static_cast<int64_t>(c.param(0)), r = static_cast<int64_t>(c.param(1)),
             q = static_cast<int64_t>(c.param(2));
  transpose_planes(c.grad_output(0).data<float>(), dx.data<float>(), n, q, r);
  return Status::ok();
}

Result<Var> transpose(Tape& tape, ActivationPlan* plan, const Var& x, int64_t n, int64_t rows,
                      int64_t cols, const Shape& out_shape) {
  if (!x.value.is_contiguous() || x.value.dtype() != DType::kF32 ||
      x.value.numel() != n * rows * cols) {
    return make_error(ErrorCode::kShapeMismatch,
                      "layout change: expected a contiguous f32 tensor of " +
                          std::to_string(n * rows * cols) + " elements, got " + x.value.describe());
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor out, buffer(plan, out_shape));
  transpose_planes(x.value.data<float>(), out.data<float>(), n, rows, cols);
  Var y = Var::constant(out);
  if (TapeNode* node = tape.record("transpose", transpose_bwd, {&x}, {&y})) {
    node->params[0] = static_cast<double>(n);
    node->params[1] = static_cast<double>(rows);
    node->params[2] = static_cast<double>(cols);
  }
  return y;
}

}  // namespace

Result<Tensor> buffer(ActivationPlan* plan, const Shape& shape) {
  if (plan) return plan->buffer(shape);
  return Tensor::empty(shape, DType::kF32);
}

Result<Var> conv(Tape& tape, ActivationPlan* plan, const kernels::Conv& layer, const Var& x) {
  GRASPRT_ASSIGN_OR_RETURN(Shape os, layer.output_shape(x.value.shape()));
  GRASPRT_ASSIGN_OR_RETURN(Tensor out, buffer(plan, os));
  GRASPRT_RETURN_IF_ERROR(layer.forward(x.value, out, scratch(plan)));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record("conv", conv_bwd, {&x}, {&y})) {
    n->params[0] = ptr_param(&layer);
    n->params[1] = ptr_param(plan);
  }
  return y;
}

Result<Var> linear(Tape& tape, ActivationPlan* plan, const kernels::Linear& layer, const Var& x) {
  Shape os = x.value.shape();
  if (os.rank() < 1) return make_error(ErrorCode::kShapeMismatch, "linear: scalar input");
  os[os.rank() - 1] = layer.out_features();
  GRASPRT_ASSIGN_OR_RETURN(Tensor out, buffer(plan, os));
  GRASPRT_RETURN_IF_ERROR(layer.forward(x.value, out, scratch(plan)));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record("linear", linear_bwd, {&x}, {&y})) {
    n->params[0] = ptr_param(&layer);
    n->params[1] = ptr_param(plan);
  }
  return y;
}

Result<Var> concat2(Tape& tape, ActivationPlan* plan, const Var& a, const Var& b) {
  Shape os = a.value.shape();
  if (os.rank() < 2 || b.value.rank() != os.rank()) {
    return make_error(ErrorCode::kShapeMismatch,
                      "concat: " + a.value.describe() + " and " + b.value.describe());
  }
  os[1] = a.value.dim(1) + b.value.dim(1);
  GRASPRT_ASSIGN_OR_RETURN(Tensor out, buffer(plan, os));
  const Tensor xs[2] = {a.value, b.value};
  GRASPRT_RETURN_IF_ERROR(kernels::concat_channels(xs, out));
  Var y = Var::constant(out);
  if (TapeNode* n = tape.record("concat", concat_bwd, {&a, &b}, {&y})) {
    n->params[1] = ptr_param(plan);
    GRASPRT_RETURN_IF_ERROR(tape.save_borrowed(n, a.value));
    GRASPRT_RETURN_IF_ERROR(tape.save_borrowed(n, b.value));
  }
  return y;
}

Result<Var> upsample2x(Tape& tape, ActivationPlan* plan, const Var& x) {
  Shape os = x.value.shape();
  if (os.rank() != 4)
    return make_error(ErrorCode::kShapeMismatch, "upsample: " + x.value.describe());
  os[2] *= 2;
  os[3] *= 2;
  GRASPRT_ASSIGN_OR_RETURN(Tensor out, buffer(plan, os));
  GRASPRT_RETURN_IF_ERROR(kernels::upsample_nearest2x(x.value, out));
  Var y = Var::constant(out);
  tape.record("upsample2x", upsample_bwd, {&x}, {&y});
  return y;
}

Result<Var> nchw_to_tokens(Tape& tape, ActivationPlan* plan, const Var& x) {
  if (x.value.rank() != 4) {
    return make_error(ErrorCode::kShapeMismatch, "nchw_to_tokens: " + x.value.describe());
  }
  const int64_t n = x.value.dim(0), c = x.value.dim(1), hw = x.value.dim(2) * x.value.dim(3);
  return transpose(tape, plan, x, n, c, hw, Shape{n, hw, c});
}

Result<Var> tokens_to_nchw(Tape& tape, ActivationPlan* plan, const Var& x, int64_t h, int64_t w) {
  if (x.value.rank() != 3 || x.value.dim(1) != h * w) {
    return make_error(ErrorCode::kShapeMismatch, "tokens_to_nchw: " + x.value.describe());
  }
  const int64_t n = x.value.dim(0), c = x.value.dim(2);
  return transpose(tape, plan, x, n, h * w, c, Shape{n, c, h, w});
}

}  // namespace grasprt::diffusion::layers

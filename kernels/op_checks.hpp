// Argument checks shared by the ops in kernels/ (internal): every op
// validates shapes and dtypes before touching memory and names the argument
// that is wrong.
#pragma once

#include <string>

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels::detail {

// `t` must be defined, contiguous, f32 or f64 and not read-only if written.
inline Status check_float(const char* op, const char* name, const Tensor& t, bool written = false) {
  if (!t.defined() || (t.numel() > 0 && t.raw() == nullptr))
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(op) + ": '" + name + "' is not defined");
  if (t.dtype() != DType::kF32 && t.dtype() != DType::kF64)
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(op) + ": '" + name + "' must be f32 or f64, got " + t.describe());
  if (!t.is_contiguous())
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(op) + ": '" + name + "' must be contiguous, got " + t.describe());
  if (written && t.read_only())
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(op) + ": output '" + name + "' is read-only");
  return Status::ok();
}

inline Status check_same_shape(const char* op, const char* a, const Tensor& ta, const char* b,
                               const Tensor& tb) {
  if (ta.shape() != tb.shape())
    return make_error(ErrorCode::kShapeMismatch,
                      std::string(op) + ": '" + b + "' has shape " + tb.shape().to_string() +
                          ", expected " + ta.shape().to_string() + " (shape of '" + a + "')");
  if (ta.dtype() != tb.dtype())
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(op) + ": '" + b + "' is " + std::string(dtype_name(tb.dtype())) +
                          " but '" + a + "' is " + std::string(dtype_name(ta.dtype())));
  return Status::ok();
}

inline Status check_shape(const char* op, const char* name, const Tensor& t, const Shape& want) {
  if (t.shape() != want)
    return make_error(ErrorCode::kShapeMismatch, std::string(op) + ": '" + name + "' has shape " +
                                                     t.shape().to_string() + ", expected " +
                                                     want.to_string());
  return Status::ok();
}

// Resolves the path; f64 tensors take the reference path whatever was asked.
inline Result<KernelPath> path_for(DType dtype, KernelPath requested) {
  if (dtype == DType::kF64) return KernelPath::kReference;
  return resolve_path(requested);
}

}  // namespace grasprt::kernels::detail

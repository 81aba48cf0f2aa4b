// Argument checks shared by the GEMM-family and conv ops (internal): each
// returns a Status whose message names the op, the argument and what is wrong.
#pragma once

#include <string>

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

// `t` is defined, contiguous and f32 (or f64 when `allow_f64`, i.e. on the
// reference path).
Status check_float_tensor(const Tensor& t, const char* op, const char* name, bool allow_f64);
// `t` has exactly `want`.
Status check_shape(const Tensor& t, const Shape& want, const char* op, const char* name);
// Both tensors have the same dtype.
Status check_same_dtype(const Tensor& a, const Tensor& b, const char* op, const char* a_name,
                        const char* b_name);

}  // namespace grasprt::kernels

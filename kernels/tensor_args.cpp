#include "kernels/tensor_args.hpp"

namespace grasprt::kernels {

Status check_float_tensor(const Tensor& t, const char* op, const char* name, bool allow_f64) {
  // Built only on failure: the check runs on every kernel call, which must not allocate.
  const auto what = [&] { return std::string(op) + ": " + name; };
  if (!t.defined() || (t.raw() == nullptr && t.numel() > 0))
    return make_error(ErrorCode::kInvalidArgument, what() + " is undefined");
  if (t.dtype() != DType::kF32 && !(allow_f64 && t.dtype() == DType::kF64))
    return make_error(ErrorCode::kUnsupported,
                      what() + " has dtype " + std::string(dtype_name(t.dtype())) +
                          (allow_f64 ? ", expected f32 or f64" : ", expected f32"));
  if (!t.is_contiguous())
    return make_error(ErrorCode::kInvalidArgument, what() + " must be contiguous");
  return Status::ok();
}

Status check_shape(const Tensor& t, const Shape& want, const char* op, const char* name) {
  if (!(t.shape() == want))
    return make_error(ErrorCode::kShapeMismatch, std::string(op) + ": " + name + " has shape " +
                                                     t.shape().to_string() + ", expected " +
                                                     want.to_string());
  return Status::ok();
}

Status check_same_dtype(const Tensor& a, const Tensor& b, const char* op, const char* a_name,
                        const char* b_name) {
  if (a.dtype() != b.dtype())
    return make_error(ErrorCode::kInvalidArgument, std::string(op) + ": " + a_name + " is " +
                                                       std::string(dtype_name(a.dtype())) +
                                                       " but " + b_name + " is " +
                                                       std::string(dtype_name(b.dtype())));
  return Status::ok();
}

}  // namespace grasprt::kernels

#include "kernels/softmax.hpp"

#include <cmath>
#include <limits>

#include "engine/threads.hpp"
#include "kernels/op_checks.hpp"
#include "kernels/x86/softmax_x86.hpp"

namespace grasprt::kernels {
namespace {

template <typename T>
void ref_rows(const T* x, T* y, int64_t r0, int64_t r1, int64_t n, double scale) {
  for (int64_t r = r0; r < r1; ++r) {
    double m = -std::numeric_limits<double>::infinity();
    for (int64_t i = 0; i < n; ++i)
      m = std::isnan(m)
              ? m
              : (std::isnan(static_cast<double>(x[r * n + i])) ? static_cast<double>(x[r * n + i])
                                                               : std::max(m, scale * x[r * n + i]));
    double s = 0;
    for (int64_t i = 0; i < n; ++i) s += std::exp(scale * x[r * n + i] - m);
    for (int64_t i = 0; i < n; ++i)
      y[r * n + i] = static_cast<T>(std::exp(scale * x[r * n + i] - m) / s);
  }
}

template <typename T>
void ref_rows_vjp(const T* y, const T* dy, T* dx, int64_t r0, int64_t r1, int64_t n, double scale) {
  for (int64_t r = r0; r < r1; ++r) {
    double d = 0;
    for (int64_t i = 0; i < n; ++i) d += static_cast<double>(y[r * n + i]) * dy[r * n + i];
    for (int64_t i = 0; i < n; ++i)
      dx[r * n + i] = static_cast<T>(scale * y[r * n + i] * (dy[r * n + i] - d));
  }
}

Status check(const char* op, const Tensor& a, const char* an, const Tensor& b, const char* bn) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, an, a));
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, bn, b, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape(op, an, a, bn, b));
  if (a.rank() < 1 || a.dim(-1) == 0)
    return make_error(ErrorCode::kShapeMismatch, std::string(op) + ": '" + an +
                                                     "' needs a non-empty last axis, got " +
                                                     a.shape().to_string());
  return Status::ok();
}

}  // namespace

Status softmax(const Tensor& x, double scale, Tensor& y, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(check("softmax", x, "x", y, "y"));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  const int64_t n = x.dim(-1), rows = x.numel() / n;
  if (x.dtype() == DType::kF64) {
    ref_rows(x.data<double>(), y.data<double>(), 0, rows, n, scale);
    return Status::ok();
  }
  const float* xp = x.data<float>();
  float* yp = y.data<float>();
  const float sf = static_cast<float>(scale);
  const int64_t grain = std::max<int64_t>(1, 8192 / n);
  switch (p) {
    case KernelPath::kReference:
      ref_rows(xp, yp, 0, rows, n, scale);
      break;
    case KernelPath::kScalar:
      parallel_for(
          rows, [&](int64_t a, int64_t b) { ref_rows(xp, yp, a, b, n, scale); }, grain);
      break;
    case KernelPath::kAvx2:
      parallel_for(
          rows, [&](int64_t a, int64_t b) { x86::avx2::softmax_rows(xp, yp, a, b, n, sf); }, grain);
      break;
    default:
      parallel_for(
          rows, [&](int64_t a, int64_t b) { x86::avx512::softmax_rows(xp, yp, a, b, n, sf); },
          grain);
      break;
  }
  return Status::ok();
}

Status softmax_vjp(const Tensor& y, double scale, const Tensor& dy, Tensor& dx, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(check("softmax", y, "y", dx, "dx"));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("softmax", "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("softmax", "y", y, "dy", dy));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(y.dtype(), path));
  const int64_t n = y.dim(-1), rows = y.numel() / n;
  if (y.dtype() == DType::kF64) {
    ref_rows_vjp(y.data<double>(), dy.data<double>(), dx.data<double>(), 0, rows, n, scale);
    return Status::ok();
  }
  const float* yp = y.data<float>();
  const float* gp = dy.data<float>();
  float* dp = dx.data<float>();
  const float sf = static_cast<float>(scale);
  const int64_t grain = std::max<int64_t>(1, 8192 / n);
  switch (p) {
    case KernelPath::kReference:
      ref_rows_vjp(yp, gp, dp, 0, rows, n, scale);
      break;
    case KernelPath::kScalar:
      parallel_for(
          rows, [&](int64_t a, int64_t b) { ref_rows_vjp(yp, gp, dp, a, b, n, scale); }, grain);
      break;
    case KernelPath::kAvx2:
      parallel_for(
          rows, [&](int64_t a, int64_t b) { x86::avx2::softmax_rows_vjp(yp, gp, dp, a, b, n, sf); },
          grain);
      break;
    default:
      parallel_for(
          rows,
          [&](int64_t a, int64_t b) { x86::avx512::softmax_rows_vjp(yp, gp, dp, a, b, n, sf); },
          grain);
      break;
  }
  return Status::ok();
}

}  // namespace grasprt::kernels

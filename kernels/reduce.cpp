#include "kernels/reduce.hpp"

#include <cmath>
#include <limits>
#include <string>

#include "engine/threads.hpp"
#include "kernels/op_checks.hpp"

namespace grasprt::kernels {
namespace {

struct Split {
  int64_t outer, n, inner;
};

Result<Split> split_of(const Tensor& x, int axis, int* ax) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("reduce", "x", x));
  const int a = axis < 0 ? axis + x.rank() : axis;
  if (a < 0 || a >= x.rank())
    return make_error(ErrorCode::kOutOfRange, "reduce: axis " + std::to_string(axis) +
                                                  " out of range for shape " +
                                                  x.shape().to_string());
  if (x.dim(a) == 0)
    return make_error(ErrorCode::kShapeMismatch,
                      "reduce: the reduced axis of " + x.shape().to_string() + " is empty");
  *ax = a;
  Split s{1, x.dim(a), 1};
  for (int i = 0; i < a; ++i) s.outer *= x.dim(i);
  for (int i = a + 1; i < x.rank(); ++i) s.inner *= x.dim(i);
  return s;
}

template <typename T>
void fwd(ReduceOp op, const T* x, T* y, const Split& s, int64_t o0, int64_t o1) {
  for (int64_t o = o0; o < o1; ++o) {
    T* yr = y + o * s.inner;
    const T* xr = x + o * s.n * s.inner;
    for (int64_t i = 0; i < s.inner; ++i) yr[i] = xr[i];
    for (int64_t k = 1; k < s.n; ++k) {
      const T* row = xr + k * s.inner;
      if (op == ReduceOp::kSum)
        for (int64_t i = 0; i < s.inner; ++i) yr[i] += row[i];
      else
        for (int64_t i = 0; i < s.inner; ++i)
          yr[i] = (std::isnan(yr[i]) || yr[i] >= row[i]) && !std::isnan(row[i]) ? yr[i] : row[i];
    }
  }
}

template <typename T>
void bwd(ReduceOp op, const T* x, const T* y, const T* dy, T* dx, const Split& s, int64_t o0,
         int64_t o1) {
  for (int64_t o = o0; o < o1; ++o) {
    const T* xr = x + o * s.n * s.inner;
    T* dr = dx + o * s.n * s.inner;
    if (op == ReduceOp::kSum) {
      for (int64_t k = 0; k < s.n; ++k)
        for (int64_t i = 0; i < s.inner; ++i) dr[k * s.inner + i] = dy[o * s.inner + i];
      continue;
    }
    for (int64_t i = 0; i < s.inner; ++i) {
      const T m = y[o * s.inner + i];
      bool done = false;
      for (int64_t k = 0; k < s.n; ++k) {
        const T v = xr[k * s.inner + i];
        const bool hit = !done && (v == m || (std::isnan(m) && std::isnan(v)));
        dr[k * s.inner + i] = hit ? dy[o * s.inner + i] : T(0);
        done = done || hit;
      }
    }
  }
}

}  // namespace

Result<Shape> reduced_shape(const Shape& x, int axis) {
  const int a = axis < 0 ? axis + x.rank() : axis;
  if (a < 0 || a >= x.rank())
    return make_error(ErrorCode::kOutOfRange, "reduce: axis " + std::to_string(axis) +
                                                  " out of range for " + x.to_string());
  if (x.rank() == 1) return Shape{1};
  Shape s;
  int64_t dims[kMaxRank];
  int r = 0;
  for (int i = 0; i < x.rank(); ++i)
    if (i != a) dims[r++] = x[i];
  GRASPRT_ASSIGN_OR_RETURN(s, Shape::from(dims, r));
  return s;
}

Status reduce(ReduceOp op, const Tensor& x, int axis, Tensor& y, KernelPath path) {
  int a = 0;
  GRASPRT_ASSIGN_OR_RETURN(const Split s, split_of(x, axis, &a));
  GRASPRT_ASSIGN_OR_RETURN(const Shape ys, reduced_shape(x.shape(), a));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("reduce", "y", y, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_shape("reduce", "y", y, ys));
  if (y.dtype() != x.dtype())
    return make_error(ErrorCode::kInvalidArgument, "reduce: 'y' dtype differs from 'x'");
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  if (x.dtype() == DType::kF64) {
    fwd(op, x.data<double>(), y.data<double>(), s, 0, s.outer);
    return Status::ok();
  }
  const float* xp = x.data<float>();
  float* yp = y.data<float>();
  if (p == KernelPath::kReference)
    fwd(op, xp, yp, s, 0, s.outer);
  else
    parallel_for(
        s.outer, [&](int64_t a0, int64_t a1) { fwd(op, xp, yp, s, a0, a1); },
        std::max<int64_t>(1, 16384 / (s.n * s.inner)));
  return Status::ok();
}

Status reduce_vjp(ReduceOp op, const Tensor& x, int axis, const Tensor& y, const Tensor& dy,
                  Tensor& dx, KernelPath path) {
  int a = 0;
  GRASPRT_ASSIGN_OR_RETURN(const Split s, split_of(x, axis, &a));
  GRASPRT_ASSIGN_OR_RETURN(const Shape ys, reduced_shape(x.shape(), a));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("reduce", "y", y));
  GRASPRT_RETURN_IF_ERROR(detail::check_shape("reduce", "y", y, ys));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("reduce", "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_shape("reduce", "dy", dy, ys));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("reduce", "dx", dx, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("reduce", "x", x, "dx", dx));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  if (x.dtype() == DType::kF64) {
    bwd(op, x.data<double>(), y.data<double>(), dy.data<double>(), dx.data<double>(), s, 0,
        s.outer);
    return Status::ok();
  }
  const float* xp = x.data<float>();
  const float* yp = y.data<float>();
  const float* gp = dy.data<float>();
  float* dp = dx.data<float>();
  if (p == KernelPath::kReference)
    bwd(op, xp, yp, gp, dp, s, 0, s.outer);
  else
    parallel_for(
        s.outer, [&](int64_t a0, int64_t a1) { bwd(op, xp, yp, gp, dp, s, a0, a1); },
        std::max<int64_t>(1, 16384 / (s.n * s.inner)));
  return Status::ok();
}

}  // namespace grasprt::kernels

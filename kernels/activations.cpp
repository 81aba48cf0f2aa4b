#include "kernels/activations.hpp"

#include <cmath>

#include "engine/threads.hpp"
#include "kernels/op_checks.hpp"
#include "kernels/x86/activations_x86.hpp"

namespace grasprt::kernels {
namespace {

constexpr int64_t kGrain = 1 << 14;  // elements per thread chunk at least

// Outputs at least this large leave the caches anyway: the fast paths write
// them with non-temporal stores (no read for ownership of the output lines:
// at the VAE's 32-MiB maps that read is a third of a forward's traffic).
// Measured in session 6 at 128 x 256^2 (see docs/kernels-ops.md).
constexpr int64_t kStreamBytes = int64_t{16} << 20;
bool stream_out(const Tensor& t) {
  return t.numel() * static_cast<int64_t>(sizeof(float)) >= kStreamBytes;
}

// Reference formulas, in the tensor's precision (f32 or f64).
template <typename T>
T act_ref(Activation a, T x) {
  const T one = 1;
  switch (a) {
    case Activation::kSilu:
      return x / (one + std::exp(-x));
    case Activation::kGelu:
      return T(0.5) * x * (one + std::erf(x * T(0.70710678118654752440)));
    case Activation::kGeluTanh: {
      // (1 + tanh u) / 2 = sigmoid(2u): no cancellation where tanh u -> -1.
      const T u = T(0.79788456080286535588) * (x + T(0.044715) * x * x * x);
      return x / (one + std::exp(T(-2) * u));
    }
    case Activation::kQuickGelu:
      return x / (one + std::exp(T(-1.702) * x));
  }
  return x;
}

template <typename T>
T deriv_ref(Activation a, T x) {
  const T one = 1;
  switch (a) {
    case Activation::kSilu: {
      const T s = one / (one + std::exp(-x));
      return s * (one + x * (one - s));
    }
    case Activation::kGelu: {
      const T cdf = T(0.5) * (one + std::erf(x * T(0.70710678118654752440)));
      return cdf + x * T(0.39894228040143267794) * std::exp(T(-0.5) * x * x);
    }
    case Activation::kGeluTanh: {
      // With s = sigmoid(2u): (1 + tanh u)/2 = s and (1 - tanh^2 u)/2 = 2 s (1 - s).
      const T k = T(0.79788456080286535588);
      const T s = one / (one + std::exp(T(-2) * k * (x + T(0.044715) * x * x * x)));
      return s + T(2) * x * s * (one - s) * k * (one + T(3 * 0.044715) * x * x);
    }
    case Activation::kQuickGelu: {
      const T s = one / (one + std::exp(T(-1.702) * x));
      return s * (one + T(1.702) * x * (one - s));
    }
  }
  return x;
}

template <typename T>
void fwd_range(Activation a, const T* x, T* y, int64_t b, int64_t e) {
  for (int64_t i = b; i < e; ++i) y[i] = act_ref(a, x[i]);
}
template <typename T>
void vjp_range(Activation a, const T* x, const T* dy, T* dx, int64_t b, int64_t e) {
  for (int64_t i = b; i < e; ++i) dx[i] = dy[i] * deriv_ref(a, x[i]);
}

}  // namespace

const char* activation_name(Activation a) {
  switch (a) {
    case Activation::kSilu:
      return "silu";
    case Activation::kGelu:
      return "gelu";
    case Activation::kGeluTanh:
      return "gelu_tanh";
    case Activation::kQuickGelu:
      return "quick_gelu";
  }
  return "?";
}

Status activation(Activation act, const Tensor& x, Tensor& y, KernelPath path) {
  const char* op = activation_name(act);
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, "x", x));
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, "y", y, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape(op, "x", x, "y", y));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  const int64_t n = x.numel();
  if (x.dtype() == DType::kF64) {
    fwd_range(act, x.data<double>(), y.data<double>(), 0, n);  // reference: serial, exact order
    return Status::ok();
  }
  const float* xp = x.data<float>();
  float* yp = y.data<float>();
  const bool st = stream_out(y);
  switch (p) {
    case KernelPath::kReference:
      fwd_range(act, xp, yp, 0, n);
      break;
    case KernelPath::kScalar:
      parallel_for(
          n, [&](int64_t b, int64_t e) { fwd_range(act, xp, yp, b, e); }, kGrain);
      break;
    case KernelPath::kAvx2:
      parallel_for(
          n,
          [&](int64_t b, int64_t e) { x86::avx2::f32_activation(act, xp + b, yp + b, e - b, st); },
          kGrain);
      break;
    default:
      parallel_for(
          n,
          [&](int64_t b, int64_t e) {
            x86::avx512::f32_activation(act, xp + b, yp + b, e - b, st);
          },
          kGrain);
      break;
  }
  return Status::ok();
}

Status activation_vjp(Activation act, const Tensor& x, const Tensor& dy, Tensor& dx,
                      KernelPath path) {
  const char* op = activation_name(act);
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, "x", x));
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, "dx", dx, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape(op, "x", x, "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape(op, "x", x, "dx", dx));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  const int64_t n = x.numel();
  if (x.dtype() == DType::kF64) {
    vjp_range(act, x.data<double>(), dy.data<double>(), dx.data<double>(), 0, n);
    return Status::ok();
  }
  const float* xp = x.data<float>();
  const float* gp = dy.data<float>();
  float* dp = dx.data<float>();
  const bool st = stream_out(dx);
  switch (p) {
    case KernelPath::kReference:
      vjp_range(act, xp, gp, dp, 0, n);
      break;
    case KernelPath::kScalar:
      parallel_for(
          n, [&](int64_t b, int64_t e) { vjp_range(act, xp, gp, dp, b, e); }, kGrain);
      break;
    case KernelPath::kAvx2:
      parallel_for(
          n,
          [&](int64_t b, int64_t e) {
            x86::avx2::f32_activation_vjp(act, xp + b, gp + b, dp + b, e - b, st);
          },
          kGrain);
      break;
    default:
      parallel_for(
          n,
          [&](int64_t b, int64_t e) {
            x86::avx512::f32_activation_vjp(act, xp + b, gp + b, dp + b, e - b, st);
          },
          kGrain);
      break;
  }
  return Status::ok();
}

namespace {

Status check_geglu(const Tensor& x, const Tensor& half, const char* half_name, int64_t* rows,
                   int64_t* h) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("geglu", "x", x));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("geglu", half_name, half));
  if (x.rank() < 1 || x.dim(-1) % 2 != 0)
    return make_error(ErrorCode::kShapeMismatch,
                      "geglu: last dim of 'x' must be even (2H), got " + x.shape().to_string());
  Shape want = x.shape();
  want[want.rank() - 1] = x.dim(-1) / 2;
  GRASPRT_RETURN_IF_ERROR(detail::check_shape("geglu", half_name, half, want));
  if (half.dtype() != x.dtype())
    return make_error(ErrorCode::kInvalidArgument,
                      std::string("geglu: '") + half_name + "' dtype differs from 'x'");
  *h = x.dim(-1) / 2;
  *rows = *h == 0 ? 0 : x.numel() / (2 * *h);
  return Status::ok();
}

template <typename T>
void geglu_rows(const T* x, T* y, int64_t r0, int64_t r1, int64_t h) {
  for (int64_t r = r0; r < r1; ++r)
    for (int64_t i = 0; i < h; ++i)
      y[r * h + i] = x[r * 2 * h + i] * act_ref(Activation::kGelu, x[r * 2 * h + h + i]);
}
template <typename T>
void geglu_vjp_rows(const T* x, const T* dy, T* dx, int64_t r0, int64_t r1, int64_t h) {
  for (int64_t r = r0; r < r1; ++r)
    for (int64_t i = 0; i < h; ++i) {
      const T a = x[r * 2 * h + i], g = x[r * 2 * h + h + i], d = dy[r * h + i];
      dx[r * 2 * h + i] = d * act_ref(Activation::kGelu, g);
      dx[r * 2 * h + h + i] = d * a * deriv_ref(Activation::kGelu, g);
    }
}

}  // namespace

Status geglu(const Tensor& x, Tensor& y, KernelPath path) {
  int64_t rows = 0, h = 0;
  GRASPRT_RETURN_IF_ERROR(check_geglu(x, y, "y", &rows, &h));
  if (y.read_only())
    return make_error(ErrorCode::kInvalidArgument, "geglu: output 'y' is read-only");
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  if (x.dtype() == DType::kF64) {
    geglu_rows(x.data<double>(), y.data<double>(), 0, rows, h);
    return Status::ok();
  }
  const float* xp = x.data<float>();
  float* yp = y.data<float>();
  const bool st = stream_out(y);
  const int64_t grain = std::max<int64_t>(1, kGrain / std::max<int64_t>(h, 1));
  switch (p) {
    case KernelPath::kReference:
      geglu_rows(xp, yp, 0, rows, h);
      break;
    case KernelPath::kScalar:
      parallel_for(
          rows, [&](int64_t b, int64_t e) { geglu_rows(xp, yp, b, e, h); }, grain);
      break;
    case KernelPath::kAvx2:
      parallel_for(
          rows,
          [&](int64_t b, int64_t e) {
            x86::avx2::f32_geglu(xp + b * 2 * h, yp + b * h, e - b, h, st);
          },
          grain);
      break;
    default:
      parallel_for(
          rows,
          [&](int64_t b, int64_t e) {
            x86::avx512::f32_geglu(xp + b * 2 * h, yp + b * h, e - b, h, st);
          },
          grain);
      break;
  }
  return Status::ok();
}

Status geglu_vjp(const Tensor& x, const Tensor& dy, Tensor& dx, KernelPath path) {
  int64_t rows = 0, h = 0;
  GRASPRT_RETURN_IF_ERROR(check_geglu(x, dy, "dy", &rows, &h));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("geglu", "dx", dx, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("geglu", "x", x, "dx", dx));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  if (x.dtype() == DType::kF64) {
    geglu_vjp_rows(x.data<double>(), dy.data<double>(), dx.data<double>(), 0, rows, h);
    return Status::ok();
  }
  const float* xp = x.data<float>();
  const float* gp = dy.data<float>();
  float* dp = dx.data<float>();
  const bool st = stream_out(dx);
  const int64_t grain = std::max<int64_t>(1, kGrain / std::max<int64_t>(h, 1));
  switch (p) {
    case KernelPath::kReference:
      geglu_vjp_rows(xp, gp, dp, 0, rows, h);
      break;
    case KernelPath::kScalar:
      parallel_for(
          rows, [&](int64_t b, int64_t e) { geglu_vjp_rows(xp, gp, dp, b, e, h); }, grain);
      break;
    case KernelPath::kAvx2:
      parallel_for(
          rows,
          [&](int64_t b, int64_t e) {
            x86::avx2::f32_geglu_vjp(xp + b * 2 * h, gp + b * h, dp + b * 2 * h, e - b, h, st);
          },
          grain);
      break;
    default:
      parallel_for(
          rows,
          [&](int64_t b, int64_t e) {
            x86::avx512::f32_geglu_vjp(xp + b * 2 * h, gp + b * h, dp + b * 2 * h, e - b, h, st);
          },
          grain);
      break;
  }
  return Status::ok();
}

}  // namespace grasprt::kernels

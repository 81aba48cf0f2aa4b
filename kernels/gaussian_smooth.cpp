#include "kernels/gaussian_smooth.hpp"

#include <cmath>
#include <cstring>
#include <string>

#include "engine/threads.hpp"
#include "kernels/op_checks.hpp"

namespace grasprt::kernels {
namespace {

inline int64_t reflect(int64_t i, int64_t n) {
  return i < 0 ? -i : (i >= n ? 2 * (n - 1) - i : i);
}

Status check(const char* what, const Tensor& a, const Tensor& b, const GaussianSmoothParams& p) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("gaussian_smooth", what, a));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("gaussian_smooth", "output", b, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("gaussian_smooth", what, a, "output", b));
  if (p.kernel_size < 1 || p.kernel_size > 15 || p.kernel_size % 2 == 0 || !(p.sigma > 0))
    return make_error(ErrorCode::kInvalidArgument,
                      "gaussian_smooth: kernel_size must be odd in [1, 15] and sigma > 0, got " +
                          std::to_string(p.kernel_size) + ", " + std::to_string(p.sigma));
  if (a.rank() != 3)
    return make_error(ErrorCode::kShapeMismatch, std::string("gaussian_smooth: '") + what +
                                                     "' must be (B, H, W), got " +
                                                     a.shape().to_string());
  const int64_t pad = p.kernel_size / 2;
  if (a.dim(1) <= pad || a.dim(2) <= pad)
    return make_error(ErrorCode::kShapeMismatch, "gaussian_smooth: reflect padding by " +
                                                     std::to_string(pad) + " needs H and W > " +
                                                     std::to_string(pad) + ", got " +
                                                     a.shape().to_string());
  return Status::ok();
}

template <typename T>
void fwd(const T* x, T* y, int64_t b0, int64_t b1, int64_t h, int64_t w, int k,
         const std::array<double, 15>& wt) {
  const int64_t pad = k / 2;
  for (int64_t b = b0; b < b1; ++b)
    for (int64_t i = 0; i < h; ++i)
      for (int64_t j = 0; j < w; ++j) {
        double s = 0;
        for (int u = 0; u < k; ++u) {
          const T* row = x + (b * h + reflect(i + u - pad, h)) * w;
          for (int v = 0; v < k; ++v)
            s += wt[static_cast<size_t>(u)] * wt[static_cast<size_t>(v)] *
                 row[reflect(j + v - pad, w)];
        }
        y[(b * h + i) * w + j] = static_cast<T>(s);
      }
}

template <typename T>
void bwd(const T* dy, T* dx, int64_t b0, int64_t b1, int64_t h, int64_t w, int k,
         const std::array<double, 15>& wt) {
  const int64_t pad = k / 2;
  for (int64_t b = b0; b < b1; ++b) {
    std::memset(dx + b * h * w, 0, sizeof(T) * static_cast<size_t>(h * w));
    for (int64_t i = 0; i < h; ++i)
      for (int64_t j = 0; j < w; ++j) {
        const double g = dy[(b * h + i) * w + j];
        for (int u = 0; u < k; ++u) {
          T* row = dx + (b * h + reflect(i + u - pad, h)) * w;
          for (int v = 0; v < k; ++v)
            row[reflect(j + v - pad, w)] +=
                static_cast<T>(wt[static_cast<size_t>(u)] * wt[static_cast<size_t>(v)] * g);
        }
      }
  }
}

}  // namespace

std::array<double, 15> gaussian_weights(const GaussianSmoothParams& p) {
  std::array<double, 15> w{};
  const int k = std::max(1, std::min(15, p.kernel_size));
  const double m = (k - 1) / 2.0;
  double s = 0;
  for (int i = 0; i < k; ++i) {
    const double d = i - m;
    w[static_cast<size_t>(i)] = p.ae_formula ? std::exp(-(d / (2 * p.sigma)) * (d / (2 * p.sigma)))
                                             : std::exp(-d * d / (2 * p.sigma * p.sigma));
    s += w[static_cast<size_t>(i)];
  }
  for (int i = 0; i < k; ++i) w[static_cast<size_t>(i)] /= s;
  return w;
}

Status gaussian_smooth(const Tensor& x, const GaussianSmoothParams& p, Tensor& y, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(check("x", x, y, p));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath kp, detail::path_for(x.dtype(), path));
  const auto wt = gaussian_weights(p);
  const int64_t b = x.dim(0), h = x.dim(1), w = x.dim(2);
  if (x.dtype() == DType::kF64) {
    fwd(x.data<double>(), y.data<double>(), 0, b, h, w, p.kernel_size, wt);
  } else if (kp == KernelPath::kReference) {
    fwd(x.data<float>(), y.data<float>(), 0, b, h, w, p.kernel_size, wt);
  } else {
    const float* xp = x.data<float>();
    float* yp = y.data<float>();
    parallel_for(
        b, [&](int64_t b0, int64_t b1) { fwd(xp, yp, b0, b1, h, w, p.kernel_size, wt); },
        std::max<int64_t>(1, 4096 / (h * w)));
  }
  return Status::ok();
}

Status gaussian_smooth_vjp(const GaussianSmoothParams& p, const Tensor& dy, Tensor& dx,
                           KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(check("dy", dy, dx, p));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath kp, detail::path_for(dy.dtype(), path));
  const auto wt = gaussian_weights(p);
  const int64_t b = dy.dim(0), h = dy.dim(1), w = dy.dim(2);
  if (dy.dtype() == DType::kF64) {
    bwd(dy.data<double>(), dx.data<double>(), 0, b, h, w, p.kernel_size, wt);
  } else if (kp == KernelPath::kReference) {
    bwd(dy.data<float>(), dx.data<float>(), 0, b, h, w, p.kernel_size, wt);
  } else {
    const float* gp = dy.data<float>();
    float* dp = dx.data<float>();
    parallel_for(
        b, [&](int64_t b0, int64_t b1) { bwd(gp, dp, b0, b1, h, w, p.kernel_size, wt); },
        std::max<int64_t>(1, 4096 / (h * w)));
  }
  return Status::ok();
}

}  // namespace grasprt::kernels

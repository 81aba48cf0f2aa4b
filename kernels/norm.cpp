#include "kernels/norm.hpp"

#include <cmath>
#include <string>

#include "engine/threads.hpp"
#include "kernels/op_checks.hpp"
#include "kernels/x86/norm_x86.hpp"

namespace grasprt::kernels {
namespace {

// Rows of cg channels x s elements (see norm_body.inc); reference in the
// tensor's precision with double accumulation.
template <typename T>
void ref_rows(const T* x, T* y, const T* gamma, const T* beta, int64_t r0, int64_t r1,
              int64_t groups, int64_t cg, int64_t s, double eps, bool silu, T* stats) {
  const int64_t m = cg * s;
  for (int64_t r = r0; r < r1; ++r) {
    const T* xr = x + r * m;
    double sum = 0, sq = 0;
    for (int64_t i = 0; i < m; ++i) sum += xr[i];
    const double mean = sum / static_cast<double>(m);
    for (int64_t i = 0; i < m; ++i) sq += (xr[i] - mean) * (xr[i] - mean);
    const double rstd = 1.0 / std::sqrt(sq / static_cast<double>(m) + eps);
    if (stats) {
      stats[2 * r] = static_cast<T>(mean);
      stats[2 * r + 1] = static_cast<T>(rstd);
    }
    const int64_t c0 = (r % groups) * cg;
    for (int64_t c = 0; c < cg; ++c) {
      const double g = gamma ? static_cast<double>(gamma[c0 + c]) : 1.0,
                   b = beta ? static_cast<double>(beta[c0 + c]) : 0.0;
      for (int64_t i = 0; i < s; ++i) {
        double z = (xr[c * s + i] - mean) * rstd * g + b;
        if (silu) z = z / (1.0 + std::exp(-z));
        y[r * m + c * s + i] = static_cast<T>(z);
      }
    }
  }
}

template <typename T>
void ref_rows_vjp(const T* x, const T* gamma, const T* beta, const T* dy, T* dx, int64_t r0,
                  int64_t r1, int64_t groups, int64_t cg, int64_t s, double eps, bool silu) {
  const int64_t m = cg * s;
  for (int64_t r = r0; r < r1; ++r) {
    const T* xr = x + r * m;
    double sum = 0, sq = 0;
    for (int64_t i = 0; i < m; ++i) sum += xr[i];
    const double mean = sum / static_cast<double>(m);
    for (int64_t i = 0; i < m; ++i) sq += (xr[i] - mean) * (xr[i] - mean);
    const double rstd = 1.0 / std::sqrt(sq / static_cast<double>(m) + eps);
    const int64_t c0 = (r % groups) * cg;
    double sg = 0, sgx = 0;
    for (int64_t c = 0; c < cg; ++c) {
      const double ga = gamma ? static_cast<double>(gamma[c0 + c]) : 1.0,
                   b = beta ? static_cast<double>(beta[c0 + c]) : 0.0;
      for (int64_t i = 0; i < s; ++i) {
        const int64_t k = c * s + i;
        const double xh = (xr[k] - mean) * rstd;
        double d = dy[r * m + k];
        if (silu) {
          const double z = xh * ga + b, sg_ = 1.0 / (1.0 + std::exp(-z));
          d *= sg_ * (1.0 + z * (1.0 - sg_));
        }
        d *= ga;
        sg += d;
        sgx += d * xh;
        dx[r * m + k] = static_cast<T>(d);
      }
    }
    const double mg = sg / static_cast<double>(m), mgx = sgx / static_cast<double>(m);
    for (int64_t k = 0; k < m; ++k) {
      const double xh = (xr[k] - mean) * rstd;
      dx[r * m + k] = static_cast<T>(rstd * (static_cast<double>(dx[r * m + k]) - mg - xh * mgx));
    }
  }
}

struct Layout {
  int64_t rows, groups, cg, s;
};

Status check_affine(const char* op, const Tensor& x, const Tensor& t, const char* name, int64_t c) {
  if (!t.defined() || t.raw() == nullptr) return Status::ok();
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, name, t));
  GRASPRT_RETURN_IF_ERROR(detail::check_shape(op, name, t, Shape{c}));
  if (t.dtype() != x.dtype())
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(op) + ": '" + name + "' dtype differs from 'x'");
  return Status::ok();
}

template <typename T>
const T* opt_ptr(const Tensor& t) {
  return t.defined() && t.raw() != nullptr ? t.data<T>() : nullptr;
}

// stats_out: the forward's per-row [mean, rstd]; stats_in: the VJP's saved
// ones (the reference paths recompute).
Status run_norm(const char* op, const Layout& l, const Tensor& x, const Tensor& gamma,
                const Tensor& beta, double eps, bool silu, const Tensor* dy, Tensor& out,
                KernelPath path, Tensor* stats_out = nullptr, const Tensor* stats_in = nullptr) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  (void)op;
  const int64_t grain = std::max<int64_t>(1, 4096 / std::max<int64_t>(1, l.cg * l.s));
  if (x.dtype() == DType::kF64) {
    if (dy)
      ref_rows_vjp(x.data<double>(), opt_ptr<double>(gamma), opt_ptr<double>(beta),
                   dy->data<double>(), out.data<double>(), 0, l.rows, l.groups, l.cg, l.s, eps,
                   silu);
    else
      ref_rows(x.data<double>(), out.data<double>(), opt_ptr<double>(gamma), opt_ptr<double>(beta),
               0, l.rows, l.groups, l.cg, l.s, eps, silu,
               stats_out ? stats_out->data<double>() : nullptr);
    return Status::ok();
  }
  float* so = stats_out ? stats_out->data<float>() : nullptr;
  const float* si = stats_in ? stats_in->data<float>() : nullptr;
  const float* xp = x.data<float>();
  const float* g = opt_ptr<float>(gamma);
  const float* b = opt_ptr<float>(beta);
  float* o = out.data<float>();
  const float* d = dy ? dy->data<float>() : nullptr;
  const float epsf = static_cast<float>(eps);
  // Outputs this large leave the caches anyway: write them with streaming
  // stores rather than read each line for ownership first.
  constexpr int64_t kStreamBytes = int64_t{16} << 20;
  const bool stream = out.numel() * static_cast<int64_t>(sizeof(float)) >= kStreamBytes;
  auto body = [&](int64_t r0, int64_t r1) {
    switch (p) {
      case KernelPath::kReference:
      case KernelPath::kScalar:
        if (d)
          ref_rows_vjp(xp, g, b, d, o, r0, r1, l.groups, l.cg, l.s, eps, silu);
        else
          ref_rows(xp, o, g, b, r0, r1, l.groups, l.cg, l.s, eps, silu, so);
        break;
      case KernelPath::kAvx2:
        if (d)
          x86::avx2::norm_rows_vjp(xp, g, b, d, o, r0, r1, l.groups, l.cg, l.s, epsf, silu, stream,
                                   si);
        else
          x86::avx2::norm_rows(xp, o, g, b, r0, r1, l.groups, l.cg, l.s, epsf, silu, stream, so);
        break;
      default:
        if (d)
          x86::avx512::norm_rows_vjp(xp, g, b, d, o, r0, r1, l.groups, l.cg, l.s, epsf, silu,
                                     stream, si);
        else
          x86::avx512::norm_rows(xp, o, g, b, r0, r1, l.groups, l.cg, l.s, epsf, silu, stream, so);
        break;
    }
  };
  if (p == KernelPath::kReference)
    body(0, l.rows);
  else
    parallel_for(l.rows, body, grain);
  return Status::ok();
}

Result<Layout> gn_layout(const Tensor& x, const Tensor& gamma, const Tensor& beta,
                         const GroupNormParams& p) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "x", x));
  if (x.rank() < 2)
    return make_error(ErrorCode::kShapeMismatch,
                      "group_norm: 'x' must be (N, C, ...), got " + x.shape().to_string());
  const int64_t c = x.dim(1);
  if (p.groups <= 0 || c % p.groups != 0)
    return make_error(ErrorCode::kInvalidArgument, "group_norm: " + std::to_string(c) +
                                                       " channels do not split into " +
                                                       std::to_string(p.groups) + " groups");
  if (!(p.eps >= 0)) return make_error(ErrorCode::kInvalidArgument, "group_norm: eps must be >= 0");
  GRASPRT_RETURN_IF_ERROR(check_affine("group_norm", x, gamma, "gamma", c));
  GRASPRT_RETURN_IF_ERROR(check_affine("group_norm", x, beta, "beta", c));
  int64_t s = 1;
  for (int i = 2; i < x.rank(); ++i) s *= x.dim(i);
  return Layout{x.dim(0) * p.groups, p.groups, c / p.groups, s};
}

Result<Layout> ln_layout(const Tensor& x, const Tensor& gamma, const Tensor& beta, double eps) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("layer_norm", "x", x));
  if (x.rank() < 1 || x.dim(-1) == 0)
    return make_error(ErrorCode::kShapeMismatch,
                      "layer_norm: 'x' must be (..., C) with C > 0, got " + x.shape().to_string());
  if (!(eps >= 0)) return make_error(ErrorCode::kInvalidArgument, "layer_norm: eps must be >= 0");
  const int64_t c = x.dim(-1);
  GRASPRT_RETURN_IF_ERROR(check_affine("layer_norm", x, gamma, "gamma", c));
  GRASPRT_RETURN_IF_ERROR(check_affine("layer_norm", x, beta, "beta", c));
  return Layout{x.numel() / c, 1, c, 1};
}

Status check_stats(const Tensor& x, const Tensor& stats, const Layout& l, bool out) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "stats", stats, out));
  GRASPRT_RETURN_IF_ERROR(detail::check_shape("group_norm", "stats", stats, Shape{l.rows, 2}));
  if (stats.dtype() != x.dtype())
    return make_error(ErrorCode::kInvalidArgument, "group_norm: 'stats' dtype differs from 'x'");
  return Status::ok();
}

}  // namespace

Status group_norm(const Tensor& x, const Tensor& gamma, const Tensor& beta,
                  const GroupNormParams& p, Tensor& y, KernelPath path, Tensor* stats) {
  GRASPRT_ASSIGN_OR_RETURN(const Layout l, gn_layout(x, gamma, beta, p));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "y", y, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("group_norm", "x", x, "y", y));
  if (stats) GRASPRT_RETURN_IF_ERROR(check_stats(x, *stats, l, true));
  return run_norm("group_norm", l, x, gamma, beta, p.eps, p.silu, nullptr, y, path, stats);
}

Status group_norm_vjp(const Tensor& x, const Tensor& gamma, const Tensor& beta,
                      const GroupNormParams& p, const Tensor& dy, Tensor& dx, KernelPath path,
                      const Tensor* stats) {
  GRASPRT_ASSIGN_OR_RETURN(const Layout l, gn_layout(x, gamma, beta, p));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "dx", dx, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("group_norm", "x", x, "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("group_norm", "x", x, "dx", dx));
  if (stats) GRASPRT_RETURN_IF_ERROR(check_stats(x, *stats, l, false));
  return run_norm("group_norm", l, x, gamma, beta, p.eps, p.silu, &dy, dx, path, nullptr, stats);
}

Status layer_norm(const Tensor& x, const Tensor& gamma, const Tensor& beta, double eps, Tensor& y,
                  KernelPath path) {
  GRASPRT_ASSIGN_OR_RETURN(const Layout l, ln_layout(x, gamma, beta, eps));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("layer_norm", "y", y, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("layer_norm", "x", x, "y", y));
  return run_norm("layer_norm", l, x, gamma, beta, eps, false, nullptr, y, path);
}

Status layer_norm_vjp(const Tensor& x, const Tensor& gamma, const Tensor& beta, double eps,
                      const Tensor& dy, Tensor& dx, KernelPath path) {
  GRASPRT_ASSIGN_OR_RETURN(const Layout l, ln_layout(x, gamma, beta, eps));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("layer_norm", "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("layer_norm", "dx", dx, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("layer_norm", "x", x, "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("layer_norm", "x", x, "dx", dx));
  return run_norm("layer_norm", l, x, gamma, beta, eps, false, &dy, dx, path);
}

}  // namespace grasprt::kernels

#include "kernels/resample.hpp"

#include <algorithm>
#include <string>

#include "engine/threads.hpp"
#include "kernels/tensor_args.hpp"

namespace grasprt::kernels {
namespace {

// A tensor as planes x (d, h, w); 2-D tensors have d = 1.
struct Vol {
  int64_t planes, d, h, w;
  int64_t size() const { return d * h * w; }
};
Vol vol_of(const Shape& s) {
  const bool d3 = s.rank() == 5;
  return {s[0] * s[1], d3 ? s[2] : 1, s[s.rank() - 2], s[s.rank() - 1]};
}

Status check_io(const char* op, const Tensor& in, const Tensor& out, const char* in_name,
                const char* out_name, bool ref) {
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(in, op, in_name, ref));
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(out, op, out_name, ref));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(in, out, op, in_name, out_name));
  if (in.rank() != 4 && in.rank() != 5)
    return make_error(ErrorCode::kShapeMismatch, std::string(op) + ": " + in_name + " has shape " +
                                                     in.shape().to_string() +
                                                     ", expected NCHW or NCDHW");
  return Status::ok();
}

// Shape of x scaled on the spatial axes: down by `f` (floor) or up by `up`.
Shape scaled(const Shape& s, int64_t down, int64_t up) {
  Shape r = s;
  for (int i = 2; i < s.rank(); ++i) r[i] = s[i] / down * up;
  return r;
}

constexpr int64_t kPlaneGrain = 4;  // planes per thread chunk at least

// ---- reference: per output element ----
template <typename T>
void pool_ref(const T* x, T* y, const Vol& vx, const Vol& vy, int64_t f, bool d3) {
  const int64_t fd = d3 ? f : 1;
  const double inv = 1.0 / static_cast<double>(fd * f * f);
  for (int64_t p = 0; p < vy.planes; ++p)
    for (int64_t od = 0; od < vy.d; ++od)
      for (int64_t oh = 0; oh < vy.h; ++oh)
        for (int64_t ow = 0; ow < vy.w; ++ow) {
          double s = 0;
          for (int64_t a = 0; a < fd; ++a)
            for (int64_t b = 0; b < f; ++b)
              for (int64_t c = 0; c < f; ++c)
                s += static_cast<double>(
                    x[p * vx.size() + ((od * fd + a) * vx.h + oh * f + b) * vx.w + ow * f + c]);
          y[p * vy.size() + (od * vy.h + oh) * vy.w + ow] = static_cast<T>(s * inv);
        }
}

template <typename T>
void pool_vjp_ref(const T* dy, T* dx, const Vol& vx, const Vol& vy, int64_t f, bool d3) {
  const int64_t fd = d3 ? f : 1;
  const double inv = 1.0 / static_cast<double>(fd * f * f);
  std::fill(dx, dx + vx.planes * vx.size(), T(0));
  for (int64_t p = 0; p < vy.planes; ++p)
    for (int64_t od = 0; od < vy.d; ++od)
      for (int64_t oh = 0; oh < vy.h; ++oh)
        for (int64_t ow = 0; ow < vy.w; ++ow) {
          const T g = static_cast<T>(
              static_cast<double>(dy[p * vy.size() + (od * vy.h + oh) * vy.w + ow]) * inv);
          for (int64_t a = 0; a < fd; ++a)
            for (int64_t b = 0; b < f; ++b)
              for (int64_t c = 0; c < f; ++c)
                dx[p * vx.size() + ((od * fd + a) * vx.h + oh * f + b) * vx.w + ow * f + c] = g;
        }
}

template <typename T>
void up_ref(const T* x, T* y, const Vol& vx, const Vol& vy, bool d3) {
  for (int64_t p = 0; p < vy.planes; ++p)
    for (int64_t od = 0; od < vy.d; ++od)
      for (int64_t oh = 0; oh < vy.h; ++oh)
        for (int64_t ow = 0; ow < vy.w; ++ow)
          y[p * vy.size() + (od * vy.h + oh) * vy.w + ow] =
              x[p * vx.size() + ((d3 ? od / 2 : 0) * vx.h + oh / 2) * vx.w + ow / 2];
}

template <typename T>
void up_vjp_ref(const T* dy, T* dx, const Vol& vx, const Vol& vy, bool d3) {
  for (int64_t p = 0; p < vx.planes; ++p)
    for (int64_t id = 0; id < vx.d; ++id)
      for (int64_t ih = 0; ih < vx.h; ++ih)
        for (int64_t iw = 0; iw < vx.w; ++iw) {
          double s = 0;
          for (int64_t a = 0; a < (d3 ? 2 : 1); ++a)
            for (int64_t b = 0; b < 2; ++b)
              for (int64_t c = 0; c < 2; ++c)
                s += static_cast<double>(
                    dy[p * vy.size() + (((d3 ? 2 * id : 0) + a) * vy.h + 2 * ih + b) * vy.w +
                       2 * iw + c]);
          dx[p * vx.size() + (id * vx.h + ih) * vx.w + iw] = static_cast<T>(s);
        }
}

// ---- fast: row-wise, threads over planes ----
void pool_fast(const float* x, float* y, const Vol& vx, const Vol& vy, int64_t f, bool d3) {
  const int64_t fd = d3 ? f : 1;
  const float inv = 1.0f / static_cast<float>(fd * f * f);
  parallel_for(
      vy.planes,
      [&](int64_t p0, int64_t p1) {
        for (int64_t p = p0; p < p1; ++p)
          for (int64_t od = 0; od < vy.d; ++od)
            for (int64_t oh = 0; oh < vy.h; ++oh) {
              float* yr = y + p * vy.size() + (od * vy.h + oh) * vy.w;
              if (f == 2 && fd == 1) {
                const float* r0 = x + p * vx.size() + (2 * oh) * vx.w;
                const float* r1 = r0 + vx.w;
                for (int64_t ow = 0; ow < vy.w; ++ow)
                  yr[ow] = ((r0[2 * ow] + r0[2 * ow + 1]) + (r1[2 * ow] + r1[2 * ow + 1])) * inv;
                continue;
              }
              if (f == 2) {  // 2x2x2: four input rows per output row
                const float* r0 = x + p * vx.size() + ((2 * od) * vx.h + 2 * oh) * vx.w;
                const float* r1 = r0 + vx.w;
                const float* r2 = r0 + vx.h * vx.w;
                const float* r3 = r2 + vx.w;
                for (int64_t ow = 0; ow < vy.w; ++ow)
                  yr[ow] = (((r0[2 * ow] + r0[2 * ow + 1]) + (r1[2 * ow] + r1[2 * ow + 1])) +
                            ((r2[2 * ow] + r2[2 * ow + 1]) + (r3[2 * ow] + r3[2 * ow + 1]))) *
                           inv;
                continue;
              }
              for (int64_t ow = 0; ow < vy.w; ++ow) yr[ow] = 0.0f;
              for (int64_t a = 0; a < fd; ++a)
                for (int64_t b = 0; b < f; ++b) {
                  const float* r = x + p * vx.size() + ((od * fd + a) * vx.h + oh * f + b) * vx.w;
                  for (int64_t ow = 0; ow < vy.w; ++ow)
                    for (int64_t c = 0; c < f; ++c) yr[ow] += r[ow * f + c];
                }
              for (int64_t ow = 0; ow < vy.w; ++ow) yr[ow] *= inv;
            }
      },
      kPlaneGrain);
}

void pool_vjp_fast(const float* dy, float* dx, const Vol& vx, const Vol& vy, int64_t f, bool d3) {
  const int64_t fd = d3 ? f : 1;
  const float inv = 1.0f / static_cast<float>(fd * f * f);
  parallel_for(
      vx.planes,
      [&](int64_t p0, int64_t p1) {
        for (int64_t p = p0; p < p1; ++p) {
          float* dxp = dx + p * vx.size();
          std::fill(dxp, dxp + vx.size(), 0.0f);
          for (int64_t od = 0; od < vy.d; ++od)
            for (int64_t oh = 0; oh < vy.h; ++oh) {
              const float* g = dy + p * vy.size() + (od * vy.h + oh) * vy.w;
              for (int64_t a = 0; a < fd; ++a)
                for (int64_t b = 0; b < f; ++b) {
                  float* r = dxp + ((od * fd + a) * vx.h + oh * f + b) * vx.w;
                  for (int64_t ow = 0; ow < vy.w; ++ow)
                    for (int64_t c = 0; c < f; ++c) r[ow * f + c] = g[ow] * inv;
                }
            }
        }
      },
      kPlaneGrain);
}

void up_fast(const float* x, float* y, const Vol& vx, const Vol& vy, bool d3) {
  parallel_for(
      vx.planes,
      [&](int64_t p0, int64_t p1) {
        for (int64_t p = p0; p < p1; ++p)
          for (int64_t id = 0; id < vx.d; ++id)
            for (int64_t ih = 0; ih < vx.h; ++ih) {
              const float* xr = x + p * vx.size() + (id * vx.h + ih) * vx.w;
              float* y0 = y + p * vy.size() + ((d3 ? 2 * id : 0) * vy.h + 2 * ih) * vy.w;
              for (int64_t iw = 0; iw < vx.w; ++iw) y0[2 * iw] = y0[2 * iw + 1] = xr[iw];
              std::copy(y0, y0 + vy.w, y0 + vy.w);
              if (d3) std::copy(y0, y0 + 2 * vy.w, y0 + vy.h * vy.w);
            }
      },
      kPlaneGrain);
}

void up_vjp_fast(const float* dy, float* dx, const Vol& vx, const Vol& vy, bool d3) {
  parallel_for(
      vx.planes,
      [&](int64_t p0, int64_t p1) {
        for (int64_t p = p0; p < p1; ++p)
          for (int64_t id = 0; id < vx.d; ++id)
            for (int64_t ih = 0; ih < vx.h; ++ih) {
              float* dr = dx + p * vx.size() + (id * vx.h + ih) * vx.w;
              const float* g0 = dy + p * vy.size() + ((d3 ? 2 * id : 0) * vy.h + 2 * ih) * vy.w;
              const float* g1 = g0 + vy.w;
              if (d3) {
                const float* g2 = g0 + vy.h * vy.w;
                const float* g3 = g2 + vy.w;
                for (int64_t iw = 0; iw < vx.w; ++iw)
                  dr[iw] = ((g0[2 * iw] + g0[2 * iw + 1]) + (g1[2 * iw] + g1[2 * iw + 1])) +
                           ((g2[2 * iw] + g2[2 * iw + 1]) + (g3[2 * iw] + g3[2 * iw + 1]));
              } else {
                for (int64_t iw = 0; iw < vx.w; ++iw)
                  dr[iw] = (g0[2 * iw] + g0[2 * iw + 1]) + (g1[2 * iw] + g1[2 * iw + 1]);
              }
            }
      },
      kPlaneGrain);
}

Status check_pool(const char* op, const Shape& xs, int factor) {
  if (factor < 1)
    return make_error(ErrorCode::kInvalidArgument, std::string(op) + ": factor must be >= 1");
  for (int i = 2; i < xs.rank(); ++i)
    if (xs[i] < factor)
      return make_error(ErrorCode::kInvalidArgument, std::string(op) + ": input " + xs.to_string() +
                                                         " is smaller than the window " +
                                                         std::to_string(factor));
  return Status::ok();
}

// What distinguishes the four ops for validation: the forward ops map
// `in` (the fine tensor x) to `out` = scaled(in); the VJPs map `in` (dy) to
// `out` (dx, the fine tensor), and dy must be scaled(dx).
struct ResampleSpec {
  const char* op;
  const char* in_name;
  const char* out_name;
  int64_t down, up;  // coarse = fine / down * up on every spatial axis
  bool pool;         // check that the window fits the fine tensor
  bool forward;      // in is the fine tensor (else out is)
};

// The one f64 / reference / fast dispatch of this file: checks arguments,
// then runs `ref` (a generic callable, T = float or double) for f64 tensors
// or KernelPath::kReference, else `fast` (f32).
template <typename Ref, typename Fast>
Status run_resample(const ResampleSpec& s, const Tensor& in, Tensor& out, KernelPath path,
                    Ref&& ref, Fast&& fast) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, resolve_path(path));
  const bool use_ref = p == KernelPath::kReference;
  const Tensor& fine = s.forward ? in : out;
  const Tensor& coarse = s.forward ? out : in;
  const char* fine_name = s.forward ? s.in_name : s.out_name;
  const char* coarse_name = s.forward ? s.out_name : s.in_name;
  GRASPRT_RETURN_IF_ERROR(check_io(s.op, fine, coarse, fine_name, coarse_name, use_ref));
  if (s.pool) GRASPRT_RETURN_IF_ERROR(check_pool(s.op, fine.shape(), static_cast<int>(s.down)));
  GRASPRT_RETURN_IF_ERROR(
      check_shape(coarse, scaled(fine.shape(), s.down, s.up), s.op, coarse_name));
  const Vol vi = vol_of(in.shape()), vo = vol_of(out.shape());
  const bool d3 = in.rank() == 5;
  if (in.dtype() == DType::kF64)
    ref(in.data<double>(), out.data<double>(), vi, vo, d3);
  else if (use_ref)
    ref(in.data<float>(), out.data<float>(), vi, vo, d3);
  else
    fast(in.data<float>(), out.data<float>(), vi, vo, d3);
  return Status::ok();
}

}  // namespace

Status avg_pool_down(const Tensor& x, Tensor& y, int factor, KernelPath path) {
  return run_resample(
      {"avg_pool_down", "x", "y", factor, 1, true, true}, x, y, path,
      [factor](const auto* in, auto* out, const Vol& vi, const Vol& vo, bool d3) {
        pool_ref(in, out, vi, vo, factor, d3);
      },
      [factor](const float* in, float* out, const Vol& vi, const Vol& vo, bool d3) {
        pool_fast(in, out, vi, vo, factor, d3);
      });
}

Status avg_pool_down_vjp(const Tensor& dy, Tensor& dx, int factor, KernelPath path) {
  return run_resample(
      {"avg_pool_down_vjp", "dy", "dx", factor, 1, true, false}, dy, dx, path,
      [factor](const auto* in, auto* out, const Vol& vi, const Vol& vo, bool d3) {
        pool_vjp_ref(in, out, vo, vi, factor, d3);
      },
      [factor](const float* in, float* out, const Vol& vi, const Vol& vo, bool d3) {
        pool_vjp_fast(in, out, vo, vi, factor, d3);
      });
}

Status upsample_nearest2x(const Tensor& x, Tensor& y, KernelPath path) {
  return run_resample(
      {"upsample_nearest2x", "x", "y", 1, 2, false, true}, x, y, path,
      [](const auto* in, auto* out, const Vol& vi, const Vol& vo, bool d3) {
        up_ref(in, out, vi, vo, d3);
      },
      [](const float* in, float* out, const Vol& vi, const Vol& vo, bool d3) {
        up_fast(in, out, vi, vo, d3);
      });
}

Status upsample_nearest2x_vjp(const Tensor& dy, Tensor& dx, KernelPath path) {
  return run_resample(
      {"upsample_nearest2x_vjp", "dy", "dx", 1, 2, false, false}, dy, dx, path,
      [](const auto* in, auto* out, const Vol& vi, const Vol& vo, bool d3) {
        up_vjp_ref(in, out, vo, vi, d3);
      },
      [](const float* in, float* out, const Vol& vi, const Vol& vo, bool d3) {
        up_vjp_fast(in, out, vo, vi, d3);
      });
}

}  // namespace grasprt::kernels

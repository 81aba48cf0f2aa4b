#include "kernels/timestep_embedding.hpp"

#include <cmath>
#include <string>

#include "kernels/op_checks.hpp"

namespace grasprt::kernels {

Status timestep_embedding(const Tensor& t, const TimestepEmbeddingParams& p, Tensor& out) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("timestep_embedding", "t", t));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("timestep_embedding", "out", out, true));
  if (t.rank() != 1)
    return make_error(ErrorCode::kShapeMismatch,
                      "timestep_embedding: 't' must be (N), got " + t.shape().to_string());
  if (p.dim < 2)
    return make_error(ErrorCode::kInvalidArgument,
                      "timestep_embedding: dim must be >= 2, got " + std::to_string(p.dim));
  const int64_t half = p.dim / 2;
  if (static_cast<double>(half) - p.downscale_freq_shift == 0.0)
    return make_error(ErrorCode::kInvalidArgument,
                      "timestep_embedding: dim/2 - downscale_freq_shift is 0 (division by zero)");
  GRASPRT_RETURN_IF_ERROR(
      detail::check_shape("timestep_embedding", "out", out, Shape{t.dim(0), p.dim}));
  if (out.dtype() != t.dtype())
    return make_error(ErrorCode::kInvalidArgument,
                      "timestep_embedding: 'out' dtype differs from 't'");
  const int64_t dim = p.dim;
  if (t.dtype() == DType::kF64) {
    const double lm = std::log(p.max_period);
    for (int64_t n = 0; n < t.dim(0); ++n) {
      const double tv = t.data<double>()[n];
      double* o = out.data<double>() + n * dim;
      for (int64_t i = 0; i < half; ++i) {
        const double e = p.scale * tv *
                         std::exp(-lm * static_cast<double>(i) /
                                  (static_cast<double>(half) - p.downscale_freq_shift));
        o[i] = p.flip_sin_to_cos ? std::cos(e) : std::sin(e);
        o[half + i] = p.flip_sin_to_cos ? std::sin(e) : std::cos(e);
      }
      if (dim % 2 == 1) o[dim - 1] = 0;
    }
    return Status::ok();
  }
  // f32: the same operation order and rounding as diffusers (exponent,
  // exp and the product in f32), so arguments like 981 * freq round the way
  // the trained model saw them.
  const float lm = static_cast<float>(std::log(p.max_period));
  const float denom = static_cast<float>(static_cast<double>(half) - p.downscale_freq_shift);
  for (int64_t n = 0; n < t.dim(0); ++n) {
    const float tv = t.data<float>()[n];
    float* o = out.data<float>() + n * dim;
    for (int64_t i = 0; i < half; ++i) {
      const float exponent = (-lm * static_cast<float>(i)) / denom;
      const float e = static_cast<float>(p.scale) * (tv * std::exp(exponent));
      o[i] = p.flip_sin_to_cos ? std::cos(e) : std::sin(e);
      o[half + i] = p.flip_sin_to_cos ? std::sin(e) : std::cos(e);
    }
    if (dim % 2 == 1) o[dim - 1] = 0;
  }
  return Status::ok();
}

}  // namespace grasprt::kernels

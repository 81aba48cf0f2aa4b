// Sinusoidal timestep embedding with diffusers' get_timestep_embedding
// semantics (UNet2DConditionModel's Timesteps module):
//   half = dim / 2
//   freq_i = exp(-ln(max_period) * i / (half - downscale_freq_shift)), i < half
//   e = scale * t * freq; emb = [sin e, cos e], or [cos e, sin e] when
//   flip_sin_to_cos; an odd dim gets one trailing zero.
// SD v1: dim 320, flip_sin_to_cos = true, downscale_freq_shift = 0.
// t: (N) f32/f64 timesteps (need not be integers); out: (N, dim), same dtype.
// f32 follows diffusers' f32 operation order; f64 is exact. No VJP:
// timesteps are constants.
#pragma once

#include "engine/status.hpp"
#include "engine/tensor.hpp"

namespace grasprt::kernels {

struct TimestepEmbeddingParams {
  int64_t dim = 320;
  bool flip_sin_to_cos = true;
  double downscale_freq_shift = 0.0;  // diffusers default 1; SD's Timesteps uses 0
  double scale = 1.0;
  double max_period = 10000.0;
};

Status timestep_embedding(const Tensor& t, const TimestepEmbeddingParams& p, Tensor& out);

}  // namespace grasprt::kernels

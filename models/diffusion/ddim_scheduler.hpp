// DDIM sampler step, exactly as diffusers' DDIMScheduler (0.21) computes it.
//
// Betas: float32 like diffusers (linspace evaluated in double and rounded to
// float; torch's own float32 linspace may differ from that by 1 ulp in some
// entries, see docs/diffusion.md), alphas_cumprod = cumprod(1 - beta) with a
// double accumulator rounded to float per entry, as torch's CPU cumprod does.
// The per-step scalars (alpha_prod_t, sqrt(1 - alpha_prod_t), the variance,
// sigma_t) are computed in float32 exactly as diffusers' 0-d float32 tensors
// are, and the element-wise update uses the same operation order, so an f32
// run matches a PyTorch f32 run of diffusers to rounding.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "engine/status.hpp"
#include "models/diffusion/ddim_config.hpp"

namespace grasprt::diffusion {

class DdimScheduler {
 public:
  // kInvalidArgument if the config is invalid, num_inference_steps < 1 or
  // > num_train_timesteps, or a selected timestep falls outside [0, T).
  static Result<DdimScheduler> create(const DdimConfig& config, int num_inference_steps = 50);

  const DdimConfig& config() const { return config_; }
  int num_inference_steps() const { return static_cast<int>(timesteps_.size()); }
  // The selected timesteps, in sampling order (descending).
  const std::vector<int>& timesteps() const { return timesteps_; }
  const std::vector<float>& betas() const { return betas_; }
  const std::vector<float>& alphas_cumprod() const { return alphas_cumprod_; }
  float final_alpha_cumprod() const { return final_alpha_cumprod_; }

  // The float32 scalars one step uses (diffusers' names).
  struct Coefficients {
    int prev_timestep = 0;  // t - T / N (integer ratio, as diffusers, for every spacing)
    float alpha_prod_t = 0, alpha_prod_t_prev = 0, beta_prod_t = 0;
    float variance = 0, std_dev_t = 0;
  };
  // kOutOfRange if timestep is outside [0, T); kInvalidArgument if eta < 0.
  Result<Coefficients> coefficients(int timestep, float eta) const;

  // x_{t-1} from the model output at `timestep`. All spans hold the same
  // number of floats; `out` may alias `sample`. `noise` (N(0,1) values) is
  // required when eta > 0 and ignored otherwise. No allocation.
  Status step(std::span<const float> model_output, int timestep, std::span<const float> sample,
              std::span<float> out, float eta = 0.0f, std::span<const float> noise = {},
              bool use_clipped_model_output = false) const;

  // Deterministic per-step eta noise: Philox(seed, stream = step_index).
  static void fill_step_noise(uint64_t seed, int step_index, std::span<float> noise);

 private:
  DdimConfig config_;
  std::vector<float> betas_;
  std::vector<float> alphas_cumprod_;
  float final_alpha_cumprod_ = 1.0f;
  std::vector<int> timesteps_;
};

// The timestep selection alone (diffusers set_timesteps), descending.
Result<std::vector<int>> ddim_timesteps(const DdimConfig& config, int num_inference_steps);

}  // namespace grasprt::diffusion

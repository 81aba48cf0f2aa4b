#include "models/diffusion/ddim_scheduler.hpp"

#include <algorithm>

#include <cmath>
#include <string>

#include "engine/rng.hpp"

// Bit-for-bit parity with PyTorch needs every multiply and add rounded on its
// own: no fused multiply-add contraction (GCC contracts by default in C++).
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

namespace grasprt::diffusion {
namespace {

std::vector<float> linspace_f32(double lo, double hi, int n) {
  std::vector<float> v(static_cast<size_t>(n));
  const double step = n > 1 ? (hi - lo) / (n - 1) : 0.0;
  for (int i = 0; i < n; ++i)
    v[static_cast<size_t>(i)] = static_cast<float>(i == n - 1 ? hi : lo + step * i);
  return v;
}

std::vector<float> make_betas(const DdimConfig& c) {
  const int T = c.num_train_timesteps;
  switch (c.beta_schedule) {
    case BetaSchedule::kLinear:
      return linspace_f32(c.beta_start, c.beta_end, T);
    case BetaSchedule::kScaledLinear: {
      std::vector<float> v = linspace_f32(std::sqrt(c.beta_start), std::sqrt(c.beta_end), T);
      for (float& b : v) b = b * b;  // float32 square, as `** 2` on a float tensor
      return v;
    }
    case BetaSchedule::kSquaredCosCapV2: {
      auto abar = [](double t) {
        const double c0 = std::cos((t + 0.008) / 1.008 * M_PI / 2);
        return c0 * c0;
      };
      std::vector<float> v(static_cast<size_t>(T));
      for (int i = 0; i < T; ++i) {
        const double b =
            1.0 - abar(static_cast<double>(i + 1) / T) / abar(static_cast<double>(i) / T);
        v[static_cast<size_t>(i)] = static_cast<float>(std::min(b, 0.999));
      }
      return v;
    }
  }
  return {};
}

}  // namespace

Result<std::vector<int>> ddim_timesteps(const DdimConfig& c, int n) {
  const int T = c.num_train_timesteps;
  if (n < 1)
    return make_error(ErrorCode::kInvalidArgument, "ddim: num_inference_steps must be >= 1");
  if (n > T)
    return make_error(ErrorCode::kInvalidArgument,
                      "ddim: num_inference_steps " + std::to_string(n) + " > num_train_timesteps " +
                          std::to_string(T));
  std::vector<int> ts;
  switch (c.timestep_spacing) {
    case TimestepSpacing::kLeading: {
      const int ratio = T / n;
      for (int i = n - 1; i >= 0; --i) ts.push_back(i * ratio + c.steps_offset);
      break;
    }
    case TimestepSpacing::kTrailing: {
      // numpy: round(arange(T, 0, -T/n)) - 1, half to even.
      const double ratio = static_cast<double>(T) / n;
      const auto len = static_cast<int64_t>(std::ceil(T / ratio));
      for (int64_t k = 0; k < len; ++k)
        ts.push_back(static_cast<int>(std::nearbyint(T + k * -ratio)) - 1);
      break;
    }
    case TimestepSpacing::kLinspace: {
      // numpy linspace(0, T-1, n): arange(n) * step + 0, last entry exactly T-1.
      const double step = n > 1 ? static_cast<double>(T - 1) / (n - 1) : 0.0;
      for (int i = n - 1; i >= 0; --i) {
        const double x = (i == n - 1 && n > 1) ? T - 1 : i * step;
        ts.push_back(static_cast<int>(std::nearbyint(x)));
      }
      break;
    }
  }
  for (int t : ts) {
    if (t < 0 || t >= T)
      return make_error(ErrorCode::kInvalidArgument,
                        "ddim: selected timestep " + std::to_string(t) + " is outside [0, " +
                            std::to_string(T) + ") (steps_offset too large?)");
  }
  return ts;
}

Result<DdimScheduler> DdimScheduler::create(const DdimConfig& config, int num_inference_steps) {
  GRASPRT_RETURN_IF_ERROR(config.validate());
  DdimScheduler s;
  s.config_ = config;
  GRASPRT_ASSIGN_OR_RETURN(s.timesteps_, ddim_timesteps(config, num_inference_steps));
  s.betas_ = make_betas(config);
  s.alphas_cumprod_.resize(s.betas_.size());
  double acc = 1.0;  // torch's CPU cumprod accumulates float in double
  for (size_t i = 0; i < s.betas_.size(); ++i) {
    acc *= static_cast<double>(1.0f - s.betas_[i]);
    s.alphas_cumprod_[i] = static_cast<float>(acc);
  }
  s.final_alpha_cumprod_ = config.set_alpha_to_one ? 1.0f : s.alphas_cumprod_[0];
  return s;
}

Result<DdimScheduler::Coefficients> DdimScheduler::coefficients(int timestep, float eta) const {
  const int T = config_.num_train_timesteps;
  if (timestep < 0 || timestep >= T)
    return make_error(ErrorCode::kOutOfRange, "ddim: timestep " + std::to_string(timestep) +
                                                  " outside [0, " + std::to_string(T) + ")");
  if (!(eta >= 0.0f)) return make_error(ErrorCode::kInvalidArgument, "ddim: eta must be >= 0");
  Coefficients k;
  k.prev_timestep = timestep - T / num_inference_steps();
  k.alpha_prod_t = alphas_cumprod_[static_cast<size_t>(timestep)];
  k.alpha_prod_t_prev = k.prev_timestep >= 0 ? alphas_cumprod_[static_cast<size_t>(k.prev_timestep)]
                                             : final_alpha_cumprod_;
  k.beta_prod_t = 1.0f - k.alpha_prod_t;
  const float beta_prod_t_prev = 1.0f - k.alpha_prod_t_prev;
  k.variance = (beta_prod_t_prev / k.beta_prod_t) * (1.0f - k.alpha_prod_t / k.alpha_prod_t_prev);
  k.std_dev_t = eta * std::sqrt(k.variance);
  return k;
}

Status DdimScheduler::step(std::span<const float> model_output, int timestep,
                           std::span<const float> sample, std::span<float> out, float eta,
                           std::span<const float> noise, bool use_clipped_model_output) const {
  const size_t n = sample.size();
  if (model_output.size() != n || out.size() != n)
    return make_error(ErrorCode::kShapeMismatch,
                      "ddim step: model_output (" + std::to_string(model_output.size()) +
                          "), sample (" + std::to_string(n) + ") and out (" +
                          std::to_string(out.size()) + ") sizes differ");
  GRASPRT_ASSIGN_OR_RETURN(const Coefficients k, coefficients(timestep, eta));
  const bool add_noise = eta > 0.0f;
  if (add_noise && noise.size() != n)
    return make_error(ErrorCode::kShapeMismatch, "ddim step: eta > 0 needs " + std::to_string(n) +
                                                     " noise values, got " +
                                                     std::to_string(noise.size()));
  const float sqrt_a = std::sqrt(k.alpha_prod_t);
  const float sqrt_b = std::sqrt(k.beta_prod_t);
  const float sqrt_a_prev = std::sqrt(k.alpha_prod_t_prev);
  const float dir = std::sqrt(1.0f - k.alpha_prod_t_prev - k.std_dev_t * k.std_dev_t);
  const bool clip = config_.clip_sample;
  const auto range = static_cast<float>(config_.clip_sample_range);
  const PredictionType pt = config_.prediction_type;
  for (size_t i = 0; i < n; ++i) {
    const float x = sample[i];
    const float m = model_output[i];
    float x0 = 0, eps = 0;
    switch (pt) {
      case PredictionType::kEpsilon:
        x0 = (x - sqrt_b * m) / sqrt_a;
        eps = m;
        break;
      case PredictionType::kSample:
        x0 = m;
        eps = (x - sqrt_a * x0) / sqrt_b;
        break;
      case PredictionType::kVPrediction:
        x0 = sqrt_a * x - sqrt_b * m;
        eps = sqrt_a * m + sqrt_b * x;
        break;
    }
    if (clip) x0 = std::min(std::max(x0, -range), range);
    if (use_clipped_model_output) eps = (x - sqrt_a * x0) / sqrt_b;
    float prev = sqrt_a_prev * x0 + dir * eps;
    if (add_noise) prev = prev + k.std_dev_t * noise[i];
    out[i] = prev;
  }
  return Status::ok();
}

void DdimScheduler::fill_step_noise(uint64_t seed, int step_index, std::span<float> noise) {
  Philox(seed, static_cast<uint64_t>(step_index)).fill_normal(noise.data(), noise.size());
}

}  // namespace grasprt::diffusion

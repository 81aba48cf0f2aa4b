// DDIMScheduler configuration with diffusers' field names and defaults
// (scheduler_config.json of a diffusers pipeline).
#pragma once

#include <string>

#include "engine/status.hpp"

namespace grasprt::diffusion {

enum class BetaSchedule { kLinear, kScaledLinear, kSquaredCosCapV2 };
enum class TimestepSpacing { kLeading, kTrailing, kLinspace };
enum class PredictionType { kEpsilon, kSample, kVPrediction };

struct DdimConfig {
  int num_train_timesteps = 1000;
  double beta_start = 0.0001;
  double beta_end = 0.02;
  BetaSchedule beta_schedule = BetaSchedule::kLinear;
  bool clip_sample = true;
  double clip_sample_range = 1.0;
  bool set_alpha_to_one = true;
  int steps_offset = 0;
  PredictionType prediction_type = PredictionType::kEpsilon;
  TimestepSpacing timestep_spacing = TimestepSpacing::kLeading;
  // Not modelled (diffusers' dynamic thresholding, zero-SNR rescale): a config
  // that enables them is rejected by validate().
  bool thresholding = false;
  bool rescale_betas_zero_snr = false;

  // kInvalidArgument naming the field: T < 1, betas outside (0, 1) or
  // start > end, clip range <= 0, offset < 0; kUnsupported for thresholding.
  Status validate() const;
};

// Parses a diffusers scheduler JSON object. Unknown keys (e.g. "_class_name",
// PNDM's "skip_prk_steps") are ignored; known keys with the wrong type or an
// unknown enum string are kInvalidArgument naming the key. Validates.
Result<DdimConfig> parse_ddim_config(const std::string& json_text);
// The inverse, with diffusers' key names and strings.
std::string ddim_config_to_json(const DdimConfig& config);

const char* to_string(BetaSchedule v);
const char* to_string(TimestepSpacing v);
const char* to_string(PredictionType v);

}  // namespace grasprt::diffusion

#include "models/diffusion/ddim_config.hpp"

#include <nlohmann/json.hpp>

#include "models/diffusion/json_fields.hpp"

namespace grasprt::diffusion {

const char* to_string(BetaSchedule v) {
  switch (v) {
    case BetaSchedule::kLinear:
      return "linear";
    case BetaSchedule::kScaledLinear:
      return "scaled_linear";
    case BetaSchedule::kSquaredCosCapV2:
      return "squaredcos_cap_v2";
  }
  return "?";
}
const char* to_string(TimestepSpacing v) {
  switch (v) {
    case TimestepSpacing::kLeading:
      return "leading";
    case TimestepSpacing::kTrailing:
      return "trailing";
    case TimestepSpacing::kLinspace:
      return "linspace";
  }
  return "?";
}
const char* to_string(PredictionType v) {
  switch (v) {
    case PredictionType::kEpsilon:
      return "epsilon";
    case PredictionType::kSample:
      return "sample";
    case PredictionType::kVPrediction:
      return "v_prediction";
  }
  return "?";
}

Status DdimConfig::validate() const {
  auto bad = [](const std::string& m) {
    return make_error(ErrorCode::kInvalidArgument, "ddim config: " + m);
  };
  if (num_train_timesteps < 1) return bad("num_train_timesteps must be >= 1");
  if (beta_schedule != BetaSchedule::kSquaredCosCapV2) {
    if (!(beta_start > 0 && beta_start < 1)) return bad("beta_start must be in (0, 1)");
    if (!(beta_end > 0 && beta_end < 1)) return bad("beta_end must be in (0, 1)");
    if (beta_start > beta_end) return bad("beta_start > beta_end");
  }
  if (clip_sample && !(clip_sample_range > 0)) return bad("clip_sample_range must be > 0");
  if (steps_offset < 0 || steps_offset >= num_train_timesteps)
    return bad("steps_offset out of [0, num_train_timesteps)");
  if (thresholding)
    return make_error(ErrorCode::kUnsupported, "ddim config: thresholding is not supported");
  if (rescale_betas_zero_snr)
    return make_error(ErrorCode::kUnsupported,
                      "ddim config: rescale_betas_zero_snr is not supported");
  return Status::ok();
}

Result<DdimConfig> parse_ddim_config(const std::string& json_text) {
  GRASPRT_ASSIGN_OR_RETURN(nlohmann::json j, parse_json_object(json_text, "ddim config"));
  DdimConfig c;
  JsonFields f(j, "ddim config");
  GRASPRT_RETURN_IF_ERROR(f.get_int("num_train_timesteps", &c.num_train_timesteps));
  GRASPRT_RETURN_IF_ERROR(f.get_double("beta_start", &c.beta_start));
  GRASPRT_RETURN_IF_ERROR(f.get_double("beta_end", &c.beta_end));
  GRASPRT_RETURN_IF_ERROR(f.get_bool("clip_sample", &c.clip_sample));
  GRASPRT_RETURN_IF_ERROR(f.get_double("clip_sample_range", &c.clip_sample_range));
  GRASPRT_RETURN_IF_ERROR(f.get_bool("set_alpha_to_one", &c.set_alpha_to_one));
  GRASPRT_RETURN_IF_ERROR(f.get_int("steps_offset", &c.steps_offset));
  GRASPRT_RETURN_IF_ERROR(f.get_bool("thresholding", &c.thresholding));
  GRASPRT_RETURN_IF_ERROR(f.get_bool("rescale_betas_zero_snr", &c.rescale_betas_zero_snr));
  GRASPRT_RETURN_IF_ERROR(f.get_enum("beta_schedule", &c.beta_schedule,
                                     {{"linear", BetaSchedule::kLinear},
                                      {"scaled_linear", BetaSchedule::kScaledLinear},
                                      {"squaredcos_cap_v2", BetaSchedule::kSquaredCosCapV2}}));
  GRASPRT_RETURN_IF_ERROR(f.get_enum("timestep_spacing", &c.timestep_spacing,
                                     {{"leading", TimestepSpacing::kLeading},
                                      {"trailing", TimestepSpacing::kTrailing},
                                      {"linspace", TimestepSpacing::kLinspace}}));
  GRASPRT_RETURN_IF_ERROR(f.get_enum("prediction_type", &c.prediction_type,
                                     {{"epsilon", PredictionType::kEpsilon},
                                      {"sample", PredictionType::kSample},
                                      {"v_prediction", PredictionType::kVPrediction}}));
  if (j.contains("trained_betas") && !j["trained_betas"].is_null())
    return make_error(ErrorCode::kUnsupported, "ddim config: trained_betas is not supported");
  GRASPRT_RETURN_IF_ERROR(c.validate());
  return c;
}

std::string ddim_config_to_json(const DdimConfig& c) {
  nlohmann::json j;
  j["_class_name"] = "DDIMScheduler";
  j["num_train_timesteps"] = c.num_train_timesteps;
  j["beta_start"] = c.beta_start;
  j["beta_end"] = c.beta_end;
  j["beta_schedule"] = to_string(c.beta_schedule);
  j["clip_sample"] = c.clip_sample;
  j["clip_sample_range"] = c.clip_sample_range;
  j["set_alpha_to_one"] = c.set_alpha_to_one;
  j["steps_offset"] = c.steps_offset;
  j["prediction_type"] = to_string(c.prediction_type);
  j["timestep_spacing"] = to_string(c.timestep_spacing);
  j["thresholding"] = c.thresholding;
  j["rescale_betas_zero_snr"] = c.rescale_betas_zero_snr;
  return j.dump();
}

}  // namespace grasprt::diffusion

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "engine/rng.hpp"
#include "models/diffusion/ddim_scheduler.hpp"
#include "tests/diffusion/diffusion_test_util.hpp"

namespace grasprt::diffusion {
namespace {

using testutil::load_f64;
using testutil::load_i64;

std::vector<float> normal(size_t n, uint64_t seed, float scale) {
  std::vector<float> v(n);
  Philox(seed).fill_normal(v.data(), n);
  for (float& x : v) x *= scale;
  return v;
}

struct Case {
  std::string name;
  DdimConfig config;
  int steps = 50;
  float eta = 0.0f;
  bool clipped = false;
};

std::vector<Case> all_cases() {
  std::vector<Case> cases;
  const BetaSchedule schedules[] = {BetaSchedule::kLinear, BetaSchedule::kScaledLinear,
                                    BetaSchedule::kSquaredCosCapV2};
  const TimestepSpacing spacings[] = {TimestepSpacing::kLeading, TimestepSpacing::kTrailing,
                                      TimestepSpacing::kLinspace};
  const PredictionType preds[] = {PredictionType::kEpsilon, PredictionType::kSample,
                                  PredictionType::kVPrediction};
  for (auto b : schedules)
    for (auto s : spacings)
      for (auto p : preds) {
        Case c;
        c.config.beta_schedule = b;
        c.config.timestep_spacing = s;
        c.config.prediction_type = p;
        if (b == BetaSchedule::kScaledLinear) {  // the SD schedule
          c.config.beta_start = 0.00085;
          c.config.beta_end = 0.012;
          c.config.steps_offset = 1;
          c.config.set_alpha_to_one = false;
          c.config.clip_sample = false;
        }
        c.name = std::string(to_string(b)) + "_" + to_string(s) + "_" + to_string(p);
        cases.push_back(c);
      }
  Case eta;  // eta > 0 with injected noise, clip range != 1, clipped model output
  eta.name = "eta_clip";
  eta.config.clip_sample_range = 0.5;
  eta.eta = 0.7f;
  eta.clipped = true;
  eta.steps = 20;
  cases.push_back(eta);
  Case odd;  // a step count that does not divide T, with offset
  odd.name = "odd_steps";
  odd.config.steps_offset = 3;
  odd.config.timestep_spacing = TimestepSpacing::kTrailing;
  odd.steps = 37;
  odd.eta = 1.0f;
  cases.push_back(odd);
  Case few;
  few.name = "linspace_7";
  few.config.timestep_spacing = TimestepSpacing::kLinspace;
  few.steps = 7;
  cases.push_back(few);
  return cases;
}

nlohmann::json config_json(const DdimConfig& c) {
  return nlohmann::json::parse(ddim_config_to_json(c));
}

TEST(Ddim, MatchesDiffusersFormulasForEveryScheduleSpacingAndPrediction) {
  const std::string dir = grasprt::testing::temp_dir();
  const size_t n = 4 * 8 * 8;
  const auto sample = normal(n, 1, 1.0f);
  const auto model_output = normal(n, 2, 1.0f);
  const auto noise = normal(n, 3, 1.0f);
  testutil::save_f32(dir + "/sample.npy", sample, {4, 8, 8});
  testutil::save_f32(dir + "/model_output.npy", model_output, {4, 8, 8});
  testutil::save_f32(dir + "/noise.npy", noise, {4, 8, 8});
  const auto cases = all_cases();
  nlohmann::json spec;
  spec["sample"] = dir + "/sample.npy";
  spec["model_output"] = dir + "/model_output.npy";
  spec["noise"] = dir + "/noise.npy";
  for (const auto& c : cases) {
    nlohmann::json cj;
    cj["name"] = c.name;
    cj["config"] = config_json(c.config);
    cj["config"].erase("_class_name");
    cj["steps"] = c.steps;
    cj["eta"] = c.eta;
    cj["use_clipped_model_output"] = c.clipped;
    auto sched = DdimScheduler::create(c.config, c.steps);
    ASSERT_TRUE(sched.is_ok()) << sched.status().to_string();
    const std::string apath = dir + "/" + c.name + "_cpp_alphas.npy";
    testutil::save_f32(apath, sched->alphas_cumprod(),
                       {static_cast<int64_t>(sched->alphas_cumprod().size())});
    cj["alphas"] = apath;
    spec["cases"].push_back(cj);
  }
  std::ofstream(dir + "/cases.json") << spec.dump();
  testutil::run_oracle("tests/diffusion/ddim_reference.py", {dir + "/cases.json", dir});

  double worst_alpha = 0, worst_step = 0;
  size_t bit_mismatches = 0;
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    auto s = DdimScheduler::create(c.config, c.steps);
    ASSERT_TRUE(s.is_ok()) << s.status().to_string();
    const auto ref_ts = load_i64(dir + "/" + c.name + "_timesteps.npy");
    ASSERT_EQ(ref_ts.size(), s->timesteps().size());
    for (size_t i = 0; i < ref_ts.size(); ++i)
      EXPECT_EQ(ref_ts[i], s->timesteps()[i]) << "index " << i;
    const auto ref_alphas = load_f64(dir + "/" + c.name + "_alphas.npy");
    double a_err = testutil::rel_l2(s->alphas_cumprod(), ref_alphas);
    worst_alpha = std::max(worst_alpha, a_err);
    EXPECT_LE(a_err, 2e-7);
    const auto ref_steps = load_f64(dir + "/" + c.name + "_steps.npy");
    const auto same_steps = load_f64(dir + "/" + c.name + "_steps_same_alphas.npy");
    ASSERT_EQ(same_steps.size(), ref_steps.size());
    ASSERT_EQ(ref_steps.size(), n * ref_ts.size());
    std::vector<float> out(n);
    for (size_t i = 0; i < ref_ts.size(); ++i) {
      ASSERT_TRUE(
          s->step(model_output, s->timesteps()[i], sample, out, c.eta, noise, c.clipped).is_ok());
      const std::vector<double> ref(ref_steps.begin() + static_cast<long>(i * n),
                                    ref_steps.begin() + static_cast<long>((i + 1) * n));
      const double e = testutil::rel_l2(out, ref);
      worst_step = std::max(worst_step, e);
      EXPECT_LE(e, 1e-6) << "step " << i << " t=" << s->timesteps()[i];
      // With the same alphas the float32 step arithmetic is diffusers' bit for bit.
      for (size_t k = 0; k < n; ++k) {
        if (static_cast<double>(out[k]) != same_steps[i * n + k]) ++bit_mismatches;
      }
    }
  }
  EXPECT_EQ(bit_mismatches, 0u);
  std::printf(
      "ddim: worst alphas_cumprod rel L2 %.3e, worst step rel L2 %.3e over %zu cases; "
      "%zu bit mismatches with equal alphas\n",
      worst_alpha, worst_step, cases.size(), bit_mismatches);
}

TEST(Ddim, SharedDiffusersTimesteps) {
  const auto ref = load_i64(testutil::shared_reference_dir() + "/ddim_timesteps.npy");
  ASSERT_EQ(ref.size(), 50u);
  std::ifstream f(testutil::shared_reference_dir() + "/meta.json");
  const auto meta = nlohmann::json::parse(f);
  auto cfg = parse_ddim_config(meta["ddim"].dump());
  ASSERT_TRUE(cfg.is_ok()) << cfg.status().to_string();
  auto s = DdimScheduler::create(*cfg);
  ASSERT_TRUE(s.is_ok());
  for (size_t i = 0; i < ref.size(); ++i) EXPECT_EQ(s->timesteps()[i], ref[i]);
  EXPECT_EQ(s->timesteps().front(), 981);
  EXPECT_EQ(s->timesteps().back(), 1);
}

TEST(Ddim, KnownValues) {
  DdimConfig sd;
  sd.beta_start = 0.00085;
  sd.beta_end = 0.012;
  sd.beta_schedule = BetaSchedule::kScaledLinear;
  auto s = DdimScheduler::create(sd).value();
  // peers.md section 3.1 computed values.
  EXPECT_NEAR(s.alphas_cumprod()[0], 0.999150, 1e-6);
  EXPECT_NEAR(s.alphas_cumprod()[1], 0.998296, 1e-6);
  EXPECT_NEAR(s.alphas_cumprod()[981], 0.005776, 1e-6);
  EXPECT_NEAR(s.alphas_cumprod()[999], 0.004660, 1e-6);
  sd.timestep_spacing = TimestepSpacing::kTrailing;
  auto tr = ddim_timesteps(sd, 50).value();
  EXPECT_EQ(tr.front(), 999);
  EXPECT_EQ(tr[1], 979);
  EXPECT_EQ(tr.back(), 19);
  sd.timestep_spacing = TimestepSpacing::kLinspace;
  auto ls = ddim_timesteps(sd, 50).value();
  EXPECT_EQ(ls.front(), 999);
  EXPECT_EQ(ls[2], 958);
  EXPECT_EQ(ls.back(), 0);
}

TEST(Ddim, EtaNoiseIsSeededAndDeterministic) {
  std::vector<float> a(100), b(100), c(100);
  DdimScheduler::fill_step_noise(7, 3, a);
  DdimScheduler::fill_step_noise(7, 3, b);
  DdimScheduler::fill_step_noise(7, 4, c);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(Ddim, RejectsBadInput) {
  DdimConfig c;
  EXPECT_EQ(DdimScheduler::create(c, 0).status().code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(DdimScheduler::create(c, 1001).status().code(), ErrorCode::kInvalidArgument);
  c.steps_offset = 999;  // leading: 0 + 999, 20 + 999 ... > T-1
  auto r = DdimScheduler::create(c, 50);
  EXPECT_EQ(r.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("outside"), std::string::npos);
  c = DdimConfig{};
  c.thresholding = true;
  EXPECT_EQ(DdimScheduler::create(c).status().code(), ErrorCode::kUnsupported);
  auto s = DdimScheduler::create(DdimConfig{}).value();
  std::vector<float> x(8), m(8), out(7);
  EXPECT_EQ(s.step(m, 981, x, out).code(), ErrorCode::kShapeMismatch);
  out.resize(8);
  EXPECT_EQ(s.step(m, 1000, x, out).code(), ErrorCode::kOutOfRange);
  EXPECT_EQ(s.step(m, 981, x, out, 0.5f).code(), ErrorCode::kShapeMismatch);  // eta > 0, no noise
  EXPECT_TRUE(s.step(m, 981, x, out).is_ok());
}

TEST(DdimConfig, ParsesDiffusersJsonAndNamesBadKeys) {
  auto c = parse_ddim_config(
      R"({"_class_name": "PNDMScheduler", "beta_start": 0.00085, "beta_end": 0.012,
      "beta_schedule": "scaled_linear", "clip_sample": false, "set_alpha_to_one": false, "skip_prk_steps": true,
      "steps_offset": 1, "num_train_timesteps": 1000, "trained_betas": null})");
  ASSERT_TRUE(c.is_ok()) << c.status().to_string();
  EXPECT_EQ(c->beta_schedule, BetaSchedule::kScaledLinear);
  EXPECT_EQ(c->steps_offset, 1);
  EXPECT_FALSE(c->clip_sample);
  EXPECT_EQ(c->timestep_spacing, TimestepSpacing::kLeading);
  auto round = parse_ddim_config(ddim_config_to_json(*c));
  ASSERT_TRUE(round.is_ok());
  EXPECT_EQ(round->beta_end, c->beta_end);
  auto bad = parse_ddim_config(R"({"beta_schedule": "cosine"})");
  EXPECT_EQ(bad.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("beta_schedule"), std::string::npos);
  bad = parse_ddim_config(R"({"steps_offset": "one"})");
  EXPECT_NE(bad.status().message().find("steps_offset"), std::string::npos);
  EXPECT_EQ(parse_ddim_config("[1]").status().code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(parse_ddim_config("{").status().code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(parse_ddim_config(R"({"beta_start": 0.5, "beta_end": 0.1})").status().code(),
            ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace grasprt::diffusion

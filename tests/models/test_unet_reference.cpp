// The U-Net, DDIM run and attention-guided run against real diffusers 0.21
// outputs (shared/reference/diffusers, computed in float64 from the same f32
// weights).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "kernels/concat.hpp"
#include "models/diffusion/ddim_config.hpp"
#include "models/diffusion/ddim_sampler.hpp"
#include "models/diffusion/ddim_scheduler.hpp"
#include "models/diffusion/unet2d_condition.hpp"
#include "tests/models/models_test_util.hpp"

namespace grasprt::testing {
namespace {

using diffusion::UNet2DConditionModel;

struct RefUnet {
  weights::WeightsFile file;
  std::unique_ptr<UNet2DConditionModel> unet;
};

RefUnet& ref_unet() {
  static RefUnet r = [] {
    RefUnet x;
    auto f = weights::WeightsFile::open(reference_unet_grw());
    EXPECT_TRUE(f.is_ok()) << f.status().to_string();
    x.file = f.value();
    auto u = UNet2DConditionModel::load(x.file, "unet");
    EXPECT_TRUE(u.is_ok()) << u.status().to_string();
    if (u) x.unet = std::move(u).value();
    return x;
  }();
  return r;
}

Tensor cat_cond(const Tensor& z, const Tensor& cond) {
  Tensor y = Tensor::empty(Shape{z.dim(0), z.dim(1) + cond.dim(1), z.dim(2), z.dim(3)}, DType::kF32)
                 .value();
  const Tensor xs[2] = {z, cond};
  EXPECT_TRUE(kernels::concat_channels(xs, y).is_ok());
  return y;
}

TEST(UNetReference, ForwardMatchesDiffusers) {
  RefUnet& r = ref_unet();
  ASSERT_TRUE(r.unet);
  const Tensor z = load_npy_f32(kDiffusersRef + "fwd_latent.npy");
  const Tensor cond = load_npy_f32(kDiffusersRef + "fwd_cond.npy");
  const Tensor ctx = load_npy_f32(kDiffusersRef + "fwd_context.npy");
  const Tensor want = read_npy(kDiffusersRef + "fwd_eps_f64.npy").value();
  const double t = load_json(kDiffusersRef + "meta.json")["fwd_timestep"].get<double>();
  auto eps = r.unet->forward(cat_cond(z, cond), t, ctx);
  ASSERT_TRUE(eps.is_ok()) << eps.status().to_string();
  const double err = rel_l2(eps.value(), want);
  std::printf("U-Net forward vs diffusers: rel L2 %.3g\n", err);
  EXPECT_LE(err, 1e-5);
}

diffusion::DdimScheduler reference_scheduler() {
  auto cfg = diffusion::parse_ddim_config(load_json(kDiffusersRef + "meta.json")["ddim"].dump());
  EXPECT_TRUE(cfg.is_ok()) << cfg.status().to_string();
  auto s = diffusion::DdimScheduler::create(cfg.value(), 50);
  EXPECT_TRUE(s.is_ok());
  return s.value();
}

TEST(UNetReference, DdimRunMatchesDiffusers) {
  RefUnet& r = ref_unet();
  ASSERT_TRUE(r.unet);
  const diffusion::DdimScheduler sched = reference_scheduler();
  Tensor z = load_npy_f32(kDiffusersRef + "ddim_init_latent.npy").clone().value();
  const Tensor cond = load_npy_f32(kDiffusersRef + "fwd_cond.npy");
  const Tensor ctx = load_npy_f32(kDiffusersRef + "fwd_context.npy");
  const Tensor want = read_npy(kDiffusersRef + "ddim_final_f64.npy").value();
  const Tensor want_ts =
      read_npy(kDiffusersRef + "ddim_timesteps.npy").value().to(DType::kI64).value();
  ASSERT_EQ(static_cast<int64_t>(sched.timesteps().size()), want_ts.numel());
  for (size_t i = 0; i < sched.timesteps().size(); ++i)
    ASSERT_EQ(sched.timesteps()[i], want_ts.data<int64_t>()[i]);
  const auto n = static_cast<size_t>(z.numel());
  for (int t : sched.timesteps()) {
    auto eps = r.unet->forward(cat_cond(z, cond), t, ctx);
    ASSERT_TRUE(eps.is_ok()) << eps.status().to_string();
    std::span<float> zs(z.data<float>(), n);
    ASSERT_TRUE(sched.step({eps->data<float>(), n}, t, zs, zs).is_ok());
  }
  const double err = rel_l2(z, want);
  std::printf("DDIM 50-step run vs diffusers: rel L2 %.3g\n", err);
  EXPECT_LE(err, 1e-5);
}

diffusion::GuidanceSpec reference_guidance() {
  const nlohmann::json meta = load_json(kDiffusersRef + "meta.json");
  diffusion::GuidanceSpec g;
  g.key_tokens = meta["key_tokens"].get<std::vector<int>>();
  g.corner_cells = meta["corner_cells"].get<std::vector<int>>();
  g.steps = meta["guided_steps"].get<std::vector<int>>();
  g.loss.lambda = meta["lam"].get<double>();
  return g;
}

TEST(UNetReference, GuidedRunMatchesDiffusers) {
  RefUnet& r = ref_unet();
  ASSERT_TRUE(r.unet);
  const diffusion::DdimScheduler sched = reference_scheduler();
  const Tensor z0 = load_npy_f32(kDiffusersRef + "ddim_init_latent.npy");
  const Tensor cond = load_npy_f32(kDiffusersRef + "fwd_cond.npy");
  const Tensor ctx = load_npy_f32(kDiffusersRef + "fwd_context.npy");
  const nlohmann::json meta = load_json(kDiffusersRef + "meta.json");
  const diffusion::GuidanceSpec spec = reference_guidance();
  diffusion::DdimRunOptions opt;
  opt.guidance = &spec;
  std::vector<diffusion::GuidedStepRecord> rec;
  auto z = diffusion::ddim_run(*r.unet, sched, z0, cond, ctx, opt, nullptr, &rec);
  ASSERT_TRUE(z.is_ok()) << z.status().to_string();
  ASSERT_EQ(rec.size(), 3u);
  const char* names[] = {"guided_step00_grad_f64.npy", "guided_step10_grad_f64.npy",
                         "guided_step20_grad_f64.npy"};
  for (size_t i = 0; i < 3; ++i) {
    const nlohmann::json& m = meta["steps"][i];
    EXPECT_EQ(rec[i].step, m["step"].get<int>());
    EXPECT_EQ(rec[i].timestep, m["t"].get<int>());
    EXPECT_NEAR(rec[i].alpha, m["alpha"].get<double>(), 1e-12);
    const double eL = std::abs(rec[i].loss.loss - m["L"].get<double>()) / m["L"].get<double>();
    const double eT =
        std::abs(rec[i].loss.text_loss - m["L_T"].get<double>()) / m["L_T"].get<double>();
    const double eI =
        std::abs(rec[i].loss.image_loss - m["L_I"].get<double>()) / m["L_I"].get<double>();
    const Tensor want = read_npy(kDiffusersRef + names[i]).value();
    const double eg = rel_l2(rec[i].grad, want);
    std::printf(
        "guided step %d: L %.10f (rel err %.2g), L_T rel %.2g, L_I rel %.2g, grad rel L2 %.3g\n",
        rec[i].step, rec[i].loss.loss, eL, eT, eI, eg);
    EXPECT_LE(eL, 1e-5);
    EXPECT_LE(eT, 1e-5);
    EXPECT_LE(eI, 1e-5);
    EXPECT_LE(eg, 1e-4);
  }
  const Tensor want = read_npy(kDiffusersRef + "guided_final_f64.npy").value();
  const double err = rel_l2(z.value(), want);
  const double vs_unguided =
      rel_l2(z.value(), read_npy(kDiffusersRef + "ddim_final_f64.npy").value());
  std::printf("guided 50-step run vs diffusers: rel L2 %.3g (vs the unguided reference %.3g)\n",
              err, vs_unguided);
  EXPECT_LE(err, 1e-5);
  // The guidance moves the result by far more than the tolerance.
  EXPECT_GE(vs_unguided, 20 * 1e-5);
}

TEST(UNetReference, GuidanceGradIsDeterministicAndNeedsA16x16Layer) {
  RefUnet& r = ref_unet();
  ASSERT_TRUE(r.unet);
  const Tensor z = load_npy_f32(kDiffusersRef + "ddim_init_latent.npy");
  const Tensor cond = load_npy_f32(kDiffusersRef + "fwd_cond.npy");
  const Tensor ctx = load_npy_f32(kDiffusersRef + "fwd_context.npy");
  const diffusion::GuidanceSpec spec = reference_guidance();
  Tape tape;
  auto a = diffusion::attention_guidance_grad(*r.unet, tape, z, cond, 981, ctx, spec);
  auto b = diffusion::attention_guidance_grad(*r.unet, tape, z, cond, 981, ctx, spec);
  ASSERT_TRUE(a.is_ok() && b.is_ok()) << a.status().to_string();
  // Same inputs, same tape reused: bit-identical gradients and losses.
  EXPECT_EQ(std::memcmp(a->grad.raw(), b->grad.raw(), a->grad.nbytes()), 0);
  EXPECT_EQ(a->loss.loss, b->loss.loss);
  EXPECT_EQ(a->cross_layers, 5);
  EXPECT_EQ(a->self_layers, 5);
  // An 8x8 latent has no 16x16 attention level.
  const Tensor z8 = random_tensor(Shape{1, 4, 8, 8}, 1);
  const Tensor c8 = random_tensor(Shape{1, 4, 8, 8}, 2);
  auto bad = diffusion::attention_guidance_grad(*r.unet, tape, z8, c8, 981, ctx, spec);
  ASSERT_FALSE(bad.is_ok());
  EXPECT_EQ(bad.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("16x16"), std::string::npos) << bad.status().message();
}

// A DdimMemory kept across runs (what a caller sampling many times does)
// gives the bits of fresh memory, and the later run records no plan.
TEST(UNetReference, ReusedDdimMemoryIsBitIdenticalToFreshMemory) {
  RefUnet& r = ref_unet();
  ASSERT_TRUE(r.unet);
  auto cfg = diffusion::parse_ddim_config(load_json(kDiffusersRef + "meta.json")["ddim"].dump());
  ASSERT_TRUE(cfg.is_ok());
  auto sched = diffusion::DdimScheduler::create(cfg.value(), 8);
  ASSERT_TRUE(sched.is_ok());
  const Tensor z0 = load_npy_f32(kDiffusersRef + "ddim_init_latent.npy");
  const Tensor cond = load_npy_f32(kDiffusersRef + "fwd_cond.npy");
  const Tensor ctx = load_npy_f32(kDiffusersRef + "fwd_context.npy");
  diffusion::GuidanceSpec spec = reference_guidance();
  spec.steps = {0, 3};
  diffusion::DdimRunOptions opt;
  opt.guidance = &spec;
  std::vector<diffusion::GuidedStepRecord> rec_fresh, rec_a, rec_b;
  auto fresh = diffusion::ddim_run(*r.unet, sched.value(), z0, cond, ctx, opt, nullptr, &rec_fresh);
  diffusion::DdimMemory mem;
  auto a = diffusion::ddim_run(*r.unet, sched.value(), z0, cond, ctx, opt, mem, nullptr, &rec_a);
  ASSERT_TRUE(fresh.is_ok() && a.is_ok()) << fresh.status().to_string();
  const int64_t unet_rec = mem.unet.plan.recordings(),
                guided_rec = mem.guided.unet.plan.recordings();
  const int64_t tape_allocs = mem.guided.tape.allocations();
  auto b = diffusion::ddim_run(*r.unet, sched.value(), z0, cond, ctx, opt, mem, nullptr, &rec_b);
  ASSERT_TRUE(b.is_ok()) << b.status().to_string();
  EXPECT_EQ(std::memcmp(a->raw(), fresh->raw(), fresh->nbytes()), 0);
  EXPECT_EQ(std::memcmp(b->raw(), fresh->raw(), fresh->nbytes()), 0);
  ASSERT_EQ(rec_b.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(std::memcmp(rec_b[i].grad.raw(), rec_fresh[i].grad.raw(), rec_fresh[i].grad.nbytes()),
              0);
    EXPECT_EQ(rec_b[i].loss.loss, rec_fresh[i].loss.loss);
  }
  EXPECT_EQ(unet_rec, 1);
  EXPECT_EQ(guided_rec, 1);
  EXPECT_EQ(mem.unet.plan.recordings(), unet_rec);
  EXPECT_EQ(mem.guided.unet.plan.recordings(), guided_rec);
  EXPECT_EQ(mem.guided.tape.allocations(), tape_allocs);
  // The one-shot run borrows the tape's saves (GuidanceMemory's default);
  // memory that copies them gives the same bits.
  diffusion::DdimMemory copying;
  copying.guided.borrow_saves = false;
  std::vector<diffusion::GuidedStepRecord> rec_c;
  auto c =
      diffusion::ddim_run(*r.unet, sched.value(), z0, cond, ctx, opt, copying, nullptr, &rec_c);
  ASSERT_TRUE(c.is_ok()) << c.status().to_string();
  EXPECT_EQ(std::memcmp(c->raw(), fresh->raw(), fresh->nbytes()), 0);
  ASSERT_EQ(rec_c.size(), 2u);
  for (size_t i = 0; i < 2; ++i)
    EXPECT_EQ(std::memcmp(rec_c[i].grad.raw(), rec_fresh[i].grad.raw(), rec_fresh[i].grad.nbytes()),
              0);
  // the guidance moved the result: the comparison is not between two no-ops
  diffusion::DdimRunOptions plain;
  auto unguided = diffusion::ddim_run(*r.unet, sched.value(), z0, cond, ctx, plain, mem);
  ASSERT_TRUE(unguided.is_ok());
  EXPECT_GT(rel_l2(b.value(), unguided.value()), 1e-5);
}

}  // namespace
}  // namespace grasprt::testing

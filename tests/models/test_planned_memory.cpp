// Planned activation memory (models/diffusion/activation_plan.hpp): after
// warm-up a U-Net forward and a guided step allocate nothing, and planned
// results are bit-identical to the unplanned (allocate-per-op) path.
//
// Allocations are counted two ways: every C++ operator new in this test
// binary (replaced below; counted only inside a window) and every engine
// AlignedBuffer (aligned_allocation_count), which is where tensors, kernel
// scratch and packed operands come from.
#include <gtest/gtest.h>

#include <execinfo.h>
#include <unistd.h>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <new>

#include "engine/aligned_buffer.hpp"
#include "kernels/concat.hpp"
#include "models/diffusion/attention_guidance.hpp"
#include "models/diffusion/autoencoder_kl.hpp"
#include "models/diffusion/clip_text_model.hpp"
#include "models/diffusion/random_weights.hpp"
#include "models/diffusion/unet2d_condition.hpp"
#include "tests/models/models_test_util.hpp"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<int64_t> g_news{0};
void* counted_alloc(std::size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) {
    g_news.fetch_add(1, std::memory_order_relaxed);
    if (std::getenv("GRASPRT_TRACE_NEW")) {  // debugging aid: where the allocation came from
      void* b[8];
      backtrace_symbols_fd(b, backtrace(b, 8), 2);
    }
  }
  void* p = std::malloc(n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
void* counted_aligned(std::size_t n, std::align_val_t a) {
  if (g_counting.load(std::memory_order_relaxed)) g_news.fetch_add(1, std::memory_order_relaxed);
  const auto al = static_cast<std::size_t>(a);
  void* p = std::aligned_alloc(al, (n + al - 1) / al * al);
  if (!p) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(std::size_t n) {
  return counted_alloc(n);
}
void* operator new[](std::size_t n) {
  return counted_alloc(n);
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  try {
    return counted_alloc(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new(std::size_t n, std::align_val_t a) {
  return counted_aligned(n, a);
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return counted_aligned(n, a);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}

namespace grasprt::testing {
namespace {

struct AllocWindow {
  int64_t news0, aligned0;
  AllocWindow() : news0(g_news.load()), aligned0(aligned_allocation_count()) { g_counting = true; }
  // {operator new calls, AlignedBuffer allocations} since construction.
  std::pair<int64_t, int64_t> stop() {
    g_counting = false;
    return {g_news.load() - news0, aligned_allocation_count() - aligned0};
  }
};

struct Fixture {
  weights::WeightsFile file;
  std::unique_ptr<diffusion::UNet2DConditionModel> unet;
  Tensor z, cond, ctx, sample;
  diffusion::GuidanceSpec spec;
};

Fixture& fixture() {
  static Fixture f = [] {
    Fixture x;
    x.file = weights::WeightsFile::open(reference_unet_grw()).value();
    auto u = diffusion::UNet2DConditionModel::load(x.file, "unet");
    EXPECT_TRUE(u.is_ok()) << u.status().to_string();
    if (u) x.unet = std::move(u).value();
    x.z = load_npy_f32(kDiffusersRef + "ddim_init_latent.npy");
    x.cond = load_npy_f32(kDiffusersRef + "fwd_cond.npy");
    x.ctx = load_npy_f32(kDiffusersRef + "fwd_context.npy");
    x.sample = diffusion::unet_sample(x.z, x.cond).value();
    const nlohmann::json meta = load_json(kDiffusersRef + "meta.json");
    x.spec.key_tokens = meta["key_tokens"].get<std::vector<int>>();
    x.spec.corner_cells = meta["corner_cells"].get<std::vector<int>>();
    x.spec.loss.lambda = meta["lam"].get<double>();
    return x;
  }();
  return f;
}

// The unplanned tape path's guided step at the fixture's inputs: the bits
// every planned variant must give. Computed once; its tape lives as long, in
// case the result views what the tape holds. Null (and a failure) on error.
const diffusion::GuidanceGrad* guided_reference() {
  static Tape tape;
  static const Result<diffusion::GuidanceGrad> ref = [] {
    Fixture& f = fixture();
    if (!f.unet)
      return Result<diffusion::GuidanceGrad>(make_error(ErrorCode::kInvalidArgument, "no U-Net"));
    return diffusion::attention_guidance_grad(*f.unet, tape, f.z, f.cond, 981, f.ctx, f.spec);
  }();
  EXPECT_TRUE(ref.is_ok()) << ref.status().to_string();
  return ref.is_ok() ? &ref.value() : nullptr;
}

// g is the reference guided step bit for bit: dL/dz, the loss and its
// maxima, the cross-attention map.
void expect_same_guided_step(const diffusion::GuidanceGrad& g, const diffusion::GuidanceGrad& ref) {
  EXPECT_EQ(std::memcmp(g.grad.raw(), ref.grad.raw(), ref.grad.nbytes()), 0);
  EXPECT_EQ(g.loss.loss, ref.loss.loss);
  EXPECT_EQ(g.loss.token_max, ref.loss.token_max);
  EXPECT_EQ(g.loss.corner_max, ref.loss.corner_max);
  EXPECT_EQ(std::memcmp(g.cross_map.raw(), ref.cross_map.raw(), ref.cross_map.nbytes()), 0);
}

TEST(PlannedMemory, UNetForwardAllocatesNothingAfterWarmupAndIsBitIdentical) {
  Fixture& f = fixture();
  ASSERT_TRUE(f.unet);
  auto ref = f.unet->forward(f.sample, 981, f.ctx);
  ASSERT_TRUE(ref.is_ok()) << ref.status().to_string();
  diffusion::UNetMemory mem;
  Tensor out = Tensor::empty(ref->shape(), DType::kF32).value();
  ASSERT_TRUE(f.unet->forward(f.sample, 981, f.ctx, mem, out).is_ok());  // warm-up: records
  EXPECT_FALSE(mem.plan.planned());
  EXPECT_EQ(std::memcmp(out.raw(), ref->raw(), out.nbytes()), 0);
  std::memset(out.raw(), 0, out.nbytes());
  AllocWindow w;
  const Status st = f.unet->forward(f.sample, 501, f.ctx, mem, out);
  const auto [news, aligned] = w.stop();
  ASSERT_TRUE(st.is_ok()) << st.to_string();
  EXPECT_TRUE(mem.plan.planned());
  EXPECT_EQ(news, 0);
  EXPECT_EQ(aligned, 0);
  auto ref501 = f.unet->forward(f.sample, 501, f.ctx);
  ASSERT_TRUE(ref501.is_ok());
  EXPECT_EQ(std::memcmp(out.raw(), ref501->raw(), out.nbytes()), 0);
  EXPECT_EQ(mem.plan.recordings(), 1);
  std::printf(
      "U-Net forward (1x8x16x16): %zu buffer requests, planned activations %zu B + scratch %zu "
      "B (without reuse %zu B)\n",
      mem.plan.requests(), mem.plan.activation_bytes(), mem.plan.scratch_bytes(),
      mem.plan.unshared_bytes());
  EXPECT_LT(mem.plan.activation_bytes(), mem.plan.unshared_bytes() / 2);
  // Another batch size replans once, then is planned again.
  Tensor s2 = Tensor::empty(Shape{2, 8, 16, 16}, DType::kF32).value();
  Tensor c2 = Tensor::empty(Shape{2, f.ctx.dim(1), f.ctx.dim(2)}, DType::kF32).value();
  for (int b = 0; b < 2; ++b) {
    std::memcpy(s2.data<float>() + b * f.sample.numel(), f.sample.raw(), f.sample.nbytes());
    std::memcpy(c2.data<float>() + b * f.ctx.numel(), f.ctx.raw(), f.ctx.nbytes());
  }
  Tensor o2 = Tensor::empty(Shape{2, 4, 16, 16}, DType::kF32).value();
  ASSERT_TRUE(f.unet->forward(s2, 981, c2, mem, o2).is_ok());
  EXPECT_EQ(mem.plan.recordings(), 2);
  // A wrong output tensor is rejected by name.
  Tensor bad = Tensor::empty(Shape{1, 4, 8, 8}, DType::kF32).value();
  const Status e = f.unet->forward(f.sample, 981, f.ctx, mem, bad);
  EXPECT_EQ(e.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(e.message().find("output tensor"), std::string::npos) << e.message();
}

TEST(PlannedMemory, GuidedStepAllocatesNothingAfterWarmupAndIsBitIdentical) {
  Fixture& f = fixture();
  ASSERT_TRUE(f.unet);
  const diffusion::GuidanceGrad* ref = guided_reference();
  ASSERT_TRUE(ref);
  diffusion::GuidanceMemory mem;
  diffusion::GuidanceGrad g;  // reused across steps, as ddim_run does
  const Status warm =
      diffusion::attention_guidance_grad(*f.unet, mem, f.z, f.cond, 981, f.ctx, f.spec, g);
  ASSERT_TRUE(warm.is_ok()) << warm.to_string();
  expect_same_guided_step(g, *ref);
  int64_t news = 0, aligned = 0;
  {
    AllocWindow w;
    const Status st =
        diffusion::attention_guidance_grad(*f.unet, mem, f.z, f.cond, 981, f.ctx, f.spec, g);
    std::tie(news, aligned) = w.stop();
    ASSERT_TRUE(st.is_ok()) << st.to_string();
  }
  expect_same_guided_step(g, *ref);
  std::printf(
      "guided step: %lld operator-new calls, %lld engine buffers; planned activations %zu B + "
      "scratch %zu B, tape saved %zu B, gradients %zu B\n",
      static_cast<long long>(news), static_cast<long long>(aligned),
      mem.unet.plan.activation_bytes(), mem.unet.plan.scratch_bytes(), mem.tape.saved_capacity(),
      mem.tape.grad_workspace_bytes());
  EXPECT_EQ(aligned, 0);
  EXPECT_EQ(news, 0);
}

// The recording step (fresh memory: the first guided step of every one-shot
// ddim_run) takes its activations from one huge-page region, not one engine
// buffer per request (each a run of fresh 4-KiB page faults), and gives the
// unplanned path's bits.
TEST(PlannedMemory, RecordingGuidedStepTakesItsActivationsFromOneRegion) {
  Fixture& f = fixture();
  ASSERT_TRUE(f.unet);
  const diffusion::GuidanceGrad* ref = guided_reference();
  ASSERT_TRUE(ref);
  for (const bool borrow : {false, true}) {
    diffusion::GuidanceMemory mem;
    mem.borrow_saves = borrow;
    diffusion::GuidanceGrad g;
    const int64_t before = aligned_allocation_count();
    const Status st =
        diffusion::attention_guidance_grad(*f.unet, mem, f.z, f.cond, 981, f.ctx, f.spec, g);
    const int64_t buffers = aligned_allocation_count() - before;
    ASSERT_TRUE(st.is_ok()) << st.to_string();
    SCOPED_TRACE(borrow ? "borrowed saves" : "copied saves");
    expect_same_guided_step(g, *ref);
    std::printf("recording guided step (borrow %d): %zu activation requests, %lld engine buffers\n",
                borrow, mem.unet.plan.requests(), static_cast<long long>(buffers));
    // Region, scratch, plan, tape arena and gradient plan, plus the ops' own
    // temporaries (11 measured); one per request would be > 400.
    EXPECT_GT(mem.unet.plan.requests(), 400u);
    EXPECT_LT(buffers, 40);
  }
}

// attention_loss with a reused scratch and value: the same bits as the
// allocating form, and no allocation once warm.
TEST(PlannedMemory, AttentionLossWithScratchAllocatesNothingWhenWarm) {
  Fixture& f = fixture();
  ASSERT_TRUE(f.unet);
  const diffusion::GuidanceGrad* ref = guided_reference();
  ASSERT_TRUE(ref);
  const size_t nc = static_cast<size_t>(ref->cross_map.numel());
  const size_t ns = static_cast<size_t>(ref->self_map.numel());
  const int n = static_cast<int>(ref->cross_map.dim(2));
  std::span<const float> A(ref->cross_map.data<float>(), nc), SA(ref->self_map.data<float>(), ns);
  std::vector<float> dA0(nc), dSA0(ns), dA(nc, 7.0f), dSA(ns, 7.0f);
  auto v0 = diffusion::attention_loss(A, n, SA, f.spec.key_tokens, f.spec.corner_cells, f.spec.loss,
                                      dA0, dSA0);
  ASSERT_TRUE(v0.is_ok());
  diffusion::AttentionLossScratch sc;
  diffusion::AttentionLossValue v;
  for (int pass = 0; pass < 2; ++pass) {
    AllocWindow w;
    const Status st = diffusion::attention_loss(A, n, SA, f.spec.key_tokens, f.spec.corner_cells,
                                                f.spec.loss, dA, dSA, sc, v);
    const int64_t news = w.stop().first;
    ASSERT_TRUE(st.is_ok()) << st.to_string();
    if (pass == 1) {
      EXPECT_EQ(news, 0);
    }
    EXPECT_EQ(v.loss, v0->loss);
    EXPECT_EQ(v.token_max, v0->token_max);
    EXPECT_EQ(std::memcmp(dA.data(), dA0.data(), nc * sizeof(float)), 0);
    EXPECT_EQ(std::memcmp(dSA.data(), dSA0.data(), ns * sizeof(float)), 0);
  }
}

constexpr const char* kSmallVae =
    R"({"in_channels": 3, "out_channels": 3, "block_out_channels": [16, 32],
        "down_block_types": ["DownEncoderBlock2D", "DownEncoderBlock2D"],
        "up_block_types": ["UpDecoderBlock2D", "UpDecoderBlock2D"], "layers_per_block": 1,
        "latent_channels": 4, "norm_num_groups": 8, "sample_size": 16, "scaling_factor": 0.18215})";
constexpr const char* kSmallClip =
    R"({"vocab_size": 97, "hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 2,
        "num_attention_heads": 4, "max_position_embeddings": 77, "hidden_act": "quick_gelu",
        "bos_token_id": 95, "eos_token_id": 96, "pad_token_id": 96})";

// Runs `pass` (a planned pass after its warm-up) into a zeroed `out` and
// checks that it succeeds from the plan with 0 operator new calls and 0 engine
// buffers, and that `out` equals `ref` bit for bit.
template <class Pass>
void expect_planned_pass_allocates_nothing(Pass&& pass, const diffusion::ActivationPlan& plan,
                                           Tensor& out, const Tensor& ref) {
  std::memset(out.raw(), 0, out.nbytes());
  AllocWindow w;
  const Status st = pass();
  const auto [news, aligned] = w.stop();
  ASSERT_TRUE(st.is_ok()) << st.to_string();
  EXPECT_TRUE(plan.planned());
  EXPECT_EQ(news, 0);
  EXPECT_EQ(aligned, 0);
  EXPECT_EQ(std::memcmp(out.raw(), ref.raw(), out.nbytes()), 0);
}

TEST(PlannedMemory, VaeDecodeAllocatesNothingAfterWarmupAndIsBitIdentical) {
  const auto cfg = diffusion::parse_vae_config(kSmallVae).value();
  auto file = diffusion::random_weights_file({{"vae", diffusion::vae_tensor_specs(cfg)}}, 21);
  ASSERT_TRUE(file.is_ok()) << file.status().to_string();
  auto vae = diffusion::AutoencoderKL::create(diffusion::ParamSource(&file.value(), "vae"), cfg);
  ASSERT_TRUE(vae.is_ok()) << vae.status().to_string();
  const Tensor latent = random_tensor(Shape{1, 4, 8, 8}, 22, 0.2f);
  auto ref = (*vae)->decode(latent);
  ASSERT_TRUE(ref.is_ok()) << ref.status().to_string();
  diffusion::VaeMemory mem;
  Tensor out = Tensor::empty(ref->shape(), DType::kF32).value();
  ASSERT_TRUE((*vae)->decode(latent, mem, out).is_ok());  // warm-up: records
  EXPECT_FALSE(mem.plan.planned());
  EXPECT_EQ(std::memcmp(out.raw(), ref->raw(), out.nbytes()), 0);
  expect_planned_pass_allocates_nothing([&] { return (*vae)->decode(latent, mem, out); }, mem.plan,
                                        out, *ref);
  std::printf(
      "VAE decode (1x4x8x8): %zu requests, planned %zu B + scratch %zu B (unshared %zu B)\n",
      mem.plan.requests(), mem.plan.activation_bytes(), mem.plan.scratch_bytes(),
      mem.plan.unshared_bytes());
  EXPECT_LT(mem.plan.activation_bytes(), mem.plan.unshared_bytes() / 2);
  Tensor bad = Tensor::empty(Shape{1, 3, 8, 8}, DType::kF32).value();
  const Status e = (*vae)->decode(latent, mem, bad);
  EXPECT_EQ(e.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(e.message().find("output tensor"), std::string::npos) << e.message();
}

TEST(PlannedMemory, TextEncoderAllocatesNothingAfterWarmupAndIsBitIdentical) {
  const auto cfg = diffusion::parse_clip_text_config(kSmallClip).value();
  auto file = diffusion::random_weights_file(
      {{"text_encoder", diffusion::clip_text_tensor_specs(cfg)}}, 23);
  ASSERT_TRUE(file.is_ok()) << file.status().to_string();
  auto text =
      diffusion::ClipTextModel::create(diffusion::ParamSource(&file.value(), "text_encoder"), cfg);
  ASSERT_TRUE(text.is_ok()) << text.status().to_string();
  Tensor ids = Tensor::empty(Shape{1, 77}, DType::kI64).value();
  for (int i = 0; i < 77; ++i) ids.data<int64_t>()[i] = (i * 37 + 5) % 97;
  auto ref = (*text)->forward(ids);
  ASSERT_TRUE(ref.is_ok()) << ref.status().to_string();
  diffusion::TextEncoderMemory mem;
  Tensor out = Tensor::empty(ref->shape(), DType::kF32).value();
  ASSERT_TRUE((*text)->forward(ids, mem, out).is_ok());  // warm-up: records
  EXPECT_EQ(std::memcmp(out.raw(), ref->raw(), out.nbytes()), 0);
  expect_planned_pass_allocates_nothing([&] { return (*text)->forward(ids, mem, out); }, mem.plan,
                                        out, *ref);
  // int32 ids are another signature: replans, same values.
  Tensor ids32 = Tensor::empty(Shape{1, 77}, DType::kI32).value();
  for (int i = 0; i < 77; ++i) ids32.data<int32_t>()[i] = (i * 37 + 5) % 97;
  ASSERT_TRUE((*text)->forward(ids32, mem, out).is_ok());
  EXPECT_EQ(mem.plan.recordings(), 2);
  EXPECT_EQ(std::memcmp(out.raw(), ref->raw(), out.nbytes()), 0);
  Tensor bad = Tensor::empty(Shape{1, 76, 32}, DType::kF32).value();
  EXPECT_EQ((*text)->forward(ids, mem, bad).code(), ErrorCode::kShapeMismatch);
}

// Resident bytes of this process (/proc/self/statm).
size_t resident_bytes() {
  std::ifstream in("/proc/self/statm");
  size_t pages = 0, resident = 0;
  in >> pages >> resident;
  return resident * static_cast<size_t>(sysconf(_SC_PAGESIZE));
}

// A model loaded from a mapped .grw keeps ONE resident copy of its weights:
// the packed operands. Without releasing the file's pages after packing
// and without inference-only loading, the file's copy, the forward packs and
// the VJP packs would all stay resident (3x).
TEST(WeightsMemory, LoadedTextEncoderKeepsOneResidentCopyOfItsWeights) {
  const std::string dir = temp_dir();
  const std::string json =
      R"({"vocab_size": 1000, "hidden_size": 384, "intermediate_size": 1536,
          "num_hidden_layers": 6, "num_attention_heads": 6, "max_position_embeddings": 77,
          "hidden_act": "quick_gelu", "bos_token_id": 998, "eos_token_id": 999,
          "pad_token_id": 999})";
  const auto cfg = diffusion::parse_clip_text_config(json).value();
  const auto specs = diffusion::clip_text_tensor_specs(cfg);
  size_t weight_bytes = 0;
  for (const auto& s : specs) {
    size_t n = sizeof(float);
    for (int64_t d : s.shape) n *= static_cast<size_t>(d);
    weight_bytes += n;
  }
  ASSERT_TRUE(diffusion::write_random_safetensors(dir + "/clip.safetensors", {"", specs}, 5,
                                                  diffusion::RandomInit::kFanIn)
                  .is_ok());
  std::ofstream(dir + "/clip.json") << json;
  weights::ConvertOptions o;
  o.inputs.push_back({"text_encoder", dir + "/clip.safetensors"});
  o.configs.push_back({"text_encoder", dir + "/clip.json"});
  o.output = dir + "/clip.grw";
  ASSERT_TRUE(weights::convert_safetensors(o).is_ok());
  std::remove((dir + "/clip.safetensors").c_str());
  auto file = weights::WeightsFile::open(o.output);
  ASSERT_TRUE(file.is_ok()) << file.status().to_string();
  const size_t before = resident_bytes();
  auto text = diffusion::ClipTextModel::load(file.value(), "text_encoder");
  ASSERT_TRUE(text.is_ok()) << text.status().to_string();
  const size_t grown = resident_bytes() - before;
  std::printf("text encoder: %zu weight bytes, resident growth at load %zu B (%.2fx)\n",
              weight_bytes, grown, static_cast<double>(grown) / static_cast<double>(weight_bytes));
#if defined(__SANITIZE_ADDRESS__)
  const double bound = 1.9;  // shadow memory and the allocator's quarantine
#else
  const double bound = 1.3;
#endif
  EXPECT_LE(static_cast<double>(grown), bound * static_cast<double>(weight_bytes));
  // (No lower bound: the packs may land in pages the allocator already holds.)
  // Still correct once the file's pages are gone (they fault back in).
  file->release_resident_pages();
  Tensor ids = Tensor::empty(Shape{1, 77}, DType::kI64).value();
  for (int i = 0; i < 77; ++i) ids.data<int64_t>()[i] = (i * 37 + 5) % 1000;
  auto y1 = (*text)->forward(ids);
  ASSERT_TRUE(y1.is_ok());
  // An inference-only model has no VJP operand: differentiating through it
  // is a clear error, not a silent wrong gradient.
  EXPECT_FALSE(diffusion::ParamSource(&file.value(), "x").inference_only().with_vjp());
  EXPECT_TRUE(diffusion::ParamSource(&file.value(), "x").sub("y").with_vjp());
  EXPECT_FALSE(diffusion::ParamSource(&file.value(), "x").inference_only().sub("y").with_vjp());
}

}  // namespace
}  // namespace grasprt::testing

// Diffusion-stage benchmarks at the shared diffusers reference U-Net
// (16x16 latent, block_out 32/48/64): U-Net forward, guided step (taped
// forward to the last 16x16 attention layer + loss + backward to z), a
// 50-step DDIM run unguided and with 3 guided steps. The PyTorch anchor
// (bench/anchors/torch_diffusion.py, same weights, 2 threads) runs once at
// start-up in the same process tree; its medians are reported as counters
// torch_s and the ratio torch_over_grasprt (> 1: grasprt faster).
// Not yet covered: VAE decode, text encoding and the SD-1.5-sized config.
#include <benchmark/benchmark.h>

#include <omp.h>
#include <sys/resource.h>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench/common/guidance_case.hpp"
#include "engine/npy.hpp"
#include "engine/region_profile.hpp"
#include "engine/threads.hpp"
#include "kernels/concat.hpp"
#include "models/diffusion/ddim_sampler.hpp"
#include "models/diffusion/unet2d_condition.hpp"
#include "weights/converter.hpp"
#include "weights/reader.hpp"

namespace {
namespace gd = grasprt::diffusion;
using grasprt::Tensor;

// The bench/ folder of the source tree (__FILE__ is absolute under CMake).
std::string bench_dir() {
  const std::string here = __FILE__;
  return here.substr(0, here.rfind('/'));
}
std::string anchor_script() {
  return bench_dir() + "/anchors/torch_diffusion.py";
}
// shared/ lies beside the repository root, as in every checkout of this project.
const std::string kRef = bench_dir() + "/../../shared/reference/diffusers/";

struct Fixture {
  grasprt::weights::WeightsFile file;
  std::unique_ptr<gd::UNet2DConditionModel> unet;
  Tensor z, cond, ctx, sample;
  nlohmann::json torch;
};

Fixture& fixture() {
  static Fixture f = [] {
    Fixture x;
    const std::string grw = "/tmp/grasprt_bench_diffusion_unet.grw";
    grasprt::weights::ConvertOptions o;
    o.inputs.push_back({"unet", kRef + "unet.safetensors"});
    o.configs.push_back({"unet", kRef + "unet_config.json"});
    o.output = grw;
    if (!grasprt::weights::convert_safetensors(o).is_ok()) std::abort();
    x.file = grasprt::weights::WeightsFile::open(grw).value();
    x.unet = gd::UNet2DConditionModel::load(x.file, "unet").value();
    x.z = grasprt::read_npy(kRef + "fwd_latent.npy").value().to(grasprt::DType::kF32).value();
    x.cond = grasprt::read_npy(kRef + "fwd_cond.npy").value().to(grasprt::DType::kF32).value();
    x.ctx = grasprt::read_npy(kRef + "fwd_context.npy").value().to(grasprt::DType::kF32).value();
    x.sample = gd::unet_sample(x.z, x.cond).value();
    // PyTorch anchor at its best: its own process, OpenBLAS tuning unset, big malloc pad.
    // GRASPRT_BENCH_NO_ANCHOR=1 skips it (profiling runs).
    if (std::getenv("GRASPRT_BENCH_NO_ANCHOR") != nullptr) return x;
    const std::string cmd =
        "env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE MALLOC_TOP_PAD_=536870912 /usr/bin/python3 " +
        anchor_script() + " 5";
    if (FILE* p = popen(cmd.c_str(), "r")) {
      char buf[4096];
      std::string out;
      while (fgets(buf, sizeof buf, p)) out += buf;
      pclose(p);
      x.torch = nlohmann::json::parse(out, nullptr, false);
    }
    return x;
  }();
  return f;
}

// GRASPRT_REGION_PROFILE=PREFIX (engine/region_profile.hpp): the planned
// passes write their per-region table to PREFIX-<label>.txt (the last call of
// the benchmark, i.e. the measured run, wins).
void start_region_profile() {
  if (grasprt::region_profile_enabled()) grasprt::region_profile_reset();
}
void write_region_profile(const benchmark::State& st, const char* label) {
  if (!grasprt::region_profile_enabled()) return;
  const std::string path =
      std::string(std::getenv("GRASPRT_REGION_PROFILE")) + "-" + label + ".txt";
  if (FILE* f = std::fopen(path.c_str(), "w")) {
    grasprt::region_profile_write(f, static_cast<int64_t>(st.iterations()), label);
    std::fclose(f);
  }
}

void report_torch(benchmark::State& st, const char* key) {
  const Fixture& f = fixture();
  if (!f.torch.is_object() || !f.torch.contains(key)) return;
  const double t = f.torch[key].get<double>();
  st.counters["torch_s"] = t;
  st.counters["torch_over_grasprt"] =
      benchmark::Counter(t * static_cast<double>(st.iterations()), benchmark::Counter::kIsRate);
}

void BM_UNetForward(benchmark::State& st) {
  Fixture& f = fixture();
  for (auto _ : st) benchmark::DoNotOptimize(f.unet->forward(f.sample, 333, f.ctx));
  report_torch(st, "unet_forward_s");
}
BENCHMARK(BM_UNetForward)->Unit(benchmark::kMillisecond)->MinTime(0.5)->UseRealTime();

// The same forward from planned memory (allocation-free after warm-up).
void BM_UNetForwardPlanned(benchmark::State& st) {
  Fixture& f = fixture();
  gd::UNetMemory mem;
  grasprt::Tensor out = f.unet->forward(f.sample, 333, f.ctx).value();
  benchmark::DoNotOptimize(f.unet->forward(f.sample, 333, f.ctx, mem, out));  // warm
  start_region_profile();
  for (auto _ : st) benchmark::DoNotOptimize(f.unet->forward(f.sample, 333, f.ctx, mem, out));
  write_region_profile(st, "forward_planned");
  st.counters["planned_bytes"] = static_cast<double>(mem.plan.peak_bytes());
  report_torch(st, "unet_forward_s");
}
BENCHMARK(BM_UNetForwardPlanned)->Unit(benchmark::kMillisecond)->MinTime(0.5)->UseRealTime();

void BM_GuidedStep(benchmark::State& st) {
  Fixture& f = fixture();
  grasprt::Tape tape;
  const gd::GuidanceSpec g = grasprt::bench::guidance_case();
  for (auto _ : st)
    benchmark::DoNotOptimize(
        gd::attention_guidance_grad(*f.unet, tape, f.z, f.cond, 981, f.ctx, g));
  report_torch(st, "guided_step_s");
}
BENCHMARK(BM_GuidedStep)->Unit(benchmark::kMillisecond)->MinTime(0.5)->UseRealTime();

void BM_GuidedStepPlanned(benchmark::State& st) {
  Fixture& f = fixture();
  gd::GuidanceMemory mem;
  gd::GuidanceGrad out;  // reused, as ddim_run does: no allocation per step
  const gd::GuidanceSpec g = grasprt::bench::guidance_case();
  benchmark::DoNotOptimize(
      gd::attention_guidance_grad(*f.unet, mem, f.z, f.cond, 981, f.ctx, g, out));  // warm
  start_region_profile();
  for (auto _ : st)
    benchmark::DoNotOptimize(
        gd::attention_guidance_grad(*f.unet, mem, f.z, f.cond, 981, f.ctx, g, out));
  write_region_profile(st, "guided_planned");
  report_torch(st, "guided_step_s");
}
BENCHMARK(BM_GuidedStepPlanned)->Unit(benchmark::kMillisecond)->MinTime(0.5)->UseRealTime();

// A guided step on fresh memory: what the first guided step of every
// ddim_run costs (it records the plan).
void BM_GuidedStepRecording(benchmark::State& st) {
  Fixture& f = fixture();
  const gd::GuidanceSpec g = grasprt::bench::guidance_case();
  for (auto _ : st) {
    gd::GuidanceMemory mem;
    benchmark::DoNotOptimize(gd::attention_guidance_grad(*f.unet, mem, f.z, f.cond, 981, f.ctx, g));
  }
}
BENCHMARK(BM_GuidedStepRecording)->Unit(benchmark::kMillisecond)->MinTime(0.5)->UseRealTime();

void BM_UNetForwardRecording(benchmark::State& st) {
  Fixture& f = fixture();
  grasprt::Tensor out = f.unet->forward(f.sample, 333, f.ctx).value();
  for (auto _ : st) {
    gd::UNetMemory mem;
    benchmark::DoNotOptimize(f.unet->forward(f.sample, 333, f.ctx, mem, out));
  }
}
BENCHMARK(BM_UNetForwardRecording)->Unit(benchmark::kMillisecond)->MinTime(0.5)->UseRealTime();

// Stable Diffusion's DDIM configuration, 50 steps: the runs the target names.
gd::DdimScheduler sd_ddim_50() {
  auto cfg = gd::DdimConfig{};
  cfg.beta_start = 0.00085;
  cfg.beta_end = 0.012;
  cfg.beta_schedule = gd::BetaSchedule::kScaledLinear;
  cfg.steps_offset = 1;
  cfg.set_alpha_to_one = false;
  cfg.clip_sample = false;
  return gd::DdimScheduler::create(cfg, 50).value();
}

void BM_DdimRun(benchmark::State& st) {
  Fixture& f = fixture();
  const gd::DdimScheduler sched = sd_ddim_50();
  const gd::GuidanceSpec g = grasprt::bench::guidance_case();
  gd::DdimRunOptions opt;
  if (st.range(0)) opt.guidance = &g;
  // reused:1 keeps one DdimMemory across runs (warmed by an untimed run):
  // what a caller sampling many times pays; reused:0 is the one-shot
  // ddim_run, whose first plain and first guided step record their plans.
  gd::DdimMemory mem;
  if (st.range(1))
    benchmark::DoNotOptimize(gd::ddim_run(*f.unet, sched, f.z, f.cond, f.ctx, opt, mem));
  for (auto _ : st) {
    if (st.range(1))
      benchmark::DoNotOptimize(gd::ddim_run(*f.unet, sched, f.z, f.cond, f.ctx, opt, mem));
    else
      benchmark::DoNotOptimize(gd::ddim_run(*f.unet, sched, f.z, f.cond, f.ctx, opt));
  }
}
BENCHMARK(BM_DdimRun)
    ->ArgsProduct({{0, 1}, {1, 0}})
    ->ArgNames({"guided", "reused"})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->UseRealTime();

// The target's two one-shot runs in interleaved pairs (unguided, then
// guided; fresh memory each, as one `grasprt grasp-sketch` pays), so a
// drifting host moves both: counters are the medians of each and the median
// of the per-pair ratios. 5 pairs, ~2.5 s.
void BM_DdimRunOneShotPairs(benchmark::State& st) {
  Fixture& f = fixture();
  const gd::DdimScheduler sched = sd_ddim_50();
  const gd::GuidanceSpec g = grasprt::bench::guidance_case();
  gd::DdimRunOptions plain, guided;
  guided.guidance = &g;
  std::vector<double> tu, tg, ratio, fu, fg;
  auto ms = [&](const gd::DdimRunOptions& o, std::vector<double>& faults) {
    rusage r0{}, r1{};
    getrusage(RUSAGE_SELF, &r0);
    const auto t0 = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(gd::ddim_run(*f.unet, sched, f.z, f.cond, f.ctx, o));
    const auto t1 = std::chrono::steady_clock::now();
    getrusage(RUSAGE_SELF, &r1);
    faults.push_back(static_cast<double>(r1.ru_minflt - r0.ru_minflt));
    return std::chrono::duration<double, std::milli>(t1 - t0).count();
  };
  for (auto _ : st) {
    tu.push_back(ms(plain, fu));
    tg.push_back(ms(guided, fg));
    ratio.push_back(tg.back() / tu.back());
  }
  // The first pair is what one CLI process pays (later runs find pages the
  // allocator kept); the first guided run also warms what no run frees.
  st.counters["first_ratio"] = ratio.front();
  st.counters["first_guided_ms"] = tg.front();
  st.counters["first_guided_flt"] = fg.front();
  st.counters["first_unguided_flt"] = fu.front();
  st.counters["later_guided_flt"] = fg.back();
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
  };
  st.counters["unguided_ms"] = median(tu);
  st.counters["guided_ms"] = median(tg);
  st.counters["ratio"] = median(ratio);
}
BENCHMARK(BM_DdimRunOneShotPairs)->Unit(benchmark::kMillisecond)->Iterations(5)->UseRealTime();

// The one-shot guided run's first steps, phase by phase, on fresh memory
// (borrow:1/0 = GuidanceMemory::borrow_saves): the guided step that records
// its plan, the forward that records its plan, the first planned forward
// and guided step (their plans' fresh blocks), and one warm pass of each.
// Counters: ms per phase and minor page faults per phase (getrusage).
void BM_OneShotPhases(benchmark::State& st) {
  Fixture& f = fixture();
  const gd::GuidanceSpec g = grasprt::bench::guidance_case();
  grasprt::Tensor out = f.unet->forward(f.sample, 333, f.ctx).value();
  constexpr int kPhases = 6;
  static const char* const kNames[kPhases] = {"g_rec",   "f_rec",  "f_plan1",
                                              "g_plan1", "f_warm", "g_warm"};
  double ms[kPhases] = {}, faults[kPhases] = {};
  for (auto _ : st) {
    gd::DdimMemory mem;
    mem.guided.borrow_saves = st.range(0) != 0;
    for (int p = 0; p < kPhases; ++p) {
      rusage r0{}, r1{};
      getrusage(RUSAGE_SELF, &r0);
      const auto t0 = std::chrono::steady_clock::now();
      const bool guided = p == 0 || p == 3 || p == 5;
      if (guided) {
        benchmark::DoNotOptimize(gd::attention_guidance_grad(*f.unet, mem.guided, f.z, f.cond, 981,
                                                             f.ctx, g, mem.guided_step));
      } else {
        benchmark::DoNotOptimize(f.unet->forward(f.sample, 333, f.ctx, mem.unet, out));
      }
      const auto t1 = std::chrono::steady_clock::now();
      getrusage(RUSAGE_SELF, &r1);
      ms[p] += std::chrono::duration<double, std::milli>(t1 - t0).count();
      faults[p] += static_cast<double>(r1.ru_minflt - r0.ru_minflt);
    }
  }
  {
    gd::DdimMemory mem;  // the guided plan's sizes (one more recording, untimed)
    mem.guided.borrow_saves = st.range(0) != 0;
    benchmark::DoNotOptimize(gd::attention_guidance_grad(*f.unet, mem.guided, f.z, f.cond, 981,
                                                         f.ctx, g, mem.guided_step));
    st.counters["g_plan_MiB"] = static_cast<double>(mem.guided.unet.plan.peak_bytes()) / (1 << 20);
    st.counters["g_unshared_MiB"] =
        static_cast<double>(mem.guided.unet.plan.unshared_bytes()) / (1 << 20);
  }
  const auto n = static_cast<double>(st.iterations());
  for (int p = 0; p < kPhases; ++p) {
    st.counters[std::string(kNames[p]) + "_ms"] = ms[p] / n;
    st.counters[std::string(kNames[p]) + "_flt"] = faults[p] / n;
  }
}
BENCHMARK(BM_OneShotPhases)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("borrow")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5)
    ->UseRealTime();

// One fork/join of a 2-thread team with a trivial body: the engine's pool
// (what every parallel_for pays) against a bare libgomp region (what it paid
// before session 5). Run libgomp first: its idle team spins for a while
// after its last region and would otherwise share the cores with the pool.
void BM_EmptyRegion(benchmark::State& st) {
  int sink[2] = {0, 0};
  if (st.range(0) == 0) {
    for (auto _ : st) {
#pragma omp parallel num_threads(2)
      sink[omp_get_thread_num() & 1] += 1;
    }
  } else {
    for (auto _ : st) grasprt::parallel_for(2, [&](int64_t b, int64_t) { sink[b & 1] += 1; });
  }
  benchmark::DoNotOptimize(sink);
}
BENCHMARK(BM_EmptyRegion)->Arg(0)->Arg(1)->ArgName("pool")->MinTime(0.3)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  grasprt::pin_to_cores(2);
  grasprt::set_num_threads(2);
  benchmark::Initialize(&argc, argv);
  fixture();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

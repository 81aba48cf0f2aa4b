// Diffusion model benchmarks at two configs, each next to PyTorch running the
// same architecture and weights (bench/anchors/torch_diffusion_models.py, 2
// threads, one process per measurement):
//   small: the shared diffusers reference U-Net (16x16 latent, block_out
//          32/48/64, its real weights), the text encoder and VAE of the model
//          tests (hidden 32, 2 layers; block_out 16/32) on 77 tokens and a
//          16x16 latent;
//   sd15:  SD-1.5 sizes: U-Net block_out 320/640/1280/1280, 2 layers per
//          block, cross-attention 768, 8 heads, in_channels 8 (IP2P), 32x32
//          latent, 77-token context; CLIP text encoder hidden 768, 12 layers,
//          12 heads; VAE block_out 128/256/512/512 decoding 32x32 -> 256x256.
//          Seeded random weights (random_weights.hpp, RandomInit::kFanIn)
//          written to a temporary safetensors file under /tmp that both sides
//          load; removed at exit.
// Benchmarks "<pass>/<config>" with pass unet_forward (planned), guided_step
// (planned: taped forward to the last 16x16 attention layer + loss + backward
// to z), vae_decode (planned), text_encode (planned). Counters: torch_s (median of the anchor),
// torch_over_grasprt (> 1: grasprt faster), rel_l2 (output vs PyTorch's), and
// peak RSS in MiB of a fresh process per side (VmHWM): peak_mib (the whole
// process, load included) and pass_peak_mib (VmHWM reset through
// /proc/self/clear_refs after loading: what the passes need with the model
// resident). Our forward-only processes load their models inference-only
// (no VJP packs), as PyTorch's inference_mode keeps no autograd state.
//
//   bench_diffusion_models                                   # everything (~3 min)
//   bench_diffusion_models --benchmark_filter=/small         # small config only
//   bench_diffusion_models --benchmark_filter='unet_forward/sd15|guided_step/sd15'
//   GRASPRT_BENCH_WEIGHTS_DIR=/tmp/sd15w bench_diffusion_models ...  # reuse weights
// Internal: bench_diffusion_models --peak KIND CONFIG DIR (one fresh process).
#include <benchmark/benchmark.h>

#include <unistd.h>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "bench/common/guidance_case.hpp"
#include "engine/npy.hpp"
#include "engine/rng.hpp"
#include "engine/threads.hpp"
#include "models/diffusion/attention_guidance.hpp"
#include "models/diffusion/autoencoder_kl.hpp"
#include "models/diffusion/clip_text_model.hpp"
#include "models/diffusion/random_weights.hpp"
#include "models/diffusion/unet2d_condition.hpp"
#include "weights/converter.hpp"

namespace {
namespace gd = grasprt::diffusion;
namespace fs = std::filesystem;
using grasprt::Shape;
using grasprt::Tensor;

std::string bench_dir() {
  const std::string here = __FILE__;
  return here.substr(0, here.rfind('/'));
}
const std::string kRef = bench_dir() + "/../../shared/reference/diffusers/";

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

[[noreturn]] void die(const std::string& what) {
  std::fprintf(stderr, "bench_diffusion_models: %s\n", what.c_str());
  std::exit(1);
}
template <typename T>
T ok(grasprt::Result<T> r, const char* what) {
  if (!r) die(std::string(what) + ": " + r.status().to_string());
  return std::move(r).value();
}
void ok(const grasprt::Status& s, const char* what) {
  if (!s.is_ok()) die(std::string(what) + ": " + s.to_string());
}

struct ConfigSet {
  int latent_hw, tokens;
  std::string unet, vae, text;  // config JSON text
  bool reference_unet;          // the shared diffusers U-Net weights
};

const ConfigSet& config_set(const std::string& name) {
  static const std::map<std::string, ConfigSet> sets = {
      {"small",
       {16, 77, read_text(kRef + "unet_config.json"),
        R"({"in_channels": 3, "out_channels": 3, "block_out_channels": [16, 32],
            "down_block_types": ["DownEncoderBlock2D", "DownEncoderBlock2D"],
            "up_block_types": ["UpDecoderBlock2D", "UpDecoderBlock2D"], "layers_per_block": 1,
            "latent_channels": 4, "norm_num_groups": 8, "sample_size": 32, "scaling_factor": 0.18215})",
        R"({"vocab_size": 97, "hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 2,
            "num_attention_heads": 4, "max_position_embeddings": 77, "hidden_act": "quick_gelu",
            "bos_token_id": 95, "eos_token_id": 96, "pad_token_id": 96})",
        true}},
      {"sd15",
       {32, 77,
        R"({"sample_size": 32, "in_channels": 8, "out_channels": 4, "flip_sin_to_cos": true,
            "freq_shift": 0, "block_out_channels": [320, 640, 1280, 1280], "layers_per_block": 2,
            "down_block_types": ["CrossAttnDownBlock2D", "CrossAttnDownBlock2D",
                                 "CrossAttnDownBlock2D", "DownBlock2D"],
            "up_block_types": ["UpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D",
                               "CrossAttnUpBlock2D"],
            "cross_attention_dim": 768, "attention_head_dim": 8, "norm_num_groups": 32})",
        R"({"in_channels": 3, "out_channels": 3, "block_out_channels": [128, 256, 512, 512],
            "down_block_types": ["DownEncoderBlock2D", "DownEncoderBlock2D", "DownEncoderBlock2D",
                                 "DownEncoderBlock2D"],
            "up_block_types": ["UpDecoderBlock2D", "UpDecoderBlock2D", "UpDecoderBlock2D",
                               "UpDecoderBlock2D"],
            "layers_per_block": 2, "latent_channels": 4, "norm_num_groups": 32,
            "sample_size": 256, "scaling_factor": 0.18215})",
        R"({"vocab_size": 49408, "hidden_size": 768, "intermediate_size": 3072,
            "num_hidden_layers": 12, "num_attention_heads": 12, "max_position_embeddings": 77,
            "hidden_act": "quick_gelu", "bos_token_id": 49406, "eos_token_id": 49407,
            "pad_token_id": 49407})",
        false}},
  };
  auto it = sets.find(name);
  if (it == sets.end()) die("unknown config " + name);
  return it->second;
}

// Which model a pass kind runs: "unet" for unet_forward and guided_step.
std::string model_of(const std::string& kind) {
  return kind == "vae_decode" ? "vae" : kind == "text_encode" ? "text_encoder" : "unet";
}
std::string anchor_kind(const std::string& kind) {
  return kind == "unet_forward"  ? "unet"
         : kind == "guided_step" ? "guided"
         : kind == "vae_decode"  ? "vae"
                                 : "text";
}

Tensor normal(const Shape& s, uint64_t stream, float scale = 1.0f) {
  Tensor t = ok(Tensor::empty(s, grasprt::DType::kF32), "tensor");
  grasprt::Philox(7, stream).fill_normal(t.data<float>(), static_cast<size_t>(t.numel()));
  for (int64_t i = 0; i < t.numel(); ++i) t.data<float>()[i] *= scale;
  return t;
}

// Writes config, weights (safetensors + .grw) and inputs of `model` at
// `cfg` into `dir` (once).
void prepare(const std::string& cfg, const std::string& model, const std::string& dir) {
  if (fs::exists(dir + "/" + model + ".grw")) return;
  const ConfigSet& c = config_set(cfg);
  fs::create_directories(dir);
  const std::string json = model == "unet" ? c.unet : model == "vae" ? c.vae : c.text;
  std::ofstream(dir + "/" + model + ".json") << json;
  std::string st = dir + "/" + model + ".safetensors";
  if (model == "unet" && c.reference_unet) {
    st = kRef + "unet.safetensors";
  } else {
    std::vector<gd::TensorSpec> specs;
    if (model == "unet") specs = gd::unet_tensor_specs(ok(gd::parse_unet_config(json), "config"));
    if (model == "vae") specs = gd::vae_tensor_specs(ok(gd::parse_vae_config(json), "config"));
    if (model == "text_encoder")
      specs = gd::clip_text_tensor_specs(ok(gd::parse_clip_text_config(json), "config"));
    ok(gd::write_random_safetensors(st, gd::PrefixedSpecs{"", specs}, 20261213,
                                    gd::RandomInit::kFanIn),
       "random weights");
  }
  std::ofstream(dir + "/" + model + ".weights_path") << st;
  grasprt::weights::ConvertOptions o;
  o.inputs.push_back({model, st});
  o.configs.push_back({model, dir + "/" + model + ".json"});
  o.output = dir + "/" + model + ".grw";
  ok(grasprt::weights::convert_safetensors(o), "convert");
  const int h = c.latent_hw;
  if (model == "unet") {
    const auto uc = ok(gd::parse_unet_config(json), "config");
    ok(grasprt::write_npy(dir + "/z.npy", normal(Shape{1, 4, h, h}, 1)), "npy");
    ok(grasprt::write_npy(dir + "/cond.npy", normal(Shape{1, uc.in_channels - 4, h, h}, 2)), "npy");
    ok(grasprt::write_npy(dir + "/ctx.npy", normal(Shape{1, c.tokens, uc.cross_attention_dim}, 3)),
       "npy");
  } else if (model == "vae") {
    ok(grasprt::write_npy(dir + "/latent.npy", normal(Shape{1, 4, h, h}, 4)), "npy");
  } else {
    const auto tc = ok(gd::parse_clip_text_config(json), "config");
    Tensor ids = ok(Tensor::empty(Shape{1, c.tokens}, grasprt::DType::kI64), "ids");
    for (int i = 0; i < c.tokens; ++i)
      ids.data<int64_t>()[i] = i == 0 ? tc.bos_token_id : (i * 7919 + 13) % tc.vocab_size;
    ok(grasprt::write_npy(dir + "/ids.npy", ids), "npy");
  }
}

Tensor load_f32(const std::string& p) {
  return ok(ok(grasprt::read_npy(p), p.c_str()).to(grasprt::DType::kF32), "f32");
}

// One model loaded and ready to run one pass kind repeatedly (planned where
// the model has a plan).
struct Runner {
  grasprt::weights::WeightsFile file;
  std::unique_ptr<gd::UNet2DConditionModel> unet;
  std::unique_ptr<gd::AutoencoderKL> vae;
  std::unique_ptr<gd::ClipTextModel> text;
  Tensor z, cond, ctx, sample, latent, ids, out;
  gd::UNetMemory umem;
  gd::GuidanceMemory gmem;
  gd::GuidanceGrad gout;  // reused across passes (no allocation per step)
  gd::VaeMemory vmem;
  gd::TextEncoderMemory tmem;
  gd::GuidanceSpec spec = grasprt::bench::guidance_case();
  std::string kind;

  Runner(const std::string& kind_, const std::string& dir, bool inference_only) : kind(kind_) {
    const std::string model = model_of(kind);
    file = ok(grasprt::weights::WeightsFile::open(dir + "/" + model + ".grw"), "open");
    if (model == "unet") {
      const auto cfg = ok(
          gd::parse_unet_config(ok(gd::config_json_from_metadata(file, model), "cfg")), "config");
      gd::ParamSource p(&file, model);
      unet = ok(gd::UNet2DConditionModel::create(inference_only ? p.inference_only() : p, cfg),
                "load unet");
      z = load_f32(dir + "/z.npy");
      cond = load_f32(dir + "/cond.npy");
      ctx = load_f32(dir + "/ctx.npy");
      sample = ok(gd::unet_sample(z, cond), "sample");
      out = ok(Tensor::empty(z.shape(), grasprt::DType::kF32), "out");
    } else if (model == "vae") {
      vae = ok(gd::AutoencoderKL::load(file, model), "load vae");
      latent = load_f32(dir + "/latent.npy");
      const int f = vae->config().downscale();
      out = ok(
          Tensor::empty(Shape{1, vae->config().out_channels, latent.dim(2) * f, latent.dim(3) * f},
                        grasprt::DType::kF32),
          "out");
    } else {
      text = ok(gd::ClipTextModel::load(file, model), "load text");
      ids = ok(grasprt::read_npy(dir + "/ids.npy"), "ids");
      out =
          ok(Tensor::empty(Shape{1, ids.dim(1), text->config().hidden_size}, grasprt::DType::kF32),
             "out");
    }
    file.release_resident_pages();
  }
  // The pass's result (a view that the next pass may overwrite).
  Tensor run() {
    if (kind == "unet_forward") {
      ok(unet->forward(sample, 333, ctx, umem, out), "unet forward");
      return out;
    }
    if (kind == "guided_step") {
      ok(gd::attention_guidance_grad(*unet, gmem, z, cond, 981, ctx, spec, gout), "guided");
      return gout.grad;
    }
    if (kind == "vae_decode") {
      ok(vae->decode(latent, vmem, out), "vae decode");
    } else {
      ok(text->forward(ids, tmem, out), "text encode");
    }
    return out;
  }
};

double vm_hwm_mib() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  return -1;
}
void reset_hwm() {
  std::ofstream("/proc/self/clear_refs") << "5";
}

// --peak KIND CONFIG DIR: load, two passes, print the peaks as JSON.
int peak_main(const std::string& kind, const std::string& dir) {
  Runner r(kind, dir, kind != "guided_step");
  const double load_peak = vm_hwm_mib();
  reset_hwm();
  r.run();
  r.run();
  const double pass_peak = vm_hwm_mib();
  std::printf("{\"peak_mib\": %.1f, \"pass_peak_mib\": %.1f}\n", std::max(load_peak, pass_peak),
              pass_peak);
  return 0;
}

std::string run_capture(const std::string& cmd) {
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[4096];
    while (fgets(buf, sizeof buf, p)) out += buf;
    pclose(p);
  }
  return out;
}
nlohmann::json last_json_line(const std::string& out) {
  const auto pos = out.rfind('{');
  if (pos == std::string::npos) return nlohmann::json();
  return nlohmann::json::parse(out.substr(pos), nullptr, false);
}

double rel_l2(const Tensor& a, const Tensor& b) {
  if (a.numel() != b.numel()) return INFINITY;
  double num = 0, den = 0;
  for (int64_t i = 0; i < a.numel(); ++i) {
    const double x = a.data<float>()[i], y = b.data<float>()[i];
    num += (x - y) * (x - y);
    den += y * y;
  }
  return std::sqrt(num / den);
}

// GRASPRT_BENCH_WEIGHTS_DIR: keep the generated weights there and reuse
// them across runs (nothing is deleted); otherwise a per-process /tmp folder
// removed at exit.
const char* kept_dir() {
  return std::getenv("GRASPRT_BENCH_WEIGHTS_DIR");
}
std::string work_root() {
  static const std::string root =
      kept_dir() ? kept_dir() : "/tmp/grasprt_bench_models_" + std::to_string(getpid());
  return root;
}

struct Measured {
  std::unique_ptr<Runner> runner;
  nlohmann::json torch, ours;
  double rel_l2 = -1;
};

Measured& measured(const std::string& kind, const std::string& cfg) {
  static std::map<std::string, Measured> cache;
  Measured& m = cache[kind + "/" + cfg];
  if (m.runner) return m;
  const std::string dir = work_root() + "/" + cfg;
  const std::string model = model_of(kind);
  prepare(cfg, model, dir);
  const int reps = cfg == "sd15" ? 3 : 10;
  const std::string anchor =
      "env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE MALLOC_TOP_PAD_=536870912 /usr/bin/python3 " +
      bench_dir() + "/anchors/torch_diffusion_models.py " + anchor_kind(kind) + " " + dir + "/" +
      model + ".json " + read_text(dir + "/" + model + ".weights_path") + " " + dir + " " +
      std::to_string(reps);
  m.torch = last_json_line(run_capture(anchor));
  m.ours = last_json_line(run_capture(fs::read_symlink("/proc/self/exe").string() + " --peak " +
                                      kind + " " + cfg + " " + dir));
  m.runner = std::make_unique<Runner>(kind, dir, false);
  const Tensor y = m.runner->run();  // warm-up: records the plan
  if (fs::exists(dir + "/torch_out.npy")) {
    m.rel_l2 = rel_l2(y, load_f32(dir + "/torch_out.npy"));
    fs::remove(dir + "/torch_out.npy");
  }
  return m;
}

void bench_pass(benchmark::State& st, const std::string& kind, const std::string& cfg) {
  Measured& m = measured(kind, cfg);
  for (auto _ : st) benchmark::DoNotOptimize(m.runner->run());
  st.counters["rel_l2"] = m.rel_l2;
  auto num = [](const nlohmann::json& j, const char* k) {
    return j.is_object() && j.contains(k) ? j[k].get<double>() : -1.0;
  };
  const double t = num(m.torch, "time_s");
  st.counters["torch_s"] = t;
  st.counters["torch_over_grasprt"] =
      benchmark::Counter(t * static_cast<double>(st.iterations()), benchmark::Counter::kIsRate);
  st.counters["peak_mib"] = num(m.ours, "peak_mib");
  st.counters["torch_peak_mib"] = num(m.torch, "peak_mib");
  st.counters["pass_peak_mib"] = num(m.ours, "pass_peak_mib");
  st.counters["torch_pass_peak_mib"] = num(m.torch, "pass_peak_mib");
}

}  // namespace

int main(int argc, char** argv) {
  grasprt::pin_to_cores(2);
  grasprt::set_num_threads(2);
  if (argc == 5 && std::string(argv[1]) == "--peak") {
    (void)argv[3];
    return peak_main(argv[2], argv[4]);
  }
  for (const char* cfg : {"small", "sd15"}) {
    for (const char* kind : {"unet_forward", "guided_step", "vae_decode", "text_encode"}) {
      auto* b = benchmark::RegisterBenchmark(
          (std::string(kind) + "/" + cfg).c_str(),
          [kind, cfg](benchmark::State& st) { bench_pass(st, kind, cfg); });
      b->Unit(benchmark::kMillisecond)->UseRealTime();
      if (std::string(cfg) == "sd15") {
        b->Iterations(1)->Repetitions(3)->ReportAggregatesOnly(true);
      } else {
        b->MinTime(0.5);
      }
    }
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  if (!kept_dir()) fs::remove_all(work_root());
  return 0;
}

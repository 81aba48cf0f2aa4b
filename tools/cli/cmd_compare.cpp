// `grasprt compare`: runs one diffusion model (or a whole DDIM run) of a
// .grw file on .npy inputs and writes .npy outputs, so any result can be
// compared with PyTorch tensor for tensor.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "engine/file_util.hpp"
#include "engine/npy.hpp"
#include "models/diffusion/autoencoder_kl.hpp"
#include "models/diffusion/clip_text_model.hpp"
#include "models/diffusion/ddim_config.hpp"
#include "models/diffusion/ddim_sampler.hpp"
#include "models/diffusion/unet2d_condition.hpp"
#include "tools/cli/args.hpp"
#include "tools/cli/command.hpp"

namespace grasprt::cli {
namespace {

constexpr const char* kHelp =
    "usage: grasprt compare WHAT --weights MODEL.grw --out-dir DIR [inputs] [options]\n"
    "WHAT and its inputs (.npy files):\n"
    "  text-encoder   --ids IDS (int (B, n))                          -> hidden.npy\n"
    "  unet           --latent Z --context C --timestep T [--cond X]   -> eps.npy\n"
    "  vae-encode     --image I (in [-1, 1])                           -> mean.npy\n"
    "  vae-decode     --latent Z (scaled latent)                       -> image.npy\n"
    "  ddim           --latent Z0 --context C [--cond X] [--steps 50] [--eta E --seed S]\n"
    "                                                  -> final.npy, trajectory.npy (steps, ...)\n"
    "  guidance-grad  --latent Z --context C --timestep T [--cond X] GUIDANCE\n"
    "                                                  -> grad.npy, loss.json (L, L_T, L_I)\n"
    "  guided-ddim    as ddim, plus GUIDANCE [--guided-steps 0,10,20]\n"
    "                                                  -> final.npy, trajectory.npy, "
    "guidance.json,\n"
    "                                                     grad_stepNN.npy\n"
    "CFG (ddim, guided-ddim): --guidance-scale S (> 1: classifier-free guidance) --uncond-context "
    "U\n"
    "         [--image-guidance-scale G (InstructPix2Pix three-way form with --cond; default 1)]\n"
    "GUIDANCE: --key-tokens 1,3,4,9 --corner-cells 0,37,128,255 [--lambda 0.5] [--worst-token]\n"
    "Options: --prefix P (the model's name prefix in the file: text_encoder / unet / vae)\n"
    "         --scheduler-config FILE.json (else the file's 'scheduler.config.*' metadata)\n"
    "Dumps:   --dump NAME[,NAME...] [--dump-dir DIR (default: --out-dir)] writes DIR/NAME.npy\n"
    "         for named intermediates: diffusers module paths of the model (unet: conv_in,\n"
    "         down_blocks.1.resnets.0, ...attentions.0.transformer_blocks.0.attn2[.probs],\n"
    "         mid_block, up_blocks.2.upsamplers.0, conv_out; text-encoder:\n"
    "         text_model.encoder.layers.3; vae-*: encoder.down_blocks.1, decoder.mid_block...)\n"
    "         and for ddim runs step.I.latent, step.I.noise_pred, step.G.grad, step.G.loss, ...\n"
    "         --list-dumps prints every valid name for WHAT and the model (no inputs needed).\n";

Result<std::vector<int>> int_list(const Args& a, const std::string& name, std::vector<int> def) {
  auto v = a.get(name);
  if (!v) return def;
  std::vector<int> out;
  std::stringstream ss(*v);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      out.push_back(std::stoi(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      return make_error(ErrorCode::kInvalidArgument,
                        "--" + name + ": '" + item + "' is not an integer");
    }
  }
  return out;
}

Result<Tensor> input_f32(const Args& a, const std::string& name, bool required = true) {
  auto p = a.get(name);
  if (!p) {
    if (!required) return Tensor();
    return make_error(ErrorCode::kInvalidArgument, "--" + name + " FILE.npy is required");
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor t, read_npy(*p));
  return t.to(DType::kF32);
}

Status write_json(const std::string& path, const nlohmann::json& j) {
  const std::string text = j.dump(1) + "\n";
  return write_file_atomically(path, text.data(), text.size());
}

nlohmann::json loss_json(const diffusion::AttentionLossValue& v) {
  return {{"L", v.loss},
          {"L_T", v.text_loss},
          {"L_I", v.image_loss},
          {"token_max", v.token_max},
          {"corner_max", v.corner_max}};
}

Result<diffusion::GuidanceSpec> guidance_spec(const Args& a) {
  diffusion::GuidanceSpec g;
  GRASPRT_ASSIGN_OR_RETURN(g.key_tokens, int_list(a, "key-tokens", {}));
  GRASPRT_ASSIGN_OR_RETURN(g.corner_cells, int_list(a, "corner-cells", {}));
  GRASPRT_ASSIGN_OR_RETURN(g.steps, int_list(a, "guided-steps", {0, 10, 20}));
  GRASPRT_ASSIGN_OR_RETURN(g.loss.lambda, a.get_double("lambda", g.loss.lambda));
  g.loss.worst_token = a.has("worst-token");
  if (g.key_tokens.empty() && g.corner_cells.empty())
    return make_error(ErrorCode::kInvalidArgument, "give --key-tokens and/or --corner-cells");
  return g;
}

Result<diffusion::DdimScheduler> scheduler(const Args& a, const weights::WeightsFile& f) {
  std::string json;
  if (auto p = a.get("scheduler-config")) {
    std::ifstream in(*p);
    if (!in) return make_error(ErrorCode::kNotFound, "cannot open " + *p);
    std::stringstream ss;
    ss << in.rdbuf();
    json = ss.str();
  } else {
    GRASPRT_ASSIGN_OR_RETURN(json, diffusion::config_json_from_metadata(f, "scheduler"));
  }
  GRASPRT_ASSIGN_OR_RETURN(diffusion::DdimConfig cfg, diffusion::parse_ddim_config(json));
  GRASPRT_ASSIGN_OR_RETURN(const int64_t steps, a.get_int("steps", 50));
  return diffusion::DdimScheduler::create(cfg, static_cast<int>(steps));
}

Result<Tensor> stack(const std::vector<Tensor>& ts) {
  Shape s = ts.at(0).shape();
  std::vector<int64_t> dims{static_cast<int64_t>(ts.size())};
  for (int i = 0; i < s.rank(); ++i) dims.push_back(s[i]);
  GRASPRT_ASSIGN_OR_RETURN(Shape out, Shape::from(dims.data(), static_cast<int>(dims.size())));
  GRASPRT_ASSIGN_OR_RETURN(Tensor y, Tensor::empty(out, DType::kF32));
  for (size_t i = 0; i < ts.size(); ++i)
    std::copy_n(ts[i].data<float>(), ts[i].numel(), y.data<float>() + i * ts[i].numel());
  return y;
}

Result<Tensor> zeros(const Shape& s, DType dt = DType::kF32) {
  return Tensor::zeros(s, dt);
}

// The dump names of WHAT: a listing pass on the smallest zero inputs the
// model accepts (module names do not depend on the input sizes), or the
// DDIM run's step names.
Result<std::vector<std::string>> valid_dumps(const Args& a, const std::string& what,
                                             const weights::WeightsFile& f) {
  diffusion::DumpSink list = diffusion::DumpSink::listing();
  if (what == "text-encoder") {
    GRASPRT_ASSIGN_OR_RETURN(auto m,
                             diffusion::ClipTextModel::load(f, a.get_or("prefix", "text_encoder")));
    GRASPRT_ASSIGN_OR_RETURN(Tensor ids, zeros(Shape{1, 1}, DType::kI64));
    GRASPRT_RETURN_IF_ERROR(m->forward(ids, &list).status());
  } else if (what == "vae-encode" || what == "vae-decode") {
    GRASPRT_ASSIGN_OR_RETURN(auto m, diffusion::AutoencoderKL::load(f, a.get_or("prefix", "vae")));
    const auto& c = m->config();
    if (what == "vae-encode") {
      GRASPRT_ASSIGN_OR_RETURN(Tensor x,
                               zeros(Shape{1, c.in_channels, c.downscale(), c.downscale()}));
      GRASPRT_RETURN_IF_ERROR(m->encode_mean(x, &list).status());
    } else {
      GRASPRT_ASSIGN_OR_RETURN(Tensor z, zeros(Shape{1, c.latent_channels, 1, 1}));
      GRASPRT_RETURN_IF_ERROR(m->decode(z, &list).status());
    }
  } else if (what == "unet") {
    GRASPRT_ASSIGN_OR_RETURN(auto m,
                             diffusion::UNet2DConditionModel::load(f, a.get_or("prefix", "unet")));
    const auto& c = m->config();
    const int64_t side = int64_t{1} << (c.levels() - 1);
    GRASPRT_ASSIGN_OR_RETURN(Tensor x, zeros(Shape{1, c.in_channels, side, side}));
    GRASPRT_ASSIGN_OR_RETURN(Tensor ctx, zeros(Shape{1, 1, c.cross_attention_dim}));
    GRASPRT_RETURN_IF_ERROR(m->forward(x, 0.0, ctx, &list).status());
  } else if (what == "ddim" || what == "guided-ddim") {
    GRASPRT_ASSIGN_OR_RETURN(const int64_t steps, a.get_int("steps", 50));
    diffusion::GuidanceSpec g;
    GRASPRT_ASSIGN_OR_RETURN(g.steps, int_list(a, "guided-steps", {0, 10, 20}));
    return diffusion::ddim_dump_names(static_cast<int>(steps),
                                      what == "guided-ddim" ? &g : nullptr);
  }
  return list.offered();
}

// Parsed --dump: the sink (null without --dump) after the names were checked.
Result<std::unique_ptr<diffusion::DumpSink>> dump_sink(const Args& a, const std::string& what,
                                                       const weights::WeightsFile& f) {
  auto v = a.get("dump");
  if (!v) return std::unique_ptr<diffusion::DumpSink>();
  std::vector<std::string> wanted;
  std::stringstream ss(*v);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) wanted.push_back(item);
  if (wanted.empty()) return make_error(ErrorCode::kInvalidArgument, "--dump: no names given");
  GRASPRT_ASSIGN_OR_RETURN(std::vector<std::string> valid, valid_dumps(a, what, f));
  if (valid.empty())
    return make_error(ErrorCode::kInvalidArgument, "compare " + what + " has no dumps");
  GRASPRT_RETURN_IF_ERROR(diffusion::check_dump_names(wanted, valid));
  return std::make_unique<diffusion::DumpSink>(wanted);
}

// DIR/<name>.npy for every kept dump; a wanted name that never came is an error.
Status write_dumps(const diffusion::DumpSink& sink, const std::string& dir) {
  for (const auto& [name, t] : sink.kept())
    GRASPRT_RETURN_IF_ERROR(write_npy(dir + name + ".npy", t));
  const auto missing = sink.missing();
  if (!missing.empty())
    return make_error(ErrorCode::kNotFound,
                      "dump '" + missing[0] + "' was not produced by this run");
  return Status::ok();
}

Status run_what(const Args& a, const std::string& what, const weights::WeightsFile& f,
                const std::string& out, diffusion::DumpSink* dump);

Status run(const Args& a) {
  if (a.positional().size() != 1) return make_error(ErrorCode::kInvalidArgument, "give one WHAT");
  const std::string what = a.positional()[0];
  const auto wpath = a.get("weights");
  const auto dir = a.get("out-dir");
  if (!wpath) return make_error(ErrorCode::kInvalidArgument, "--weights is required");
  GRASPRT_ASSIGN_OR_RETURN(weights::WeightsFile f, weights::WeightsFile::open(*wpath));
  if (a.has("list-dumps")) {
    GRASPRT_ASSIGN_OR_RETURN(std::vector<std::string> names, valid_dumps(a, what, f));
    for (const auto& n : names) std::printf("%s\n", n.c_str());
    return Status::ok();
  }
  if (!dir) return make_error(ErrorCode::kInvalidArgument, "--out-dir is required");
  GRASPRT_ASSIGN_OR_RETURN(auto sink, dump_sink(a, what, f));
  GRASPRT_RETURN_IF_ERROR(run_what(a, what, f, *dir + "/", sink.get()));
  if (!sink) return Status::ok();
  const std::string dd = a.get_or("dump-dir", *dir);
  std::error_code ec;
  std::filesystem::create_directories(dd, ec);
  if (ec) return make_error(ErrorCode::kIo, "cannot create '" + dd + "': " + ec.message());
  return write_dumps(*sink, dd + "/");
}

Status run_what(const Args& a, const std::string& what, const weights::WeightsFile& f,
                const std::string& out, diffusion::DumpSink* dump) {
  if (what == "text-encoder") {
    GRASPRT_ASSIGN_OR_RETURN(auto m,
                             diffusion::ClipTextModel::load(f, a.get_or("prefix", "text_encoder")));
    const auto ids_path = a.get("ids");
    if (!ids_path) return make_error(ErrorCode::kInvalidArgument, "--ids FILE.npy is required");
    GRASPRT_ASSIGN_OR_RETURN(Tensor ids, read_npy(*ids_path));
    GRASPRT_ASSIGN_OR_RETURN(Tensor y, m->forward(ids, dump));
    return write_npy(out + "hidden.npy", y);
  }
  if (what == "vae-encode" || what == "vae-decode") {
    GRASPRT_ASSIGN_OR_RETURN(auto m, diffusion::AutoencoderKL::load(f, a.get_or("prefix", "vae")));
    if (what == "vae-encode") {
      GRASPRT_ASSIGN_OR_RETURN(Tensor img, input_f32(a, "image"));
      GRASPRT_ASSIGN_OR_RETURN(Tensor y, m->encode_mean(img, dump));
      return write_npy(out + "mean.npy", y);
    }
    GRASPRT_ASSIGN_OR_RETURN(Tensor z, input_f32(a, "latent"));
    GRASPRT_ASSIGN_OR_RETURN(Tensor y, m->decode(z, dump));
    return write_npy(out + "image.npy", y);
  }
  GRASPRT_ASSIGN_OR_RETURN(auto unet,
                           diffusion::UNet2DConditionModel::load(f, a.get_or("prefix", "unet")));
  GRASPRT_ASSIGN_OR_RETURN(Tensor z, input_f32(a, "latent"));
  GRASPRT_ASSIGN_OR_RETURN(Tensor ctx, input_f32(a, "context"));
  GRASPRT_ASSIGN_OR_RETURN(Tensor cond, input_f32(a, "cond", false));
  if (what == "unet" || what == "guidance-grad") {
    GRASPRT_ASSIGN_OR_RETURN(const double t, a.get_double("timestep", -1));
    if (t < 0) return make_error(ErrorCode::kInvalidArgument, "--timestep T is required");
    if (what == "unet") {
      GRASPRT_ASSIGN_OR_RETURN(Tensor sample, diffusion::unet_sample(z, cond));
      GRASPRT_ASSIGN_OR_RETURN(Tensor eps, unet->forward(sample, t, ctx, dump));
      return write_npy(out + "eps.npy", eps);
    }
    GRASPRT_ASSIGN_OR_RETURN(diffusion::GuidanceSpec g, guidance_spec(a));
    Tape tape;
    GRASPRT_ASSIGN_OR_RETURN(diffusion::GuidanceGrad gg,
                             diffusion::attention_guidance_grad(*unet, tape, z, cond, t, ctx, g));
    GRASPRT_RETURN_IF_ERROR(write_npy(out + "grad.npy", gg.grad));
    nlohmann::json j = loss_json(gg.loss);
    j["layers_cross"] = gg.cross_layers;
    j["layers_self"] = gg.self_layers;
    std::printf("L %.10g  L_T %.10g  L_I %.10g\n", gg.loss.loss, gg.loss.text_loss,
                gg.loss.image_loss);
    return write_json(out + "loss.json", j);
  }
  if (what == "ddim" || what == "guided-ddim") {
    GRASPRT_ASSIGN_OR_RETURN(diffusion::DdimScheduler sched, scheduler(a, f));
    diffusion::DdimRunOptions opt;
    GRASPRT_ASSIGN_OR_RETURN(opt.eta, a.get_double("eta", 0.0));
    GRASPRT_ASSIGN_OR_RETURN(const int64_t seed, a.get_int("seed", 0));
    opt.noise_seed = static_cast<uint64_t>(seed);
    GRASPRT_ASSIGN_OR_RETURN(const double gs, a.get_double("guidance-scale", 1.0));
    GRASPRT_ASSIGN_OR_RETURN(const double gi, a.get_double("image-guidance-scale", 1.0));
    GRASPRT_ASSIGN_OR_RETURN(Tensor uncond, input_f32(a, "uncond-context", false));
    opt.guidance_scale = static_cast<float>(gs);
    opt.image_guidance_scale = static_cast<float>(gi);
    if (uncond.defined() && uncond.numel() > 0) opt.uncond_context = &uncond;
    opt.dump = dump;
    diffusion::GuidanceSpec g;
    if (what == "guided-ddim") {
      GRASPRT_ASSIGN_OR_RETURN(g, guidance_spec(a));
      opt.guidance = &g;
    }
    std::vector<Tensor> traj;
    std::vector<diffusion::GuidedStepRecord> rec;
    GRASPRT_ASSIGN_OR_RETURN(Tensor zf,
                             diffusion::ddim_run(*unet, sched, z, cond, ctx, opt, &traj, &rec));
    GRASPRT_RETURN_IF_ERROR(write_npy(out + "final.npy", zf));
    GRASPRT_ASSIGN_OR_RETURN(Tensor tr, stack(traj));
    GRASPRT_RETURN_IF_ERROR(write_npy(out + "trajectory.npy", tr));
    if (opt.guidance) {
      nlohmann::json steps = nlohmann::json::array();
      for (const auto& r : rec) {
        nlohmann::json j = loss_json(r.loss);
        j["step"] = r.step;
        j["t"] = r.timestep;
        j["alpha"] = r.alpha;
        steps.push_back(j);
        char name[32];
        std::snprintf(name, sizeof name, "grad_step%02d.npy", r.step);
        GRASPRT_RETURN_IF_ERROR(write_npy(out + name, r.grad));
        std::printf("step %d (t %d): L %.10g  L_T %.10g  L_I %.10g\n", r.step, r.timestep,
                    r.loss.loss, r.loss.text_loss, r.loss.image_loss);
      }
      GRASPRT_RETURN_IF_ERROR(write_json(out + "guidance.json", {{"steps", steps}}));
    }
    return Status::ok();
  }
  return make_error(ErrorCode::kInvalidArgument, "unknown WHAT '" + what + "'");
}

}  // namespace

int cmd_compare(int argc, char** argv) {
  auto args = Args::parse(argc, argv,
                          {"weights",
                           "out-dir",
                           "prefix",
                           "ids",
                           "latent",
                           "context",
                           "cond",
                           "image",
                           "timestep",
                           "steps",
                           "eta",
                           "seed",
                           "key-tokens",
                           "corner-cells",
                           "lambda",
                           "guided-steps",
                           "scheduler-config",
                           "guidance-scale",
                           "image-guidance-scale",
                           "uncond-context",
                           "dump",
                           "dump-dir"},
                          {"worst-token", "list-dumps", "help"});
  if (!args) return report_error("compare", args.status());
  if (args->has("help") || args->positional().empty()) {
    std::fputs(kHelp, stdout);
    return args->has("help") ? 0 : 2;
  }
  const Status s = run(args.value());
  if (!s.is_ok()) return report_error("compare", s);
  return 0;
}

}  // namespace grasprt::cli

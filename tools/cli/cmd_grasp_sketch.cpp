// `grasprt grasp-sketch`: the main job's diffusion stage. Object image (or the
// built-in sample mug, or a ready object sketch) + grasp instruction ->
// object sketch, corner cells, key tokens, a guided DDIM run of the U-Net
// conditioned on the sketch and the encoded instruction, the grasp sketch PNG
// and the attention-map PNGs.
//
// Models: a weights file (--weights, e.g. from `grasprt make-sample
// --diffusion latent`) or the built-in pixel model. Latent mode when the file
// has a VAE (InstructPix2Pix convention, docs/diffusion.md "Latent mode"):
// the sketch, at the model's pixel size in [-1, 1] on 3 channels, is encoded
// to the VAE's latent mean (NOT multiplied by the scaling factor) as the
// condition; the run is in latent space; the final latent is decoded
// (/ scaling factor) and clamp(x / 2 + 0.5, 0, 1) is the grasp sketch.
// Until a trained model exists all weights are SEEDED RANDOM (said on stdout
// and in summary.json): the pictures show the pipeline working, not a
// meaningful grasp.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "engine/file_util.hpp"
#include "engine/npy.hpp"
#include "engine/rng.hpp"
#include "models/diffusion/ddim_sampler.hpp"
#include "models/diffusion/diffusion_bundle.hpp"
#include "models/diffusion/guidance_combine.hpp"
#include "models/diffusion/instruction_parser.hpp"
#include "models/diffusion/object_sketch.hpp"
#include "models/diffusion/random_weights.hpp"
#include "models/diffusion/sample_model.hpp"
#include "models/diffusion/sample_object.hpp"
#include "tools/cli/args.hpp"
#include "tools/cli/command.hpp"

namespace grasprt::cli {
namespace {
namespace gd = diffusion;

constexpr const char* kHelp =
    "usage: grasprt grasp-sketch [IMAGE | --sketch SKETCH.png | --sample] --out-dir DIR\n"
    "         [--weights MODEL.grw] [--instruction TEXT] [--seed N] [--steps N] [--lambda X]\n"
    "         [--guidance-scale S (> 1: classifier-free guidance on the instruction)]\n"
    "         [--image-guidance-scale G (InstructPix2Pix three-way form on the sketch)]\n"
    "         [--dump NAME[,NAME...] [--dump-dir DIR]] [--list-dumps]\n"
    "Writes DIR/object_sketch.png, DIR/grasp_sketch.png, DIR/attention_token_<s>.png,\n"
    "DIR/attention_corner_<h>.png and DIR/summary.json. Without --weights it runs the\n"
    "built-in pixel model (32x32, no VAE); `grasprt make-sample --diffusion latent -o F`\n"
    "writes a latent (VAE) model. All weights are seeded random until a trained model\n"
    "exists. A sketch of any size is padded to a square and resized to 256x256 (noted\n"
    "on stdout), then area-resized to the model's pixel size.\n"
    "Dumps: vae_input, condition, initial_latent, step.I.latent, step.I.noise_pred,\n"
    "step.G.grad/.loss/.cross_map/.self_map/.guided_latent, decoded (latent mode), image.\n";

constexpr int kSketchSide = 256;  // the paper's sketch size; corner cells are taken here

// The built-in pixel model: seeded random weights, a word vocabulary of
// Table I and the prompt's words.
Result<gd::DiffusionBundle> builtin_model(const std::string& prompt, uint64_t seed) {
  gd::DiffusionBundle b;
  GRASPRT_ASSIGN_OR_RETURN(
      b.tokenizer, gd::make_word_tokenizer(gd::sample_word_vocab(prompt), gd::SpecialTokens{}));
  gd::SampleModelConfigs c = gd::sample_model_configs(gd::SampleModelKind::kPixel);
  GRASPRT_ASSIGN_OR_RETURN(gd::UNetConfig ucfg, gd::parse_unet_config(c.unet));
  GRASPRT_ASSIGN_OR_RETURN(gd::ClipTextConfig ccfg, gd::parse_clip_text_config(c.text_encoder));
  ccfg.vocab_size = b.tokenizer->vocab_size();
  GRASPRT_ASSIGN_OR_RETURN(
      b.file, gd::random_weights_file({{"text_encoder", gd::clip_text_tensor_specs(ccfg)},
                                       {"unet", gd::unet_tensor_specs(ucfg)}},
                                      seed));
  GRASPRT_ASSIGN_OR_RETURN(
      b.text_encoder, gd::ClipTextModel::create(gd::ParamSource(&b.file, "text_encoder"), ccfg));
  GRASPRT_ASSIGN_OR_RETURN(
      b.unet, gd::UNet2DConditionModel::create(gd::ParamSource(&b.file, "unet"), ucfg));
  GRASPRT_ASSIGN_OR_RETURN(b.scheduler, gd::parse_ddim_config(c.scheduler));
  return b;
}

Result<Tensor> encode_text(const gd::DiffusionBundle& m, const gd::PromptTokens& pt) {
  GRASPRT_ASSIGN_OR_RETURN(
      Tensor ids, Tensor::empty(Shape{1, static_cast<int64_t>(pt.ids.size())}, DType::kI32));
  std::copy(pt.ids.begin(), pt.ids.end(), ids.data<int32_t>());
  return m.text_encoder->forward(ids);
}

// (1, channels, side, side): the 8-bit sketch in [-1, 1] on every channel.
Result<Tensor> sketch_tensor(const cv::Mat& sketch, int side, int channels) {
  cv::Mat small;
  cv::resize(sketch, small, cv::Size(side, side), 0, 0, cv::INTER_AREA);
  GRASPRT_ASSIGN_OR_RETURN(Tensor t, Tensor::empty(Shape{1, channels, side, side}, DType::kF32));
  const int plane = side * side;
  for (int c = 0; c < channels; ++c)
    for (int i = 0; i < plane; ++i) t.data<float>()[c * plane + i] = small.data[i] / 127.5f - 1.0f;
  return t;
}

// image (1, C, s, s) in [0, 1] -> 8-bit gray (C = 1) or colour (C = 3, RGB
// planes), upscaled (nearest) to `out_side` when smaller.
Result<cv::Mat> image_png(const Tensor& image, int out_side) {
  const int c = static_cast<int>(image.dim(1)), s = static_cast<int>(image.dim(2));
  if (c != 1 && c != 3)
    return make_error(ErrorCode::kUnsupported,
                      "grasp sketch: " + std::to_string(c) + " channels cannot be a PNG");
  cv::Mat m(s, s, c == 1 ? CV_8UC1 : CV_8UC3);
  const float* d = image.data<float>();
  for (int i = 0; i < s * s; ++i)
    for (int k = 0; k < c; ++k)  // OpenCV stores BGR
      m.data[i * c + (c == 3 ? 2 - k : k)] = static_cast<uint8_t>(d[k * s * s + i] * 255.0f + 0.5f);
  if (s >= out_side) return m;
  cv::Mat big;
  cv::resize(m, big, cv::Size(out_side, out_side), 0, 0, cv::INTER_NEAREST);
  return big;
}

cv::Mat map_png(const float* d, int h, int w, int out_side) {
  cv::Mat m(h, w, CV_8UC1);
  const float lo = *std::min_element(d, d + h * w), hi = *std::max_element(d, d + h * w);
  for (int i = 0; i < h * w; ++i) {
    const float x = hi > lo ? (d[i] - lo) / (hi - lo) : 0.0f;
    m.data[i] = static_cast<uint8_t>(std::clamp(x, 0.0f, 1.0f) * 255.0f + 0.5f);
  }
  cv::Mat big;
  cv::resize(m, big, cv::Size(out_side, out_side), 0, 0, cv::INTER_NEAREST);
  return big;
}

std::vector<std::string> split_names(const std::string& s) {
  std::vector<std::string> v;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) v.push_back(item);
  return v;
}

std::vector<std::string> dump_names(int steps, const gd::GuidanceSpec& g, bool latent) {
  std::vector<std::string> n;
  if (latent) n.push_back("vae_input");
  n.push_back("condition");
  n.push_back("initial_latent");
  for (auto& s : gd::ddim_dump_names(steps, &g)) n.push_back(std::move(s));
  if (latent) n.push_back("decoded");
  n.push_back("image");
  return n;
}

Status run(const Args& a) {
  GRASPRT_ASSIGN_OR_RETURN(const int64_t seed, a.get_int("seed", 0));
  GRASPRT_ASSIGN_OR_RETURN(const int64_t steps, a.get_int("steps", 50));
  const std::string prompt = a.get_or("instruction", gd::sample_instruction());
  gd::DiffusionBundle m;
  std::string weights_note;
  if (auto w = a.get("weights")) {
    GRASPRT_ASSIGN_OR_RETURN(weights::WeightsFile f, weights::WeightsFile::open(*w));
    GRASPRT_ASSIGN_OR_RETURN(m, gd::load_diffusion_bundle(std::move(f)));
    auto gw = m.file.metadata().get<std::string>("general.weights");
    weights_note = *w + (gw ? " (" + gw.value() + ")" : "");
  } else {
    GRASPRT_ASSIGN_OR_RETURN(m, builtin_model(prompt, static_cast<uint64_t>(seed)));
    weights_note = "built-in pixel model, seeded random weights (seed " + std::to_string(seed) +
                   "); not a trained model";
  }
  const bool latent = m.vae != nullptr;
  const gd::UNetConfig& ucfg = m.unet->config();
  const int px = m.pixel_size(), side = ucfg.sample_size;
  gd::GuidanceSpec g;
  GRASPRT_ASSIGN_OR_RETURN(g.loss.lambda, a.get_double("lambda", g.loss.lambda));
  if (a.has("list-dumps")) {
    for (const auto& n : dump_names(static_cast<int>(steps), g, latent))
      std::printf("%s\n", n.c_str());
    return Status::ok();
  }
  const auto dir = a.get("out-dir");
  if (!dir) return make_error(ErrorCode::kInvalidArgument, "--out-dir DIR is required");
  std::unique_ptr<gd::DumpSink> dump;
  if (auto d = a.get("dump")) {
    const auto wanted = split_names(*d);
    GRASPRT_RETURN_IF_ERROR(
        gd::check_dump_names(wanted, dump_names(static_cast<int>(steps), g, latent)));
    dump = std::make_unique<gd::DumpSink>(wanted);
  }
  std::error_code ec;
  std::filesystem::create_directories(*dir, ec);
  if (ec) return make_error(ErrorCode::kIo, "cannot create '" + *dir + "': " + ec.message());
  const std::string out = *dir + "/";
  std::printf(
      "NOTE: weights: %s - no trained GraspControl model yet; the grasp sketch is not "
      "meaningful. Mode: %s (%dx%d pixels, U-Net at %dx%d).\n",
      weights_note.c_str(), latent ? "latent (VAE)" : "pixel", px, px, side, side);

  // The object sketch at the paper's 256x256 (corners are taken there).
  cv::Mat sketch;
  std::string sketch_note;
  if (auto sp = a.get("sketch")) {
    GRASPRT_ASSIGN_OR_RETURN(cv::Mat raw, gd::read_image(*sp));
    GRASPRT_ASSIGN_OR_RETURN(sketch, gd::conform_sketch(raw, kSketchSide, &sketch_note));
    if (!sketch_note.empty()) std::printf("note: %s\n", sketch_note.c_str());
  } else {
    cv::Mat image;
    if (a.positional().empty() || a.has("sample")) {
      image = gd::draw_sample_mug(256);
    } else {
      GRASPRT_ASSIGN_OR_RETURN(image, gd::read_image(a.positional()[0]));
    }
    GRASPRT_ASSIGN_OR_RETURN(sketch, gd::extract_object_sketch(image));
  }
  GRASPRT_RETURN_IF_ERROR(gd::write_image(out + "object_sketch.png", sketch));
  GRASPRT_ASSIGN_OR_RETURN(gd::SketchCorners corners, gd::sketch_corners(sketch));

  GRASPRT_ASSIGN_OR_RETURN(gd::PromptTokens pt, m.tokenizer->encode(prompt));
  if (pt.truncated) std::fprintf(stderr, "warning: %s\n", pt.warning.c_str());
  GRASPRT_ASSIGN_OR_RETURN(gd::ParsedInstruction parsed, gd::parse_instruction(pt));
  GRASPRT_ASSIGN_OR_RETURN(Tensor ctx, encode_text(m, pt));

  // Condition: the sketch at the model's pixel size in [-1, 1]; in latent
  // mode its VAE latent mean, unscaled (diffusers' InstructPix2Pix).
  Tensor cond;
  const int cond_channels = ucfg.in_channels - ucfg.out_channels;
  if (latent) {
    GRASPRT_ASSIGN_OR_RETURN(Tensor x, sketch_tensor(sketch, px, m.vae->config().in_channels));
    if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("vae_input", x));
    GRASPRT_ASSIGN_OR_RETURN(cond, m.vae->encode_mean(x));
  } else {
    GRASPRT_ASSIGN_OR_RETURN(cond, sketch_tensor(sketch, px, cond_channels));
  }
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("condition", cond));
  GRASPRT_ASSIGN_OR_RETURN(Tensor z0,
                           Tensor::empty(Shape{1, ucfg.out_channels, side, side}, DType::kF32));
  Philox(static_cast<uint64_t>(seed), 1000)
      .fill_normal(z0.data<float>(), static_cast<size_t>(z0.numel()));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("initial_latent", z0));

  GRASPRT_ASSIGN_OR_RETURN(gd::DdimScheduler sched,
                           gd::DdimScheduler::create(m.scheduler, static_cast<int>(steps)));
  g.key_tokens = parsed.key_tokens;
  g.corner_cells = corners.unique_cells;
  gd::DdimRunOptions opt;
  opt.guidance = &g;
  opt.dump = dump.get();
  GRASPRT_ASSIGN_OR_RETURN(const double gs, a.get_double("guidance-scale", 1.0));
  GRASPRT_ASSIGN_OR_RETURN(const double gi, a.get_double("image-guidance-scale", 1.0));
  opt.guidance_scale = static_cast<float>(gs);
  opt.image_guidance_scale = static_cast<float>(gi);
  Tensor uncond;
  if (gd::text_guidance_active(opt.guidance_scale)) {
    GRASPRT_ASSIGN_OR_RETURN(uncond, encode_text(m, m.tokenizer->encode_unconditional()));
    opt.uncond_context = &uncond;
  }
  std::vector<gd::GuidedStepRecord> rec;
  GRASPRT_ASSIGN_OR_RETURN(Tensor zf,
                           gd::ddim_run(*m.unet, sched, z0, cond, ctx, opt, nullptr, &rec));

  // The grasp sketch in [0, 1]: decoded latent, or the pixel sample itself.
  Tensor x = zf;
  if (latent) {
    GRASPRT_ASSIGN_OR_RETURN(x, m.vae->decode(zf));
    if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("decoded", x));
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor image, Tensor::empty(x.shape(), DType::kF32));
  for (int64_t i = 0; i < x.numel(); ++i)
    image.data<float>()[i] = std::clamp(x.data<float>()[i] * 0.5f + 0.5f, 0.0f, 1.0f);
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("image", image));
  GRASPRT_ASSIGN_OR_RETURN(cv::Mat png, image_png(image, kSketchSide));
  GRASPRT_RETURN_IF_ERROR(gd::write_image(out + "grasp_sketch.png", png));

  nlohmann::json summary;
  summary["weights"] = weights_note;
  summary["mode"] = latent ? "latent" : "pixel";
  summary["pixel_size"] = px;
  summary["unet_size"] = side;
  if (!sketch_note.empty()) summary["sketch_note"] = sketch_note;
  summary["instruction"] = prompt;
  summary["key_tokens"] = g.key_tokens;
  summary["corner_cells"] = g.corner_cells;
  summary["steps"] = nlohmann::json::array();
  for (const auto& r : rec)
    summary["steps"].push_back({{"step", r.step},
                                {"t", r.timestep},
                                {"L", r.loss.loss},
                                {"L_T", r.loss.text_loss},
                                {"L_I", r.loss.image_loss}});
  if (!rec.empty()) {
    const auto& last = rec.back();
    const int n = static_cast<int>(last.cross_map.dim(2));
    std::vector<float> map(256);
    for (int s : g.key_tokens) {
      for (int p = 0; p < 256; ++p)
        map[static_cast<size_t>(p)] = last.cross_map.data<float>()[p * n + s];
      GRASPRT_RETURN_IF_ERROR(gd::write_image(out + "attention_token_" + std::to_string(s) + ".png",
                                              map_png(map.data(), 16, 16, 256)));
    }
    for (int h : g.corner_cells) {
      GRASPRT_RETURN_IF_ERROR(
          gd::write_image(out + "attention_corner_" + std::to_string(h) + ".png",
                          map_png(last.self_map.data<float>() + h * 256, 16, 16, 256)));
    }
  }
  for (const auto& r : rec)
    std::printf("guided step %d (t %d): L %.6f  L_T %.6f  L_I %.6f\n", r.step, r.timestep,
                r.loss.loss, r.loss.text_loss, r.loss.image_loss);
  const std::string text = summary.dump(1) + "\n";
  GRASPRT_RETURN_IF_ERROR(write_file_atomically(out + "summary.json", text.data(), text.size()));
  if (dump) {
    const std::string dd = a.get_or("dump-dir", *dir) + "/";
    std::filesystem::create_directories(dd, ec);
    if (ec) return make_error(ErrorCode::kIo, "cannot create '" + dd + "': " + ec.message());
    for (const auto& [name, t] : dump->kept())
      GRASPRT_RETURN_IF_ERROR(write_npy(dd + name + ".npy", t));
  }
  std::printf("wrote %sgrasp_sketch.png, object_sketch.png, attention maps, summary.json\n",
              out.c_str());
  return Status::ok();
}

}  // namespace

int cmd_grasp_sketch(int argc, char** argv) {
  auto args = Args::parse(argc, argv,
                          {"out-dir", "instruction", "seed", "steps", "lambda", "guidance-scale",
                           "image-guidance-scale", "weights", "sketch", "dump", "dump-dir"},
                          {"sample", "list-dumps", "help"});
  if (!args) return report_error("grasp-sketch", args.status());
  if (args->has("help")) {
    std::fputs(kHelp, stdout);
    return 0;
  }
  const Status s = run(args.value());
  if (!s.is_ok()) return report_error("grasp-sketch", s);
  return 0;
}

}  // namespace grasprt::cli

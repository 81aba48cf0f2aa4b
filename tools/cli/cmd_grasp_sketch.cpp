// `grasprt grasp-sketch`: the main job's diffusion stage. Object image (or the
// built-in sample mug) + grasp instruction -> object sketch, corner cells,
// key tokens, a guided DDIM run of the U-Net conditioned on the sketch and
// the encoded instruction, the grasp sketch PNG and the attention-map PNGs.
// Until a trained model exists the text encoder and the U-Net carry SEEDED
// RANDOM WEIGHTS (said on stdout and in summary.json): the pictures show the
// pipeline working, not a meaningful grasp.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "engine/file_util.hpp"
#include "engine/rng.hpp"
#include "models/diffusion/clip_pretokenizer.hpp"
#include "models/diffusion/clip_text_model.hpp"
#include "models/diffusion/ddim_sampler.hpp"
#include "models/diffusion/guidance_combine.hpp"
#include "models/diffusion/instruction_parser.hpp"
#include "models/diffusion/object_sketch.hpp"
#include "models/diffusion/random_weights.hpp"
#include "models/diffusion/sample_object.hpp"
#include "models/diffusion/text_tokenizer.hpp"
#include "models/diffusion/unet2d_condition.hpp"
#include "tools/cli/args.hpp"
#include "tools/cli/command.hpp"

namespace grasprt::cli {
namespace {
namespace gd = diffusion;

constexpr const char* kHelp =
    "usage: grasprt grasp-sketch [IMAGE | --sample] --out-dir DIR [--instruction TEXT]\n"
    "         [--seed N] [--steps N] [--lambda X]\n"
    "         [--guidance-scale S (> 1: classifier-free guidance on the instruction)]\n"
    "         [--image-guidance-scale G (InstructPix2Pix three-way form on the sketch)]\n"
    "Writes DIR/object_sketch.png, DIR/grasp_sketch.png, DIR/attention_token_<s>.png,\n"
    "DIR/attention_corner_<h>.png and DIR/summary.json. Runs on seeded random weights\n"
    "(pixel mode, 32x32, no VAE) until a trained model exists.\n";

constexpr int kRes = 32;  // pixel-mode resolution: its 2x-down level is the 16x16 grid

gd::UNetConfig default_unet() {
  gd::UNetConfig c;
  c.sample_size = kRes;
  c.in_channels = 2;  // [noisy image, object sketch]
  c.out_channels = 1;
  c.down_block_types = {gd::DownBlockType::kCrossAttnDown, gd::DownBlockType::kCrossAttnDown};
  c.up_block_types = {gd::UpBlockType::kCrossAttnUp, gd::UpBlockType::kCrossAttnUp};
  c.block_out_channels = {32, 64};
  c.layers_per_block = {1, 1};
  c.transformer_layers_per_block = {1, 1};
  c.num_heads = {4, 4};
  c.norm_num_groups = 8;
  c.cross_attention_dim = 32;
  return c;
}

gd::ClipTextConfig default_clip(int vocab) {
  gd::ClipTextConfig c;
  c.vocab_size = vocab;
  c.hidden_size = 32;
  c.intermediate_size = 64;
  c.num_hidden_layers = 2;
  c.num_attention_heads = 4;
  c.bos_token_id = 0;
  c.eos_token_id = 1;
  c.pad_token_id = 1;
  return c;
}

// Word vocabulary: the special tokens, Table I's phrases and the prompt's words.
std::vector<std::string> word_vocab(const std::string& prompt) {
  std::vector<std::string> v = {"<|startoftext|>", "<|endoftext|>"};
  std::set<std::string> seen(v.begin(), v.end());
  auto add_text = [&](const std::string& text) {
    for (const auto& p : gd::pretokenize(gd::normalize_prompt(text)))
      if (seen.insert(p.text).second) v.push_back(p.text);
  };
  const auto voc = gd::InstructionVocabulary::table_one();
  for (const auto* list : {&voc.objects, &voc.tasks, &voc.positions, &voc.orientations})
    for (const auto& s : *list) add_text(s);
  add_text(prompt);
  return v;
}

cv::Mat to_png(const float* d, int h, int w, bool signed_range, int out_side) {
  cv::Mat m(h, w, CV_8UC1);
  float lo = 0, hi = 1;
  if (!signed_range) {
    lo = *std::min_element(d, d + h * w);
    hi = *std::max_element(d, d + h * w);
  }
  for (int i = 0; i < h * w; ++i) {
    const float x =
        signed_range ? (d[i] + 1.0f) * 0.5f : (hi > lo ? (d[i] - lo) / (hi - lo) : 0.0f);
    m.data[i] = static_cast<uint8_t>(std::clamp(x, 0.0f, 1.0f) * 255.0f + 0.5f);
  }
  cv::Mat big;
  cv::resize(m, big, cv::Size(out_side, out_side), 0, 0, cv::INTER_NEAREST);
  return big;
}

Status run(const Args& a) {
  const auto dir = a.get("out-dir");
  if (!dir) return make_error(ErrorCode::kInvalidArgument, "--out-dir DIR is required");
  std::error_code ec;
  std::filesystem::create_directories(*dir, ec);
  if (ec) return make_error(ErrorCode::kIo, "cannot create '" + *dir + "': " + ec.message());
  const std::string out = *dir + "/";
  GRASPRT_ASSIGN_OR_RETURN(const int64_t seed, a.get_int("seed", 0));
  GRASPRT_ASSIGN_OR_RETURN(const int64_t steps, a.get_int("steps", 50));
  const std::string prompt = a.get_or("instruction", gd::sample_instruction());
  cv::Mat image;
  if (a.positional().empty() || a.has("sample")) {
    image = gd::draw_sample_mug(256);
  } else {
    GRASPRT_ASSIGN_OR_RETURN(image, gd::read_image(a.positional()[0]));
  }
  GRASPRT_ASSIGN_OR_RETURN(cv::Mat sketch, gd::extract_object_sketch(image));
  GRASPRT_RETURN_IF_ERROR(gd::write_image(out + "object_sketch.png", sketch));
  GRASPRT_ASSIGN_OR_RETURN(gd::SketchCorners corners, gd::sketch_corners(sketch));

  GRASPRT_ASSIGN_OR_RETURN(auto tok,
                           gd::make_word_tokenizer(word_vocab(prompt), gd::SpecialTokens{}));
  GRASPRT_ASSIGN_OR_RETURN(gd::PromptTokens pt, tok->encode(prompt));
  if (pt.truncated) std::fprintf(stderr, "warning: %s\n", pt.warning.c_str());
  GRASPRT_ASSIGN_OR_RETURN(gd::ParsedInstruction parsed, gd::parse_instruction(pt));

  const gd::UNetConfig ucfg = default_unet();
  const gd::ClipTextConfig ccfg = default_clip(tok->vocab_size());
  GRASPRT_ASSIGN_OR_RETURN(
      weights::WeightsFile wf,
      gd::random_weights_file({{"text_encoder", gd::clip_text_tensor_specs(ccfg)},
                               {"unet", gd::unet_tensor_specs(ucfg)}},
                              static_cast<uint64_t>(seed)));
  std::printf(
      "NOTE: seeded random weights (seed %lld) - no trained GraspControl model yet; "
      "the grasp sketch is not meaningful.\n",
      static_cast<long long>(seed));
  GRASPRT_ASSIGN_OR_RETURN(auto clip,
                           gd::ClipTextModel::create(gd::ParamSource(&wf, "text_encoder"), ccfg));
  GRASPRT_ASSIGN_OR_RETURN(auto unet,
                           gd::UNet2DConditionModel::create(gd::ParamSource(&wf, "unet"), ucfg));

  GRASPRT_ASSIGN_OR_RETURN(
      Tensor ids, Tensor::empty(Shape{1, static_cast<int64_t>(pt.ids.size())}, DType::kI32));
  std::copy(pt.ids.begin(), pt.ids.end(), ids.data<int32_t>());
  GRASPRT_ASSIGN_OR_RETURN(Tensor ctx, clip->forward(ids));

  // Condition: the sketch at 32x32 in [-1, 1] (lines dark on white).
  cv::Mat small;
  cv::resize(sketch, small, cv::Size(kRes, kRes), 0, 0, cv::INTER_AREA);
  GRASPRT_ASSIGN_OR_RETURN(Tensor cond, Tensor::empty(Shape{1, 1, kRes, kRes}, DType::kF32));
  for (int i = 0; i < kRes * kRes; ++i) cond.data<float>()[i] = small.data[i] / 127.5f - 1.0f;
  GRASPRT_ASSIGN_OR_RETURN(Tensor z0, Tensor::empty(Shape{1, 1, kRes, kRes}, DType::kF32));
  Philox(static_cast<uint64_t>(seed), 1000).fill_normal(z0.data<float>(), kRes * kRes);

  gd::DdimConfig dc;
  dc.beta_start = 0.00085;
  dc.beta_end = 0.012;
  dc.beta_schedule = gd::BetaSchedule::kScaledLinear;
  dc.steps_offset = 1;
  dc.set_alpha_to_one = false;
  dc.clip_sample = false;
  GRASPRT_ASSIGN_OR_RETURN(gd::DdimScheduler sched,
                           gd::DdimScheduler::create(dc, static_cast<int>(steps)));
  gd::GuidanceSpec g;
  g.key_tokens = parsed.key_tokens;
  g.corner_cells = corners.unique_cells;
  GRASPRT_ASSIGN_OR_RETURN(g.loss.lambda, a.get_double("lambda", g.loss.lambda));
  gd::DdimRunOptions opt;
  opt.guidance = &g;
  GRASPRT_ASSIGN_OR_RETURN(const double gs, a.get_double("guidance-scale", 1.0));
  GRASPRT_ASSIGN_OR_RETURN(const double gi, a.get_double("image-guidance-scale", 1.0));
  opt.guidance_scale = static_cast<float>(gs);
  opt.image_guidance_scale = static_cast<float>(gi);
  Tensor uncond;
  if (gd::text_guidance_active(opt.guidance_scale)) {
    const gd::PromptTokens ut = tok->encode_unconditional();
    GRASPRT_ASSIGN_OR_RETURN(
        Tensor uids, Tensor::empty(Shape{1, static_cast<int64_t>(ut.ids.size())}, DType::kI32));
    std::copy(ut.ids.begin(), ut.ids.end(), uids.data<int32_t>());
    GRASPRT_ASSIGN_OR_RETURN(uncond, clip->forward(uids));
    opt.uncond_context = &uncond;
  }
  std::vector<gd::GuidedStepRecord> rec;
  GRASPRT_ASSIGN_OR_RETURN(Tensor zf,
                           gd::ddim_run(*unet, sched, z0, cond, ctx, opt, nullptr, &rec));
  GRASPRT_RETURN_IF_ERROR(
      gd::write_image(out + "grasp_sketch.png", to_png(zf.data<float>(), kRes, kRes, true, 256)));

  nlohmann::json summary;
  summary["weights"] = "seeded random (seed " + std::to_string(seed) + "); not a trained model";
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
                                              to_png(map.data(), 16, 16, false, 256)));
    }
    for (int h : g.corner_cells) {
      GRASPRT_RETURN_IF_ERROR(
          gd::write_image(out + "attention_corner_" + std::to_string(h) + ".png",
                          to_png(last.self_map.data<float>() + h * 256, 16, 16, false, 256)));
    }
  }
  for (const auto& r : rec)
    std::printf("guided step %d (t %d): L %.6f  L_T %.6f  L_I %.6f\n", r.step, r.timestep,
                r.loss.loss, r.loss.text_loss, r.loss.image_loss);
  const std::string text = summary.dump(1) + "\n";
  GRASPRT_RETURN_IF_ERROR(write_file_atomically(out + "summary.json", text.data(), text.size()));
  std::printf("wrote %sgrasp_sketch.png, object_sketch.png, attention maps, summary.json\n",
              out.c_str());
  return Status::ok();
}

}  // namespace

int cmd_grasp_sketch(int argc, char** argv) {
  auto args = Args::parse(argc, argv,
                          {"out-dir", "instruction", "seed", "steps", "lambda", "guidance-scale",
                           "image-guidance-scale"},
                          {"sample", "help"});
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

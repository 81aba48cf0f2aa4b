#include "models/diffusion/sample_model.hpp"

#include <set>

#include "models/diffusion/clip_pretokenizer.hpp"
#include "models/diffusion/clip_text_config.hpp"
#include "models/diffusion/instruction_parser.hpp"
#include "models/diffusion/random_weights.hpp"
#include "models/diffusion/sample_object.hpp"
#include "models/diffusion/tokenizer_metadata.hpp"
#include "models/diffusion/unet_config.hpp"
#include "models/diffusion/vae_config.hpp"
#include "weights/config_json.hpp"
#include "weights/writer.hpp"

namespace grasprt::diffusion {

std::vector<std::string> sample_word_vocab(const std::string& text) {
  std::vector<std::string> v = {"<|startoftext|>", "<|endoftext|>"};
  std::set<std::string> seen(v.begin(), v.end());
  auto add_text = [&](const std::string& t) {
    for (const auto& p : pretokenize(normalize_prompt(t)))
      if (seen.insert(p.text).second) v.push_back(p.text);
  };
  const auto voc = InstructionVocabulary::table_one();
  for (const auto* list : {&voc.objects, &voc.tasks, &voc.positions, &voc.orientations})
    for (const auto& s : *list) add_text(s);
  add_text(text);
  return v;
}

SampleModelConfigs sample_model_configs(SampleModelKind kind) {
  SampleModelConfigs c;
  // Table I plus the words of Table II's templates and the sample instruction.
  c.vocab = sample_word_vocab(
      std::string(sample_instruction()) +
      " grasp the to it can be from with at of on a an and please so that ensuring use hold");
  c.text_encoder = R"({"vocab_size": )" + std::to_string(c.vocab.size()) +
                   R"(, "hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 2,
      "num_attention_heads": 4, "max_position_embeddings": 77, "hidden_act": "quick_gelu",
      "bos_token_id": 0, "eos_token_id": 1, "pad_token_id": 1})";
  c.scheduler = R"({"num_train_timesteps": 1000, "beta_start": 0.00085, "beta_end": 0.012,
      "beta_schedule": "scaled_linear", "steps_offset": 1, "set_alpha_to_one": false,
      "clip_sample": false, "prediction_type": "epsilon"})";
  const std::string blocks =
      R"("down_block_types": ["CrossAttnDownBlock2D", "CrossAttnDownBlock2D"],
      "up_block_types": ["CrossAttnUpBlock2D", "CrossAttnUpBlock2D"], "block_out_channels": [32, 64],
      "layers_per_block": 1, "attention_head_dim": 4, "norm_num_groups": 8, "cross_attention_dim": 32)";
  if (kind == SampleModelKind::kPixel) {
    c.unet = R"({"sample_size": 32, "in_channels": 2, "out_channels": 1, )" + blocks + "}";
  } else {
    c.unet = R"({"sample_size": 16, "in_channels": 8, "out_channels": 4, )" + blocks + "}";
    c.vae = R"({"in_channels": 3, "out_channels": 3, "latent_channels": 4,
        "down_block_types": ["DownEncoderBlock2D", "DownEncoderBlock2D"],
        "up_block_types": ["UpDecoderBlock2D", "UpDecoderBlock2D"], "block_out_channels": [16, 32],
        "layers_per_block": 1, "norm_num_groups": 8, "sample_size": 32, "scaling_factor": 0.18215})";
  }
  return c;
}

Status write_sample_model(const std::string& path, SampleModelKind kind, uint64_t seed) {
  const SampleModelConfigs c = sample_model_configs(kind);
  GRASPRT_ASSIGN_OR_RETURN(ClipTextConfig clip, parse_clip_text_config(c.text_encoder));
  GRASPRT_ASSIGN_OR_RETURN(UNetConfig unet, parse_unet_config(c.unet));
  std::vector<PrefixedSpecs> specs = {{"text_encoder", clip_text_tensor_specs(clip)},
                                      {"unet", unet_tensor_specs(unet)}};
  weights::Metadata meta;
  GRASPRT_RETURN_IF_ERROR(
      weights::embed_json_config(c.text_encoder, "text_encoder.config.", &meta, "text_encoder"));
  GRASPRT_RETURN_IF_ERROR(weights::embed_json_config(c.unet, "unet.config.", &meta, "unet"));
  GRASPRT_RETURN_IF_ERROR(
      weights::embed_json_config(c.scheduler, "scheduler.config.", &meta, "scheduler"));
  if (!c.vae.empty()) {
    GRASPRT_ASSIGN_OR_RETURN(VaeConfig vae, parse_vae_config(c.vae));
    specs.push_back({"vae", vae_tensor_specs(vae)});
    GRASPRT_RETURN_IF_ERROR(weights::embed_json_config(c.vae, "vae.config.", &meta, "vae"));
  }
  weights::Writer w;
  w.set_metadata("general.name", std::string(kind == SampleModelKind::kLatent
                                                 ? "grasprt sample latent diffusion model"
                                                 : "grasprt sample pixel diffusion model"));
  w.set_metadata("general.weights",
                 "seeded random weights (seed " + std::to_string(seed) + "); not a trained model");
  for (const auto& e : meta.entries()) w.set_metadata(e.key, e.value);
  for (const auto& [k, v] : tokenizer_metadata(TokenizerKind::kWordLevel, c.vocab, {}, {}))
    w.set_metadata(k, v);
  // The same tensors as the in-memory random_weights_file (copied: the
  // writer outlives that file's views only through its own storage).
  GRASPRT_ASSIGN_OR_RETURN(weights::WeightsFile rw, random_weights_file(specs, seed));
  for (const auto& info : rw.tensors()) {
    GRASPRT_ASSIGN_OR_RETURN(Tensor view, rw.get(info.name));
    GRASPRT_ASSIGN_OR_RETURN(Tensor t, view.clone());
    GRASPRT_RETURN_IF_ERROR(w.add_tensor(info.name, t));
  }
  return w.write(path);
}

}  // namespace grasprt::diffusion

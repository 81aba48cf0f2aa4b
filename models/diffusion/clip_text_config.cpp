#include "models/diffusion/clip_text_config.hpp"

#include "models/diffusion/json_fields.hpp"

namespace grasprt::diffusion {

Status ClipTextConfig::validate() const {
  auto bad = [](const std::string& m) {
    return make_error(ErrorCode::kInvalidArgument, "clip text config: " + m);
  };
  if (vocab_size < 1) return bad("vocab_size must be >= 1");
  if (hidden_size < 1 || intermediate_size < 1 || num_hidden_layers < 1)
    return bad("sizes must be >= 1");
  if (num_attention_heads < 1 || hidden_size % num_attention_heads != 0)
    return bad("hidden_size " + std::to_string(hidden_size) +
               " is not divisible by num_attention_heads " + std::to_string(num_attention_heads));
  if (max_position_embeddings < 2) return bad("max_position_embeddings must be >= 2");
  if (!(layer_norm_eps > 0)) return bad("layer_norm_eps must be > 0");
  for (int id : {bos_token_id, eos_token_id})
    if (id < 0 || id >= vocab_size)
      return bad("bos/eos token id " + std::to_string(id) + " outside the vocabulary");
  return Status::ok();
}

Result<ClipTextConfig> parse_clip_text_config(const std::string& json_text) {
  GRASPRT_ASSIGN_OR_RETURN(nlohmann::json j, parse_json_object(json_text, "clip text config"));
  if (j.contains("text_config") && j["text_config"].is_object()) j = j["text_config"];
  JsonFields f(j, "clip text config");
  ClipTextConfig c;
  GRASPRT_RETURN_IF_ERROR(f.get_int("vocab_size", &c.vocab_size));
  GRASPRT_RETURN_IF_ERROR(f.get_int("hidden_size", &c.hidden_size));
  GRASPRT_RETURN_IF_ERROR(f.get_int("intermediate_size", &c.intermediate_size));
  GRASPRT_RETURN_IF_ERROR(f.get_int("num_hidden_layers", &c.num_hidden_layers));
  GRASPRT_RETURN_IF_ERROR(f.get_int("num_attention_heads", &c.num_attention_heads));
  GRASPRT_RETURN_IF_ERROR(f.get_int("max_position_embeddings", &c.max_position_embeddings));
  GRASPRT_RETURN_IF_ERROR(f.get_double("layer_norm_eps", &c.layer_norm_eps));
  GRASPRT_RETURN_IF_ERROR(f.get_int("bos_token_id", &c.bos_token_id));
  GRASPRT_RETURN_IF_ERROR(f.get_int("eos_token_id", &c.eos_token_id));
  GRASPRT_RETURN_IF_ERROR(f.get_int("pad_token_id", &c.pad_token_id));
  std::string act = "quick_gelu";
  GRASPRT_RETURN_IF_ERROR(f.get_string("hidden_act", &act));
  if (act == "quick_gelu")
    c.hidden_act = ClipActivation::kQuickGelu;
  else if (act == "gelu")
    c.hidden_act = ClipActivation::kGelu;
  else
    return make_error(ErrorCode::kUnsupported,
                      "clip text config: hidden_act '" + act + "' is not supported");
  GRASPRT_RETURN_IF_ERROR(c.validate());
  return c;
}

std::vector<TensorSpec> clip_text_tensor_specs(const ClipTextConfig& c) {
  std::vector<TensorSpec> s;
  const int64_t d = c.hidden_size, m = c.intermediate_size;
  auto lin = [&](const std::string& p, int64_t in, int64_t out) {
    s.push_back({p + ".weight", {out, in}});
    s.push_back({p + ".bias", {out}});
  };
  auto ln = [&](const std::string& p) {
    s.push_back({p + ".weight", {d}});
    s.push_back({p + ".bias", {d}});
  };
  s.push_back({"text_model.embeddings.token_embedding.weight", {c.vocab_size, d}});
  s.push_back({"text_model.embeddings.position_embedding.weight", {c.max_position_embeddings, d}});
  for (int l = 0; l < c.num_hidden_layers; ++l) {
    const std::string p = "text_model.encoder.layers." + std::to_string(l);
    lin(p + ".self_attn.k_proj", d, d);
    lin(p + ".self_attn.v_proj", d, d);
    lin(p + ".self_attn.q_proj", d, d);
    lin(p + ".self_attn.out_proj", d, d);
    ln(p + ".layer_norm1");
    lin(p + ".mlp.fc1", d, m);
    lin(p + ".mlp.fc2", m, d);
    ln(p + ".layer_norm2");
  }
  ln("text_model.final_layer_norm");
  return s;
}

}  // namespace grasprt::diffusion

#include "models/diffusion/vae_config.hpp"

#include "models/diffusion/json_fields.hpp"

namespace grasprt::diffusion {

Status VaeConfig::validate() const {
  auto bad = [](const std::string& m) {
    return make_error(ErrorCode::kInvalidArgument, "vae config: " + m);
  };
  if (block_out_channels.empty()) return bad("block_out_channels is empty");
  if (block_out_channels.size() > 8) return bad("more than 8 levels");
  if (in_channels < 1 || out_channels < 1 || latent_channels < 1)
    return bad("channel counts must be >= 1");
  if (layers_per_block < 1) return bad("layers_per_block must be >= 1");
  if (norm_num_groups < 1) return bad("norm_num_groups must be >= 1");
  for (int c : block_out_channels)
    if (c < 1 || c % norm_num_groups != 0)
      return bad("block_out_channels " + std::to_string(c) +
                 " is not a multiple of norm_num_groups");
  if (!(scaling_factor > 0)) return bad("scaling_factor must be > 0");
  return Status::ok();
}

Result<VaeConfig> parse_vae_config(const std::string& json_text) {
  GRASPRT_ASSIGN_OR_RETURN(nlohmann::json j, parse_json_object(json_text, "vae config"));
  JsonFields f(j, "vae config");
  VaeConfig c;
  std::string act = "silu";
  GRASPRT_RETURN_IF_ERROR(f.get_string("act_fn", &act));
  if (act != "silu")
    return make_error(ErrorCode::kUnsupported, "vae config: act_fn '" + act + "' is not supported");
  for (const char* key : {"use_quant_conv", "use_post_quant_conv"}) {
    bool v = true;
    GRASPRT_RETURN_IF_ERROR(f.get_bool(key, &v));
    if (!v)
      return make_error(ErrorCode::kUnsupported, std::string("vae config: '") + key + "' = false");
  }
  if (f.has("latents_mean") || f.has("latents_std") || f.has("shift_factor"))
    return make_error(ErrorCode::kUnsupported,
                      "vae config: latents_mean/latents_std/shift_factor are not supported");
  GRASPRT_RETURN_IF_ERROR(f.get_int("in_channels", &c.in_channels));
  GRASPRT_RETURN_IF_ERROR(f.get_int("out_channels", &c.out_channels));
  GRASPRT_RETURN_IF_ERROR(f.get_int_list("block_out_channels", &c.block_out_channels));
  GRASPRT_RETURN_IF_ERROR(f.get_int("layers_per_block", &c.layers_per_block));
  GRASPRT_RETURN_IF_ERROR(f.get_int("latent_channels", &c.latent_channels));
  GRASPRT_RETURN_IF_ERROR(f.get_int("norm_num_groups", &c.norm_num_groups));
  GRASPRT_RETURN_IF_ERROR(f.get_int("sample_size", &c.sample_size));
  GRASPRT_RETURN_IF_ERROR(f.get_double("scaling_factor", &c.scaling_factor));
  GRASPRT_RETURN_IF_ERROR(f.get_bool("mid_block_add_attention", &c.mid_block_add_attention));
  const size_t n = c.block_out_channels.size();
  std::vector<std::string> downs, ups;
  GRASPRT_RETURN_IF_ERROR(f.get_string_list("down_block_types", &downs));
  GRASPRT_RETURN_IF_ERROR(f.get_string_list("up_block_types", &ups));
  if (f.has("down_block_types") && downs.size() != n)
    return make_error(ErrorCode::kInvalidArgument,
                      "vae config: down_block_types must have one entry per level");
  if (f.has("up_block_types") && ups.size() != n)
    return make_error(ErrorCode::kInvalidArgument,
                      "vae config: up_block_types must have one entry per level");
  for (const auto& d : downs)
    if (d != "DownEncoderBlock2D")
      return make_error(ErrorCode::kUnsupported, "vae config: down block type '" + d + "'");
  for (const auto& u : ups)
    if (u != "UpDecoderBlock2D")
      return make_error(ErrorCode::kUnsupported, "vae config: up block type '" + u + "'");
  GRASPRT_RETURN_IF_ERROR(c.validate());
  return c;
}

std::vector<TensorSpec> vae_tensor_specs(const VaeConfig& c) {
  std::vector<TensorSpec> s;
  auto conv = [&](const std::string& p, int64_t in, int64_t out, int64_t k) {
    s.push_back({p + ".weight", {out, in, k, k}});
    s.push_back({p + ".bias", {out}});
  };
  auto norm = [&](const std::string& p, int64_t ch) {
    s.push_back({p + ".weight", {ch}});
    s.push_back({p + ".bias", {ch}});
  };
  auto lin = [&](const std::string& p, int64_t ch) {
    s.push_back({p + ".weight", {ch, ch}});
    s.push_back({p + ".bias", {ch}});
  };
  auto resnet = [&](const std::string& p, int64_t in, int64_t out) {
    norm(p + ".norm1", in);
    conv(p + ".conv1", in, out, 3);
    norm(p + ".norm2", out);
    conv(p + ".conv2", out, out, 3);
    if (in != out) conv(p + ".conv_shortcut", in, out, 1);
  };
  auto mid = [&](const std::string& p, int64_t ch) {
    resnet(p + ".resnets.0", ch, ch);
    if (c.mid_block_add_attention) {
      norm(p + ".attentions.0.group_norm", ch);
      lin(p + ".attentions.0.to_q", ch);
      lin(p + ".attentions.0.to_k", ch);
      lin(p + ".attentions.0.to_v", ch);
      lin(p + ".attentions.0.to_out.0", ch);
    }
    resnet(p + ".resnets.1", ch, ch);
  };
  const auto& boc = c.block_out_channels;
  const int n = static_cast<int>(boc.size());
  conv("encoder.conv_in", c.in_channels, boc[0], 3);
  int out = boc[0];
  for (int i = 0; i < n; ++i) {
    const int in = out;
    out = boc[static_cast<size_t>(i)];
    const std::string p = "encoder.down_blocks." + std::to_string(i);
    for (int l = 0; l < c.layers_per_block; ++l)
      resnet(p + ".resnets." + std::to_string(l), l == 0 ? in : out, out);
    if (i != n - 1) conv(p + ".downsamplers.0.conv", out, out, 3);
  }
  mid("encoder.mid_block", boc.back());
  norm("encoder.conv_norm_out", boc.back());
  conv("encoder.conv_out", boc.back(), 2 * c.latent_channels, 3);
  conv("decoder.conv_in", c.latent_channels, boc.back(), 3);
  mid("decoder.mid_block", boc.back());
  out = boc.back();
  for (int i = 0; i < n; ++i) {
    const int in = out;
    out = boc[static_cast<size_t>(n - 1 - i)];
    const std::string p = "decoder.up_blocks." + std::to_string(i);
    for (int l = 0; l < c.layers_per_block + 1; ++l)
      resnet(p + ".resnets." + std::to_string(l), l == 0 ? in : out, out);
    if (i != n - 1) conv(p + ".upsamplers.0.conv", out, out, 3);
  }
  norm("decoder.conv_norm_out", boc[0]);
  conv("decoder.conv_out", boc[0], c.out_channels, 3);
  conv("quant_conv", 2 * c.latent_channels, 2 * c.latent_channels, 1);
  conv("post_quant_conv", c.latent_channels, c.latent_channels, 1);
  return s;
}

std::string legacy_vae_attention_name(const std::string& name) {
  static const std::pair<const char*, const char*> kMap[] = {{".query.", ".to_q."},
                                                             {".key.", ".to_k."},
                                                             {".value.", ".to_v."},
                                                             {".proj_attn.", ".to_out.0."}};
  if (name.find(".attentions.") == std::string::npos) return name;
  for (const auto& [from, to] : kMap) {
    const size_t pos = name.rfind(from);
    if (pos != std::string::npos)
      return name.substr(0, pos) + to + name.substr(pos + std::string(from).size());
  }
  return name;
}

}  // namespace grasprt::diffusion

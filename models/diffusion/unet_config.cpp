#include "models/diffusion/unet_config.hpp"

#include "models/diffusion/json_fields.hpp"

namespace grasprt::diffusion {
namespace {

Status bad(const std::string& m) {
  return make_error(ErrorCode::kInvalidArgument, "unet config: " + m);
}
Status unsupported(const std::string& m) {
  return make_error(ErrorCode::kUnsupported, "unet config: " + m);
}

}  // namespace

Status UNetConfig::validate() const {
  const size_t n = block_out_channels.size();
  if (n == 0) return bad("block_out_channels is empty");
  if (down_block_types.size() != n)
    return bad("down_block_types must have one entry per block_out_channels entry");
  if (up_block_types.size() != n)
    return bad("up_block_types must have one entry per block_out_channels entry");
  if (layers_per_block.size() != n || transformer_layers_per_block.size() != n ||
      num_heads.size() != n)
    return bad(
        "layers_per_block / transformer_layers_per_block / heads must have one entry per level");
  if (in_channels < 1 || out_channels < 1) return bad("in_channels and out_channels must be >= 1");
  if (norm_num_groups < 1) return bad("norm_num_groups must be >= 1");
  if (!(norm_eps > 0)) return bad("norm_eps must be > 0");
  if (cross_attention_dim < 1) return bad("cross_attention_dim must be >= 1");
  if (conv_in_kernel % 2 == 0 || conv_out_kernel % 2 == 0 || conv_in_kernel < 1 ||
      conv_out_kernel < 1)
    return bad("conv_in_kernel and conv_out_kernel must be odd");
  if (downsample_padding != 0 && downsample_padding != 1)
    return bad("downsample_padding must be 0 or 1");
  for (size_t i = 0; i < n; ++i) {
    const int c = block_out_channels[i];
    const std::string lvl = " (level " + std::to_string(i) + ")";
    if (c < 1 || c % norm_num_groups != 0)
      return bad("block_out_channels " + std::to_string(c) +
                 " is not a multiple of norm_num_groups" + lvl);
    if (layers_per_block[i] < 1) return bad("layers_per_block must be >= 1" + lvl);
    if (transformer_layers_per_block[i] < 1)
      return bad("transformer_layers_per_block must be >= 1" + lvl);
    if (num_heads[i] < 1 || c % num_heads[i] != 0)
      return bad("block_out_channels " + std::to_string(c) +
                 " is not divisible by the head count " + std::to_string(num_heads[i]) + lvl);
  }
  return Status::ok();
}

Result<UNetConfig> parse_unet_config(const std::string& json_text) {
  GRASPRT_ASSIGN_OR_RETURN(nlohmann::json j, parse_json_object(json_text, "unet config"));
  JsonFields f(j, "unet config");
  UNetConfig c;
  // Keys whose non-default values change the architecture beyond this model.
  for (const char* key :
       {"class_embed_type", "addition_embed_type", "encoder_hid_dim", "encoder_hid_dim_type",
        "time_cond_proj_dim", "num_class_embeds", "time_embedding_dim", "timestep_post_act",
        "time_embedding_act_fn", "projection_class_embeddings_input_dim", "addition_time_embed_dim",
        "cross_attention_norm"})
    if (f.has(key)) return unsupported(std::string("'") + key + "' is not supported");
  auto want_string = [&](const char* key, const char* value) -> Status {
    std::string s = value;
    GRASPRT_RETURN_IF_ERROR(f.get_string(key, &s));
    if (s != value)
      return unsupported(std::string("'") + key + "' = '" + s + "' (only '" + value + "')");
    return Status::ok();
  };
  GRASPRT_RETURN_IF_ERROR(want_string("act_fn", "silu"));
  GRASPRT_RETURN_IF_ERROR(want_string("resnet_time_scale_shift", "default"));
  GRASPRT_RETURN_IF_ERROR(want_string("time_embedding_type", "positional"));
  GRASPRT_RETURN_IF_ERROR(want_string("mid_block_type", "UNetMidBlock2DCrossAttn"));
  GRASPRT_RETURN_IF_ERROR(want_string("attention_type", "default"));
  for (const char* key : {"dual_cross_attention", "resnet_skip_time_act", "class_embeddings_concat",
                          "mid_block_only_cross_attention"}) {
    bool v = false;
    if (f.has(key)) {
      GRASPRT_RETURN_IF_ERROR(f.get_bool(key, &v));
      if (v) return unsupported(std::string("'") + key + "' = true");
    }
  }
  if (f.has("only_cross_attention")) {
    bool b = false;
    if (j["only_cross_attention"].is_boolean()) {
      b = j["only_cross_attention"].get<bool>();
    } else {
      std::vector<int> dummy;
      if (!j["only_cross_attention"].is_array())
        return bad("'only_cross_attention' must be a bool or a list");
      for (const auto& e : j["only_cross_attention"]) b = b || (e.is_boolean() && e.get<bool>());
    }
    if (b) return unsupported("'only_cross_attention' = true");
  }
  if (f.has("resnet_out_scale_factor")) {
    double v = 1.0;
    GRASPRT_RETURN_IF_ERROR(f.get_double("resnet_out_scale_factor", &v));
    if (v != 1.0) return unsupported("'resnet_out_scale_factor' != 1");
  }
  if (f.has("dropout")) {
    double v = 0.0;
    GRASPRT_RETURN_IF_ERROR(f.get_double("dropout", &v));  // inference: dropout is the identity
  }
  GRASPRT_RETURN_IF_ERROR(f.get_int("sample_size", &c.sample_size));
  GRASPRT_RETURN_IF_ERROR(f.get_int("in_channels", &c.in_channels));
  GRASPRT_RETURN_IF_ERROR(f.get_int("out_channels", &c.out_channels));
  GRASPRT_RETURN_IF_ERROR(f.get_bool("center_input_sample", &c.center_input_sample));
  GRASPRT_RETURN_IF_ERROR(f.get_bool("flip_sin_to_cos", &c.flip_sin_to_cos));
  GRASPRT_RETURN_IF_ERROR(f.get_int("freq_shift", &c.freq_shift));
  GRASPRT_RETURN_IF_ERROR(f.get_int_list("block_out_channels", &c.block_out_channels));
  const size_t n = c.block_out_channels.size();
  std::vector<std::string> downs, ups;
  GRASPRT_RETURN_IF_ERROR(f.get_string_list("down_block_types", &downs));
  GRASPRT_RETURN_IF_ERROR(f.get_string_list("up_block_types", &ups));
  if (f.has("down_block_types")) {
    c.down_block_types.clear();
    for (const auto& d : downs) {
      if (d == "CrossAttnDownBlock2D")
        c.down_block_types.push_back(DownBlockType::kCrossAttnDown);
      else if (d == "DownBlock2D")
        c.down_block_types.push_back(DownBlockType::kDown);
      else
        return unsupported("down block type '" + d + "'");
    }
  }
  if (f.has("up_block_types")) {
    c.up_block_types.clear();
    for (const auto& u : ups) {
      if (u == "CrossAttnUpBlock2D")
        c.up_block_types.push_back(UpBlockType::kCrossAttnUp);
      else if (u == "UpBlock2D")
        c.up_block_types.push_back(UpBlockType::kUp);
      else
        return unsupported("up block type '" + u + "'");
    }
  }
  c.layers_per_block.assign(n, 2);
  GRASPRT_RETURN_IF_ERROR(f.get_int_or_list("layers_per_block", n, &c.layers_per_block));
  c.transformer_layers_per_block.assign(n, 1);
  GRASPRT_RETURN_IF_ERROR(
      f.get_int_or_list("transformer_layers_per_block", n, &c.transformer_layers_per_block));
  // diffusers' naming bug kept for compatibility: attention_head_dim is the
  // number of heads unless num_attention_heads is given.
  c.num_heads.assign(n, 8);
  if (f.has("num_attention_heads")) {
    GRASPRT_RETURN_IF_ERROR(f.get_int_or_list("num_attention_heads", n, &c.num_heads));
  } else {
    GRASPRT_RETURN_IF_ERROR(f.get_int_or_list("attention_head_dim", n, &c.num_heads));
  }
  GRASPRT_RETURN_IF_ERROR(f.get_int("downsample_padding", &c.downsample_padding));
  GRASPRT_RETURN_IF_ERROR(f.get_double("mid_block_scale_factor", &c.mid_block_scale_factor));
  GRASPRT_RETURN_IF_ERROR(f.get_int("norm_num_groups", &c.norm_num_groups));
  GRASPRT_RETURN_IF_ERROR(f.get_double("norm_eps", &c.norm_eps));
  if (f.has("cross_attention_dim") && !j["cross_attention_dim"].is_number_integer())
    return unsupported("'cross_attention_dim' must be one integer");
  GRASPRT_RETURN_IF_ERROR(f.get_int("cross_attention_dim", &c.cross_attention_dim));
  GRASPRT_RETURN_IF_ERROR(f.get_bool("use_linear_projection", &c.use_linear_projection));
  GRASPRT_RETURN_IF_ERROR(f.get_bool("upcast_attention", &c.upcast_attention));
  GRASPRT_RETURN_IF_ERROR(f.get_int("conv_in_kernel", &c.conv_in_kernel));
  GRASPRT_RETURN_IF_ERROR(f.get_int("conv_out_kernel", &c.conv_out_kernel));
  GRASPRT_RETURN_IF_ERROR(c.validate());
  return c;
}

namespace {

using Shape = std::vector<int64_t>;

struct Emitter {
  std::vector<TensorSpec>* out;
  void add(const std::string& name, Shape shape) { out->push_back({name, std::move(shape)}); }
  void linear(const std::string& p, int64_t in, int64_t o, bool bias = true) {
    add(p + ".weight", {o, in});
    if (bias) add(p + ".bias", {o});
  }
  void conv(const std::string& p, int64_t in, int64_t o, int64_t k) {
    add(p + ".weight", {o, in, k, k});
    add(p + ".bias", {o});
  }
  void norm(const std::string& p, int64_t c) {
    add(p + ".weight", {c});
    add(p + ".bias", {c});
  }
  void resnet(const std::string& p, int64_t in, int64_t o, int64_t temb) {
    norm(p + ".norm1", in);
    conv(p + ".conv1", in, o, 3);
    if (temb > 0) linear(p + ".time_emb_proj", temb, o);
    norm(p + ".norm2", o);
    conv(p + ".conv2", o, o, 3);
    if (in != o) conv(p + ".conv_shortcut", in, o, 1);
  }
  void transformer(const std::string& p, int64_t c, int64_t ctx, int layers, bool linear_proj) {
    norm(p + ".norm", c);
    if (linear_proj)
      linear(p + ".proj_in", c, c);
    else
      conv(p + ".proj_in", c, c, 1);
    for (int l = 0; l < layers; ++l) {
      const std::string b = p + ".transformer_blocks." + std::to_string(l);
      norm(b + ".norm1", c);
      linear(b + ".attn1.to_q", c, c, false);
      linear(b + ".attn1.to_k", c, c, false);
      linear(b + ".attn1.to_v", c, c, false);
      linear(b + ".attn1.to_out.0", c, c);
      norm(b + ".norm2", c);
      linear(b + ".attn2.to_q", c, c, false);
      linear(b + ".attn2.to_k", ctx, c, false);
      linear(b + ".attn2.to_v", ctx, c, false);
      linear(b + ".attn2.to_out.0", c, c);
      norm(b + ".norm3", c);
      linear(b + ".ff.net.0.proj", c, 8 * c);
      linear(b + ".ff.net.2", 4 * c, c);
    }
    if (linear_proj)
      linear(p + ".proj_out", c, c);
    else
      conv(p + ".proj_out", c, c, 1);
  }
};

}  // namespace

std::vector<TensorSpec> unet_tensor_specs(const UNetConfig& c) {
  std::vector<TensorSpec> specs;
  Emitter e{&specs};
  const auto& boc = c.block_out_channels;
  const int n = c.levels();
  const int64_t temb = c.time_embed_dim(), ctx = c.cross_attention_dim;
  // Module-tree order (conv_in, time embedding, down, mid, up, output); loaders
  // look tensors up by name, so the order is informational.
  e.conv("conv_in", c.in_channels, boc[0], c.conv_in_kernel);
  e.linear("time_embedding.linear_1", boc[0], temb);
  e.linear("time_embedding.linear_2", temb, temb);
  int out = boc[0];
  for (int i = 0; i < n; ++i) {
    const int in = out;
    out = boc[static_cast<size_t>(i)];
    const std::string p = "down_blocks." + std::to_string(i);
    const bool attn = c.down_block_types[static_cast<size_t>(i)] == DownBlockType::kCrossAttnDown;
    for (int l = 0; l < c.layers_per_block[static_cast<size_t>(i)]; ++l) {
      e.resnet(p + ".resnets." + std::to_string(l), l == 0 ? in : out, out, temb);
    }
    if (attn)
      for (int l = 0; l < c.layers_per_block[static_cast<size_t>(i)]; ++l)
        e.transformer(p + ".attentions." + std::to_string(l), out, ctx,
                      c.transformer_layers_per_block[static_cast<size_t>(i)],
                      c.use_linear_projection);
    if (i != n - 1) e.conv(p + ".downsamplers.0.conv", out, out, 3);
  }
  const int last = boc.back();
  e.resnet("mid_block.resnets.0", last, last, temb);
  e.transformer("mid_block.attentions.0", last, ctx, c.transformer_layers_per_block.back(),
                c.use_linear_projection);
  e.resnet("mid_block.resnets.1", last, last, temb);
  out = boc.back();
  for (int i = 0; i < n; ++i) {
    const size_t ri = static_cast<size_t>(n - 1 - i);
    const int prev = out;
    out = boc[ri];
    const int in = boc[static_cast<size_t>(std::max(n - 2 - i, 0))];
    const std::string p = "up_blocks." + std::to_string(i);
    const int layers = c.layers_per_block[ri] + 1;
    const bool attn = c.up_block_types[static_cast<size_t>(i)] == UpBlockType::kCrossAttnUp;
    for (int l = 0; l < layers; ++l) {
      const int skip = l == layers - 1 ? in : out;
      const int rin = l == 0 ? prev : out;
      e.resnet(p + ".resnets." + std::to_string(l), rin + skip, out, temb);
    }
    if (attn)
      for (int l = 0; l < layers; ++l)
        e.transformer(p + ".attentions." + std::to_string(l), out, ctx,
                      c.transformer_layers_per_block[ri], c.use_linear_projection);
    if (i != n - 1) e.conv(p + ".upsamplers.0.conv", out, out, 3);
  }
  e.norm("conv_norm_out", boc[0]);
  e.conv("conv_out", boc[0], c.out_channels, c.conv_out_kernel);
  return specs;
}

GridAttentionLayers unet_grid_attention_layers(const UNetConfig& c, int latent_hw, int grid) {
  GridAttentionLayers g;
  const int n = c.levels();
  auto add = [&](const std::string& block, int layers, int tlayers, int heads) {
    for (int l = 0; l < layers; ++l)
      for (int t = 0; t < tlayers; ++t) {
        const std::string b =
            block + ".attentions." + std::to_string(l) + ".transformer_blocks." + std::to_string(t);
        g.self_attention.push_back(b + ".attn1");
        g.cross_attention.push_back(b + ".attn2");
        g.heads.push_back(heads);
      }
  };
  // The query grid halves per down level (ceil, as a stride-2 pad-1 conv does).
  std::vector<int> res(static_cast<size_t>(n));
  int r = latent_hw;
  for (int i = 0; i < n; ++i) {
    res[static_cast<size_t>(i)] = r;
    if (i != n - 1) r = (r + 1) / 2;
  }
  for (int i = 0; i < n; ++i)
    if (c.down_block_types[static_cast<size_t>(i)] == DownBlockType::kCrossAttnDown &&
        res[static_cast<size_t>(i)] == grid)
      add("down_blocks." + std::to_string(i), c.layers_per_block[static_cast<size_t>(i)],
          c.transformer_layers_per_block[static_cast<size_t>(i)],
          c.num_heads[static_cast<size_t>(i)]);
  if (res.back() == grid)
    add("mid_block", 1, c.transformer_layers_per_block.back(), c.num_heads.back());
  for (int i = 0; i < n; ++i) {
    const size_t ri = static_cast<size_t>(n - 1 - i);
    if (c.up_block_types[static_cast<size_t>(i)] == UpBlockType::kCrossAttnUp && res[ri] == grid)
      add("up_blocks." + std::to_string(i), c.layers_per_block[ri] + 1,
          c.transformer_layers_per_block[ri], c.num_heads[ri]);
  }
  return g;
}

}  // namespace grasprt::diffusion

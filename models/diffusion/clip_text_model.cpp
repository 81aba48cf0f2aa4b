#include "models/diffusion/clip_text_model.hpp"

#include <array>
#include <cstring>

#include "kernels/activations.hpp"
#include "kernels/attention.hpp"
#include "kernels/elementwise.hpp"
#include "kernels/norm.hpp"
#include "models/diffusion/resnet_block2d.hpp"
#include "models/diffusion/taped_layers.hpp"

namespace grasprt::diffusion {

Result<std::unique_ptr<ClipTextModel>> ClipTextModel::load(const weights::WeightsFile& file,
                                                           const std::string& prefix) {
  GRASPRT_ASSIGN_OR_RETURN(std::string json, config_json_from_metadata(file, prefix));
  auto cfg = parse_clip_text_config(json);
  if (!cfg) {
    Status s = cfg.status();
    return s.with_context(file.source() + ": text encoder config '" + prefix + ".config': ");
  }
  return create(ParamSource(&file, prefix), cfg.value());
}

Result<std::unique_ptr<ClipTextModel>> ClipTextModel::create(const ParamSource& root,
                                                             const ClipTextConfig& c) {
  GRASPRT_RETURN_IF_ERROR(c.validate());
  auto m = std::make_unique<ClipTextModel>();
  m->config_ = c;
  // Never differentiated: no VJP operands.
  const ParamSource p = root.inference_only().sub("text_model");
  const int d = c.hidden_size;
  GRASPRT_ASSIGN_OR_RETURN(m->tok_,
                           p.get("embeddings.token_embedding.weight", Shape{c.vocab_size, d}));
  GRASPRT_ASSIGN_OR_RETURN(
      m->pos_, p.get("embeddings.position_embedding.weight", Shape{c.max_position_embeddings, d}));
  for (int l = 0; l < c.num_hidden_layers; ++l) {
    const ParamSource lp = p.sub("encoder.layers." + std::to_string(l));
    Layer L;
    GRASPRT_ASSIGN_OR_RETURN(L.ln1_w, lp.get("layer_norm1.weight", Shape{d}));
    GRASPRT_ASSIGN_OR_RETURN(L.ln1_b, lp.get("layer_norm1.bias", Shape{d}));
    GRASPRT_ASSIGN_OR_RETURN(L.ln2_w, lp.get("layer_norm2.weight", Shape{d}));
    GRASPRT_ASSIGN_OR_RETURN(L.ln2_b, lp.get("layer_norm2.bias", Shape{d}));
    GRASPRT_ASSIGN_OR_RETURN(L.q, load_linear(lp, "self_attn.q_proj", d, d));
    GRASPRT_ASSIGN_OR_RETURN(L.k, load_linear(lp, "self_attn.k_proj", d, d));
    GRASPRT_ASSIGN_OR_RETURN(L.v, load_linear(lp, "self_attn.v_proj", d, d));
    GRASPRT_ASSIGN_OR_RETURN(L.out, load_linear(lp, "self_attn.out_proj", d, d));
    GRASPRT_ASSIGN_OR_RETURN(L.fc1, load_linear(lp, "mlp.fc1", d, c.intermediate_size));
    GRASPRT_ASSIGN_OR_RETURN(L.fc2, load_linear(lp, "mlp.fc2", c.intermediate_size, d));
    m->layers_.push_back(std::move(L));
  }
  GRASPRT_ASSIGN_OR_RETURN(m->final_w_, p.get("final_layer_norm.weight", Shape{d}));
  GRASPRT_ASSIGN_OR_RETURN(m->final_b_, p.get("final_layer_norm.bias", Shape{d}));
  return m;
}

Result<Tensor> ClipTextModel::forward(const Tensor& ids, DumpSink* dump) const {
  return run(ids, nullptr, nullptr, dump);
}

Status ClipTextModel::forward(const Tensor& ids, TextEncoderMemory& memory, Tensor& out) const {
  const std::array<int64_t, 3> key{ids.rank() == 2 ? ids.dim(0) : -1,
                                   ids.rank() == 2 ? ids.dim(1) : -1,
                                   static_cast<int64_t>(ids.dtype())};
  GRASPRT_RETURN_IF_ERROR(memory.plan.begin(key));
  GRASPRT_ASSIGN_OR_RETURN(Tensor y, run(ids, &memory.plan, &out, nullptr));
  (void)y;
  return memory.plan.end();
}

Result<Tensor> ClipTextModel::run(const Tensor& ids, ActivationPlan* plan, Tensor* out,
                                  DumpSink* dump) const {
  const ClipTextConfig& c = config_;
  if (ids.rank() != 2 || ids.dim(1) < 1 || ids.dim(1) > c.max_position_embeddings ||
      (ids.dtype() != DType::kI64 && ids.dtype() != DType::kI32)) {
    return make_error(ErrorCode::kShapeMismatch,
                      "text encoder: token ids must be int32/int64 (B, n) with 1 <= n <= " +
                          std::to_string(c.max_position_embeddings) + "; got " + ids.describe());
  }
  const int64_t b = ids.dim(0), n = ids.dim(1), d = c.hidden_size;
  const Shape hs{b, n, d};
  if (out && (out->shape() != hs || out->dtype() != DType::kF32 || !out->is_contiguous())) {
    return make_error(
        ErrorCode::kShapeMismatch,
        "text encoder: output tensor is " + out->describe() + ", expected f32 " + hs.to_string());
  }
  const bool i64 = ids.dtype() == DType::kI64;
  GRASPRT_ASSIGN_OR_RETURN(Tensor x, layers::buffer(plan, hs));
  const float* tok = tok_.data<float>();
  const float* pos = pos_.data<float>();
  for (int64_t i = 0; i < b * n; ++i) {
    const int64_t id = i64 ? ids.data<int64_t>()[i] : ids.data<int32_t>()[i];
    if (id < 0 || id >= c.vocab_size) {
      return make_error(ErrorCode::kOutOfRange, "text encoder: token id " + std::to_string(id) +
                                                    " at position " + std::to_string(i % n) +
                                                    " is outside [0, " +
                                                    std::to_string(c.vocab_size) + ")");
    }
    float* row = x.data<float>() + i * d;
    const float* pr = pos + (i % n) * d;
    const float* tr = tok + id * d;
    for (int64_t k = 0; k < d; ++k) row[k] = tr[k] + pr[k];
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor h, layers::buffer(plan, hs));
  GRASPRT_ASSIGN_OR_RETURN(Tensor q, layers::buffer(plan, hs));
  GRASPRT_ASSIGN_OR_RETURN(Tensor k, layers::buffer(plan, hs));
  GRASPRT_ASSIGN_OR_RETURN(Tensor v, layers::buffer(plan, hs));
  GRASPRT_ASSIGN_OR_RETURN(Tensor a, layers::buffer(plan, hs));
  GRASPRT_ASSIGN_OR_RETURN(Tensor f, layers::buffer(plan, Shape{b, n, c.intermediate_size}));
  kernels::AttentionParams ap;
  ap.heads = c.num_attention_heads;
  ap.causal = true;
  const auto act = c.hidden_act == ClipActivation::kQuickGelu ? kernels::Activation::kQuickGelu
                                                              : kernels::Activation::kGelu;
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("text_model.embeddings", x));
  for (const Layer& L : layers_) {
    GRASPRT_RETURN_IF_ERROR(kernels::layer_norm(x, L.ln1_w, L.ln1_b, c.layer_norm_eps, h));
    GRASPRT_RETURN_IF_ERROR(L.q.forward(h, q, layers::scratch(plan)));
    GRASPRT_RETURN_IF_ERROR(L.k.forward(h, k, layers::scratch(plan)));
    GRASPRT_RETURN_IF_ERROR(L.v.forward(h, v, layers::scratch(plan)));
    GRASPRT_RETURN_IF_ERROR(kernels::attention(q, k, v, ap, a, nullptr, nullptr,
                                               kernels::KernelPath::kBest, layers::scratch(plan)));
    GRASPRT_RETURN_IF_ERROR(L.out.forward(a, h, layers::scratch(plan)));
    GRASPRT_RETURN_IF_ERROR(kernels::binary(kernels::BinaryOp::kAdd, x, h, x));
    GRASPRT_RETURN_IF_ERROR(kernels::layer_norm(x, L.ln2_w, L.ln2_b, c.layer_norm_eps, h));
    GRASPRT_RETURN_IF_ERROR(L.fc1.forward(h, f, layers::scratch(plan)));
    GRASPRT_RETURN_IF_ERROR(kernels::activation(act, f, f));
    GRASPRT_RETURN_IF_ERROR(L.fc2.forward(f, h, layers::scratch(plan)));
    GRASPRT_RETURN_IF_ERROR(kernels::binary(kernels::BinaryOp::kAdd, x, h, x));
    if (dump) {
      const auto l = std::to_string(&L - layers_.data());
      GRASPRT_RETURN_IF_ERROR(dump->offer("text_model.encoder.layers." + l, x));
    }
  }
  Tensor y;
  if (out) {
    y = *out;
  } else {
    GRASPRT_ASSIGN_OR_RETURN(y, layers::buffer(plan, hs));
  }
  GRASPRT_RETURN_IF_ERROR(kernels::layer_norm(x, final_w_, final_b_, c.layer_norm_eps, y));
  if (dump) GRASPRT_RETURN_IF_ERROR(dump->offer("text_model.final_layer_norm", y));
  return y;
}

}  // namespace grasprt::diffusion

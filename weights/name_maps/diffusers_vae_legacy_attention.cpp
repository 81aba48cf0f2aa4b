// diffusers < 0.14 saved the VAE's attention block as
// `query/key/value/proj_attn`; current diffusers uses `to_q/to_k/to_v/to_out.0`.
#include "weights/name_maps/name_map.hpp"

namespace grasprt::weights {
namespace {

constexpr NameRule kRules[] = {
    {".attentions.{0}.query.", ".attentions.{0}.to_q."},
    {".attentions.{0}.key.", ".attentions.{0}.to_k."},
    {".attentions.{0}.value.", ".attentions.{0}.to_v."},
    {".attentions.{0}.proj_attn.", ".attentions.{0}.to_out.0."},
};

}  // namespace

const NameMap kDiffusersVaeLegacyAttentionMap = {
    "diffusers_vae_legacy_attention",
    "old diffusers VAE attention query/key/value/proj_attn -> to_q/to_k/to_v/to_out.0", kRules};

}  // namespace grasprt::weights

// Original Stable Diffusion 1.x text encoder names
// (`cond_stage_model.transformer.*`) -> Hugging Face CLIPTextModel names.
#include "weights/name_maps/name_map.hpp"

namespace grasprt::weights {
namespace {

constexpr NameRule kRules[] = {
    {"^cond_stage_model.transformer.", ""},
};

}  // namespace

const NameMap kLdmClipTextMap = {
    "ldm_clip_text", "SD 1.x cond_stage_model.transformer.* -> HF CLIPTextModel", kRules};

}  // namespace grasprt::weights

#include "models/diffusion/diffusion_bundle.hpp"

#include <map>

#include "models/diffusion/tokenizer_metadata.hpp"

namespace grasprt::diffusion {

Result<DiffusionBundle> load_diffusion_bundle(weights::WeightsFile file) {
  DiffusionBundle b;
  b.file = std::move(file);
  const weights::WeightsFile& f = b.file;
  std::map<std::string, std::string> tok;
  for (const auto& e : f.metadata().entries()) {
    if (e.key.rfind("tokenizer.", 0) != 0) continue;
    if (const auto* s = e.value.get_if<std::string>()) tok[e.key] = *s;
  }
  auto t = tokenizer_from_metadata(tok);
  if (!t) {
    Status s = t.status();
    return s.with_context(f.source() + ": tokenizer: ");
  }
  b.tokenizer = std::move(t).value();
  GRASPRT_ASSIGN_OR_RETURN(b.text_encoder, ClipTextModel::load(f, "text_encoder"));
  GRASPRT_ASSIGN_OR_RETURN(b.unet, UNet2DConditionModel::load(f, "unet"));
  if (config_json_from_metadata(f, "vae").is_ok()) {
    GRASPRT_ASSIGN_OR_RETURN(b.vae, AutoencoderKL::load(f, "vae"));
  }
  auto sj = config_json_from_metadata(f, "scheduler");
  if (!sj) {
    Status s = sj.status();
    return s.with_context(f.source() + ": scheduler config: ");
  }
  GRASPRT_ASSIGN_OR_RETURN(b.scheduler, parse_ddim_config(sj.value()));
  const UNetConfig& u = b.unet->config();
  const int cond = u.in_channels - u.out_channels;
  if (cond < 1) {
    return make_error(ErrorCode::kInvalidArgument,
                      f.source() + ": the U-Net has no sketch-condition channels (in_channels " +
                          std::to_string(u.in_channels) + ", out_channels " +
                          std::to_string(u.out_channels) + ")");
  }
  if (b.vae && (b.vae->config().latent_channels != u.out_channels ||
                b.vae->config().latent_channels != cond)) {
    return make_error(ErrorCode::kInvalidArgument,
                      f.source() + ": VAE latent_channels " +
                          std::to_string(b.vae->config().latent_channels) +
                          " must equal the U-Net's out_channels and condition channels (" +
                          std::to_string(u.out_channels) + ", " + std::to_string(cond) + ")");
  }
  return b;
}

}  // namespace grasprt::diffusion

// Original Stable Diffusion / LDM autoencoder names (`first_stage_model.*`)
// -> diffusers AutoencoderKL names. Facts from diffusers'
// convert_ldm_vae_checkpoint: LDM's decoder `up.{i}` is diffusers'
// `up_blocks.{3-i}`; mid attention q/k/v/proj_out are 1x1 convolutions in
// LDM and linear layers in diffusers.
#include "weights/name_maps/name_map.hpp"

namespace grasprt::weights {
namespace {

constexpr NameRule kRules[] = {
    {"^first_stage_model.", ""},
    {"^encoder.down.{0}.block.{1}.", "encoder.down_blocks.{0}.resnets.{1}."},
    {"^encoder.down.{0}.downsample.conv.", "encoder.down_blocks.{0}.downsamplers.0.conv."},
    {"^decoder.up.{0}.block.{1}.", "decoder.up_blocks.{3-0}.resnets.{1}."},
    {"^decoder.up.{0}.upsample.conv.", "decoder.up_blocks.{3-0}.upsamplers.0.conv."},
    {".mid.block_1.", ".mid_block.resnets.0."},
    {".mid.block_2.", ".mid_block.resnets.1."},
    {".mid.attn_1.", ".mid_block.attentions.0."},
    {"^encoder.norm_out.", "encoder.conv_norm_out."},
    {"^decoder.norm_out.", "decoder.conv_norm_out."},
    {".nin_shortcut.", ".conv_shortcut."},
    {".attentions.0.norm.", ".attentions.0.group_norm."},
    {".attentions.0.q.", ".attentions.0.to_q.", true},
    {".attentions.0.k.", ".attentions.0.to_k.", true},
    {".attentions.0.v.", ".attentions.0.to_v.", true},
    {".attentions.0.proj_out.", ".attentions.0.to_out.0.", true},
};

}  // namespace

const NameMap kLdmVaeMap = {
    "ldm_vae", "LDM/original SD VAE (first_stage_model.*) -> diffusers AutoencoderKL", kRules};

}  // namespace grasprt::weights
